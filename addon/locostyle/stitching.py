"""Joining sampled primitives into one motion, in the 66-number feature space.

Every primitive clip is body-local (its pose channels) plus root velocities, so a clip
"starts where the last one ended" simply by continuing the integration of the root
velocities: the clips are concatenated in feature space and integrated once
(``features.features_to_positions``) from the start position and heading. The seam
frame is shared: clip k-1's last frame and clip k's first frame become their mean,
and the pose and velocity jump at the seam is spread over ``blend`` frames on both sides
(raised cosine), so neither joints nor the root jump or kink.

``integrate_root`` integrates root trajectories of many candidate clips at once
(used to choose the candidate that best follows a path).
"""
from __future__ import annotations

from typing import List, Sequence, Tuple

import numpy as np

from .features import TURN_VELOCITY, VELOCITY_X, VELOCITY_Z

DEFAULT_BLEND = 10  # frames on each side of a seam (0.33 s at 30 fps)


def _fade(n: int) -> np.ndarray:
    """n weights falling smoothly from 1 (at the seam) towards 0 (raised cosine)."""
    k = np.arange(n, dtype=np.float64)
    return (0.5 * (1.0 + np.cos(np.pi * k / n))).astype(np.float32)


def stitch(clips: Sequence[np.ndarray], blend: int = DEFAULT_BLEND) -> Tuple[np.ndarray, List[Tuple[int, int]]]:
    """Concatenate (n_k, 66) feature clips into (F, 66) with seam blending.

    At each seam the last frame of clip k-1 and the first frame of clip k become one
    frame, their mean; the difference between them (pose and the three root velocities)
    is spread over ``blend`` frames on each side with a raised-cosine weight, half on
    each side, so poses and velocities are continuous and change smoothly (a one-sided
    linear ramp left a kink in every joint's velocity: jerk near seams twice the rest).
    Returns the features and (start_frame, n_frames) of each clip in the result."""
    if not clips:
        raise ValueError("stitch: no clip to join")
    parts = [np.array(clips[0], dtype=np.float32, copy=True)]
    spans = [(0, parts[0].shape[0])]
    total = parts[0].shape[0]
    for clip in clips[1:]:
        c = np.array(clip, dtype=np.float32, copy=True)
        if c.shape[0] < 2:
            raise ValueError(f"stitch: every clip needs at least 2 frames, got {c.shape[0]}")
        prev = parts[-1]
        half = 0.5 * (prev[-1] - c[0])       # (66,) half the jump at the seam
        nb_after = min(blend, c.shape[0] - 1)
        nb_before = min(blend, prev.shape[0] - 1)
        if blend > 0:
            c[:nb_after + 1] += _fade(nb_after + 1)[:, None] * half[None]
            prev[prev.shape[0] - nb_before - 1:] -= _fade(nb_before + 1)[::-1, None] * half[None]
        else:
            prev[-1, 63:] = c[0, 63:]        # the interval after the seam belongs to clip k
        parts.append(c[1:])
        spans.append((total - 1, c.shape[0]))
        total += c.shape[0] - 1
    return np.concatenate(parts, axis=0), spans


def integrate_root(clips: np.ndarray, durations: np.ndarray, position: Sequence[float],
                   heading: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root trajectories of K candidate clips (K, T, 66) played over `durations` (K,)
    seconds from one start (x, z) and heading. Returns (trajectories (K, T, 2), end
    positions (K, 2), end headings (K,)), the same scheme as features_to_positions."""
    c = np.asarray(clips, dtype=np.float64)
    K, T = c.shape[0], c.shape[1]
    dt = (np.asarray(durations, dtype=np.float64) / max(T - 1, 1))[:, None]
    w = c[:, :-1, TURN_VELOCITY] * dt
    h = np.concatenate([np.full((K, 1), heading), heading + np.cumsum(w, axis=1)], axis=1)
    vx, vz = c[:, :-1, VELOCITY_X], c[:, :-1, VELOCITY_Z]
    hm = h[:, :-1] + 0.5 * w            # midpoint heading, as features_to_positions
    cs, sn = np.cos(hm), np.sin(hm)
    dx = (vx * cs + vz * sn) * dt
    dz = (-vx * sn + vz * cs) * dt
    traj = np.zeros((K, T, 2))
    traj[:, 0, 0], traj[:, 0, 1] = position[0], position[1]
    traj[:, 1:, 0] = position[0] + np.cumsum(dx, axis=1)
    traj[:, 1:, 1] = position[1] + np.cumsum(dz, axis=1)
    return traj, traj[:, -1], h[:, -1]


#: seconds of the walk's end that ``settle`` plays out slowing down (twice as long)
SETTLE_SECONDS = 0.4


def settle(features: np.ndarray, frame_time: float,
           seconds: float = SETTLE_SECONDS) -> np.ndarray:
    """The walk brought to rest on its last frame: its last ``seconds`` are played out
    over twice that time at a rate falling smoothly from 1 to 0 (``1 - smoothstep``), so
    the root's velocity and acceleration are continuous and end at zero, on the same
    spot and heading as before (the same ground distance is covered, only more slowly).
    The last frame is the final touchdown, both feet planted: the character arrives
    standing. Returns (F + about seconds / frame_time, 66) features."""
    f = np.asarray(features, dtype=np.float32)
    n = f.shape[0]
    k = int(round(float(seconds) / float(frame_time)))
    k = min(k, n - 1)
    if k < 2:
        return f.copy()
    head, tail = f[: n - k - 1], f[n - k - 1:]          # tail: k + 1 frames, k intervals
    m = 2 * k                                           # the tail's intervals, played out
    u = np.arange(m + 1, dtype=np.float64) / m
    rate = 1.0 - u * u * (3.0 - 2.0 * u)                # 1 -> 0, flat at both ends
    # source position (in tail intervals) reached at each new frame: the integral of the
    # rate, 2k * (u - u^3 + u^4 / 2), which ends at k
    src = m * (u - u ** 3 + 0.5 * u ** 4)
    src = np.clip(src, 0.0, float(k))
    i0 = np.minimum(np.floor(src).astype(np.int64), k - 1)
    w = (src - i0)[:, None]
    out = (1.0 - w) * tail[i0].astype(np.float64) + w * tail[i0 + 1].astype(np.float64)
    out[:, [VELOCITY_X, VELOCITY_Z, TURN_VELOCITY]] *= rate[:, None]
    # the sums of the frames after the junction, as the integration sees them: kept equal
    # to the source's (the rule above is exact only in the limit of many frames)
    for ch in ((VELOCITY_X, VELOCITY_Z), (TURN_VELOCITY,)):
        want = np.linalg.norm(tail[1:, ch].astype(np.float64).sum(axis=0))
        got = np.linalg.norm(out[1:, ch].sum(axis=0))
        if got > 1e-9 and want > 1e-9:
            out[1:, ch] *= want / got
    return np.concatenate([head, out.astype(np.float32)], axis=0)
