"""How smooth each style's generated motion is: chosen to match the jerk of real motion.

The decoder's small errors, squeezed from the window length back to a step's real
duration, become high-frequency jitter that real capture does not have, and how much
depends on the style (slow styles such as elderly have a third of the active style's
jerk in real capture). ``calibrate_smoothing`` picks, per style, the Gaussian smoothing
of the stitched frames (``synthesis.generate_motion(smooth=...)``) whose walks come
closest (in log ratio) to the jerk of the real motion the style was learned from: the
neutral training files for the library, the example files for a style. Jerk is measured
with the evaluator's definition (``evaluate.jerk_m_s3``: third difference at 30 fps).
"""
from __future__ import annotations

import math
from typing import Dict, Sequence, Tuple

import numpy as np

from . import evaluate

#: candidate smoothing widths (frames)
SIGMAS = (0.0, 0.35, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)


def pooled_jerk(clips: Sequence[Tuple[np.ndarray, float]]) -> float:
    """Frame-weighted mean jerk (m/s^3) of clips (positions metres (F, 21, 3), frame_time)."""
    num = den = 0.0
    for pos, ft in clips:
        p = evaluate.eval_space(pos, ft)
        j = evaluate.jerk_m_s3(p)
        if math.isfinite(j):
            num += j * len(p)
            den += len(p)
    return num / den if den else float("nan")


def calibrate_smoothing(library, style: str, target_jerk: float, action: str = "walk",
                        walks: int = 4, steps: int = 12, seed: int = 7
                        ) -> Tuple[float, Dict[float, float]]:
    """(sigma, {sigma: jerk}) for a style: the smoothing whose sampled walks' jerk is
    nearest target_jerk in log ratio."""
    from . import synthesis
    if not (target_jerk > 0 and math.isfinite(target_jerk)):
        raise ValueError(f"target jerk must be positive, got {target_jerk}")
    measured = {}
    for sigma in SIGMAS:
        clips = []
        for k in range(walks):
            g = synthesis.generate_motion(library, style=style, steps=steps, seed=seed + k,
                                          action=action, smooth=sigma)
            clips.append((g.positions, g.frame_time))
        measured[sigma] = pooled_jerk(clips)
    best = min(SIGMAS, key=lambda s: abs(math.log(max(measured[s], 1e-9) / target_jerk)))
    return float(best), measured


__all__ = ["SIGMAS", "calibrate_smoothing", "pooled_jerk"]
