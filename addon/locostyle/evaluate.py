"""Quality measures of generated motion, comparable with real capture.

* **foot sliding**: mean horizontal speed (cm/s) of the ankle and toe joints while their
  foot is planted (``locostyle.contacts``: the same detector for real and generated motion);
* **bone-length consistency**: standard deviation over frames of each bone's length,
  averaged over the 20 bones (cm; 0 for a rigid skeleton);
* **diversity**: mean pairwise distance between instances of the same primitive (every
  motion segmented, each instance resampled to 60 frames, body-local joint positions,
  RMS over joints and frames, cm), averaged over primitives weighted by pair count;
* **Gram style distance**: relative Frobenius distance ``||G(a) - G(b)|| / ||G(b)||``
  between the mean normalised Gram matrices of two sets of motions, in the feature space
  of a library's conv encoder (``gram_features``), or, without a library, of the
  normalised 66-number frames.
"""
from __future__ import annotations

import os
from typing import Dict, Iterable, List, Sequence, Tuple

import numpy as np

from . import contacts as ct
from . import features as fe
from . import skeleton as sk
from . import windows

Clip = Tuple[np.ndarray, float]  # (positions (F, 21, 3) metres, frame_time)


def foot_sliding_cm_s(positions: np.ndarray, frame_time: float) -> float:
    return 100.0 * ct.foot_sliding(positions, frame_time)


def bone_length_std_cm(positions: np.ndarray) -> float:
    lengths = sk.bone_lengths(np.asarray(positions, dtype=np.float64))
    return float(100.0 * lengths.std(axis=0).mean()) if len(lengths) > 1 else 0.0


def primitive_instances(clips: Sequence[Clip], action: str = "walk", length: int = 60
                        ) -> Dict[str, np.ndarray]:
    """{primitive: (n, length, 63) body-local joint positions} over all clips."""
    from . import segmentation
    out: Dict[str, List[np.ndarray]] = {}
    for pos, ft in clips:
        try:
            prims = segmentation.segment(pos, ft, action)
        except ValueError:
            continue
        if not prims:
            continue
        feat = fe.positions_to_features(pos, ft)
        for name, (c, _) in segmentation.extract_instances(feat, prims, length).items():
            out.setdefault(name, []).append(c[:, :, :63])
    return {k: np.concatenate(v) for k, v in out.items()}


def diversity_cm(instances: Dict[str, np.ndarray], max_per_primitive: int = 200,
                 seed: int = 0) -> float:
    """Mean pairwise RMS distance (cm) between instances of the same primitive."""
    rng = np.random.default_rng(seed)
    total, pairs = 0.0, 0
    for name, x in sorted(instances.items()):
        if len(x) < 2:
            continue
        if len(x) > max_per_primitive:
            x = x[rng.choice(len(x), max_per_primitive, replace=False)]
        flat = x.reshape(len(x), -1, 3).astype(np.float64)
        n = len(flat)
        d = np.sqrt(((flat[:, None] - flat[None]) ** 2).sum(-1).mean(-1))
        iu = np.triu_indices(n, 1)
        total += float(d[iu].sum())
        pairs += len(iu[0])
    return 100.0 * total / pairs if pairs else float("nan")


def frame_stats(clips: Sequence[Clip]) -> Tuple[np.ndarray, np.ndarray]:
    """Per-channel mean and std of the 66-number frames of motions."""
    frames = np.concatenate([fe.positions_to_features(p, ft) for p, ft in clips]).astype(np.float64)
    return frames.mean(0), np.maximum(frames.std(0), 1e-4)


def gram_features(clips: Sequence[Clip], library=None, stats=None) -> np.ndarray:
    """Mean normalised Gram matrix of motions: ConvAE feature maps of their 60-frame windows
    (library given) or their 66-number frames normalised with stats (mean, std) (no
    library; stats of the reference motion, so that both sides are scaled alike)."""
    from . import nn
    feats = [fe.positions_to_features(p, ft) for p, ft in clips]
    if library is not None:
        w = library.convae_config["window"]
        wins = np.concatenate([windows.make_windows(f, w, w // 2, pad=True) for f in feats])
        y = library.convae().encode(library.normalise(wins))
        return np.asarray(nn.gram_mean(y), dtype=np.float64)
    frames = np.concatenate(feats).astype(np.float64)
    mean, std = stats if stats is not None else frame_stats(clips)
    z = (frames - mean) / std
    return z.T @ z / len(z)


def gram_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Relative Frobenius distance of Gram a from reference Gram b."""
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


def motion_stats(clips: Sequence[Clip], action: str = "walk") -> dict:
    """Foot sliding, bone-length std and diversity of a set of motions."""
    sliding = [foot_sliding_cm_s(p, ft) for p, ft in clips]
    bones = [bone_length_std_cm(p) for p, ft in clips]
    inst = primitive_instances(clips, action)
    return {"motions": len(clips), "frames": int(sum(len(p) for p, _ in clips)),
            "foot_sliding_cm_s": float(np.mean(sliding)) if sliding else float("nan"),
            "bone_length_std_cm": float(np.mean(bones)) if bones else float("nan"),
            "diversity_cm": diversity_cm(inst),
            "primitive_instances": {k: int(len(v)) for k, v in sorted(inst.items())}}


def load_clips(paths: Iterable) -> List[Clip]:
    """(positions, frame_time) of BVH files (folders expand to their .bvh files)."""
    from . import dataset
    files = dataset.find_files([os.fspath(p) for p in paths])
    return [dataset.load_canonical(f) for f in files]


def evaluate(generated: Sequence[Clip], reference: Sequence[Clip], library=None,
             action: str = "walk") -> dict:
    """All measures for generated motion against reference motion."""
    if not generated:
        raise ValueError("evaluate: no generated motion")
    if not reference:
        raise ValueError("evaluate: no reference motion")
    gen = motion_stats(generated, action)
    ref = motion_stats(reference, action)
    stats = frame_stats(reference) if library is None else None
    g_ref = gram_features(reference, library, stats)
    return {"generated": gen, "reference": ref,
            "gram_distance": gram_distance(gram_features(generated, library, stats), g_ref),
            "gram_space": "convae" if library is not None else "frames"}
