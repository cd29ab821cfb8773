"""Quality measures of generated motion, comparable with real capture.

**Physical figures** (``physical_stats``, ``measure_bvh``): the same definitions as the
independent evaluator in ../shared/eval (``metrics.py``; it is not imported: they are
re-implemented here on our own BVH reader). Every clip is first turned into the 21
canonical joints in centimetres, Y up, and resampled linearly to 30 fps (a frame time within
0.01 % of an integer rate is snapped to it). Then, for the four foot joints Foot_L, Toes_L,
Foot_R and Toes_R, each on its own:

* **contact**: the joint's floor is its own 2nd percentile height over the clip; it is in
  contact on a frame when it is less than 3 cm above that floor AND its horizontal speed
  (central difference, ``np.gradient``) is below 50 cm/s;
* ``contact_frac``: fraction of the foot-joint frames in contact;
* ``skate_speed_cm_s``: mean horizontal speed of the joints while in contact (real walks
  about 9 cm/s, runs 15);
* ``skate_frac``: fraction of the contact frames faster than 10 cm/s (real walks about 0.3);
* ``anchor_speed_cm_s``: mean over frames of the speed of the slowest of the four joints
  (no contact test; real walks about 5 cm/s);
* ``bone_cv_max_pct``: per bone, the coefficient of variation of its length over the frames
  in %; the maximum over the 20 bones per file, averaged over files
  (``bone_cv_worst_pct``: the worst file);
* ``jerk_m_s3``: mean joint jerk magnitude, the third difference times 30^3, in m/s^3, over
  all joints and frames (pooled over files weighted by frames; real walks about 130).

Sets are pooled as the evaluator pools them: contact figures over all contact frames of all
files, the anchor speed and jerk over all frames.

Older measures, kept for the benchmarks:

* **foot sliding** (``foot_sliding_cm_s``): mean horizontal speed (cm/s) of the ankle and toe
  joints while their foot is planted (``locostyle.contacts``, the detector of the pipeline);
* **bone-length consistency** (``bone_length_std_cm``): standard deviation over frames of
  each bone's length, averaged over the 20 bones (cm; 0 for a rigid skeleton);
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

# ---------------------------------------------------------------- physical figures
# (the definitions of ../shared/eval/metrics.py; thresholds in cm and cm/s)
EVAL_FPS = 30.0
FLOOR_PERCENTILE = 2.0
CONTACT_HEIGHT_CM = 3.0
CONTACT_SPEED_CM_S = 50.0
SLIDE_SPEED_CM_S = 10.0
FOOT_JOINTS = (sk.FOOT_L, sk.TOES_L, sk.FOOT_R, sk.TOES_R)
PHYSICAL_KEYS = ("contact_frac", "skate_speed_cm_s", "skate_frac", "anchor_speed_cm_s",
                 "bone_cv_max_pct", "bone_cv_worst_pct", "jerk_m_s3")


def snap_fps(frame_time: float) -> float:
    """Frames per second of a frame time, snapped to an integer rate within 0.01 %
    (0.0333333 s -> 30)."""
    if not frame_time > 0:
        raise ValueError(f"frame_time must be positive, got {frame_time}")
    fps = 1.0 / float(frame_time)
    r = round(fps)
    return float(r) if abs(fps - r) < 1e-4 * fps else fps


def resample(x: np.ndarray, fps_in: float, fps_out: float = EVAL_FPS) -> np.ndarray:
    """Linearly resample a (F, ...) array along time from fps_in to fps_out (unchanged
    within 0.1 % of fps_out)."""
    x = np.asarray(x)
    if abs(fps_in - fps_out) < 1e-3 * fps_out or len(x) < 2:
        return x
    n = x.shape[0]
    t = np.arange(int(np.floor((n - 1) * fps_out / fps_in)) + 1) * fps_in / fps_out
    i0 = np.minimum(np.floor(t).astype(int), n - 2)
    w = (t - i0).reshape((-1,) + (1,) * (x.ndim - 1))
    return x[i0] * (1 - w) + x[i0 + 1] * w


def eval_space(positions: np.ndarray, frame_time: float) -> np.ndarray:
    """Canonical positions (F, 21, 3) in metres -> float64 centimetres at 30 fps."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (sk.N_JOINTS, 3):
        raise ValueError(f"positions must have shape (frames, 21, 3), got {pos.shape}")
    return resample(100.0 * pos, snap_fps(frame_time))


def foot_joint_contacts(pos_cm: np.ndarray, height_cm: float = CONTACT_HEIGHT_CM,
                        speed_cm_s: float = CONTACT_SPEED_CM_S) -> Tuple[np.ndarray, np.ndarray]:
    """Contacts (F, 4) bool and horizontal speeds (F, 4) cm/s of Foot_L, Toes_L, Foot_R,
    Toes_R in 30 fps centimetre positions (``eval_space``): within height_cm of the joint's
    own 2nd percentile height and slower than speed_cm_s (central difference)."""
    q = np.asarray(pos_cm, dtype=np.float64)[:, FOOT_JOINTS]
    if len(q) < 2:
        raise ValueError("foot contacts need at least 2 frames")
    h = q[..., 1] - np.percentile(q[..., 1], FLOOR_PERCENTILE, axis=0)
    v = np.linalg.norm(np.gradient(q[..., [0, 2]], axis=0), axis=-1) * EVAL_FPS
    return (h < height_cm) & (v < speed_cm_s), v


def bone_cv_pct(pos: np.ndarray) -> np.ndarray:
    """Coefficient of variation (%) over frames of each of the 20 canonical bone lengths."""
    lengths = sk.bone_lengths(np.asarray(pos, dtype=np.float64))
    return 100.0 * lengths.std(0) / np.maximum(lengths.mean(0), 1e-9)


def jerk_m_s3(pos_cm: np.ndarray) -> float:
    """Mean joint jerk magnitude (m/s^3) of 30 fps centimetre positions: third difference
    times 30^3, over all joints and frames (NaN below 4 frames)."""
    pos_cm = np.asarray(pos_cm, dtype=np.float64)
    if len(pos_cm) < 4:
        return float("nan")
    return float(np.linalg.norm(np.diff(pos_cm, 3, axis=0), axis=-1).mean() * EVAL_FPS ** 3 / 100)


def physical_file_stats(positions: np.ndarray, frame_time: float) -> dict:
    """Sums of one clip (metres, any frame rate) for pooling over a set (``pool_physical``)."""
    pos = eval_space(positions, frame_time)
    c, v = foot_joint_contacts(pos)
    return {"frames": int(len(pos)), "contact": int(c.sum()), "joint_frames": int(c.size),
            "speed_sum": float(v[c].sum()), "sliding": int((v[c] > SLIDE_SPEED_CM_S).sum()),
            "anchor_sum": float(v.min(1).sum()), "bone_cv_max": float(bone_cv_pct(pos).max()),
            "jerk": jerk_m_s3(pos)}


def pool_physical(stats: Sequence[dict]) -> dict:
    """Set figures (``PHYSICAL_KEYS``) from per-file sums, pooled as ../shared/eval does."""
    if not stats:
        return {k: float("nan") for k in PHYSICAL_KEYS}
    c = sum(s["contact"] for s in stats)
    fr = np.array([s["frames"] for s in stats], dtype=np.float64)
    cv = np.array([s["bone_cv_max"] for s in stats])
    jerk = np.array([s["jerk"] for s in stats])
    return {"contact_frac": c / max(sum(s["joint_frames"] for s in stats), 1),
            "skate_speed_cm_s": sum(s["speed_sum"] for s in stats) / max(c, 1),
            "skate_frac": sum(s["sliding"] for s in stats) / max(c, 1),
            "anchor_speed_cm_s": sum(s["anchor_sum"] for s in stats) / fr.sum(),
            "bone_cv_max_pct": float(cv.mean()), "bone_cv_worst_pct": float(cv.max()),
            "jerk_m_s3": float(np.nansum(jerk * fr) / fr.sum())}


def physical_stats(clips: Sequence[Clip]) -> dict:
    """Physical figures (``PHYSICAL_KEYS``) of a set of clips (positions metres, frame_time)."""
    return pool_physical([physical_file_stats(p, ft) for p, ft in clips])


def load_clip(path_or_motion) -> Clip:
    """(positions float64 (F, 21, 3) metres Y up, frame_time) of a BVH file as a user gets it:
    read with locostyle.bvh, mapped onto the canonical joints and converted to metres like
    ``dataset.load_canonical`` (units detected from the leg length). A file whose
    head-above-feet direction is mostly along Z is rotated to Y up, as ../shared/eval does."""
    from . import dataset
    motion = dataset.read_motion(path_or_motion)
    if motion.n_frames < 2:
        raise ValueError(f"{motion.path or 'motion'}: fewer than 2 frames")
    idx = sk.map_motion(motion)
    scale = dataset.resolve_scale(motion, "auto", idx)
    pos = np.asarray(motion.positions(), dtype=np.float64)[:, idx] * scale
    up = np.median(pos[:, sk.JOINT_INDEX["Head"]] - pos[:, FOOT_JOINTS].mean(1), axis=0)
    if abs(up[2]) > abs(up[1]):     # Z up -> Y up, a proper rotation about X
        sg = 1.0 if up[2] > 0 else -1.0
        pos = np.stack([pos[..., 0], sg * pos[..., 2], -sg * pos[..., 1]], -1)
    return pos, float(motion.frame_time)


def measure_bvh(path_or_motion) -> dict:
    """Physical figures (``PHYSICAL_KEYS``) of one BVH file, read back with our reader."""
    return physical_stats([load_clip(path_or_motion)])


# ---------------------------------------------------------------- older measures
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
    """Older figures of a set of motions: foot sliding (pipeline detector), bone-length std
    and diversity (``evaluate`` reports the physical figures of ../shared/eval instead)."""
    sliding = [foot_sliding_cm_s(p, ft) for p, ft in clips]
    bones = [bone_length_std_cm(p) for p, ft in clips]
    inst = primitive_instances(clips, action)
    return {"motions": len(clips), "frames": int(sum(len(p) for p, _ in clips)),
            "foot_sliding_cm_s": float(np.mean(sliding)) if sliding else float("nan"),
            "bone_length_std_cm": float(np.mean(bones)) if bones else float("nan"),
            "diversity_cm": diversity_cm(inst),
            "primitive_instances": {k: int(len(v)) for k, v in sorted(inst.items())}}


def set_stats(clips: Sequence[Clip], action: str = "walk") -> dict:
    """What ``evaluate`` reports for one set: counts, the physical figures
    (``PHYSICAL_KEYS``, ../shared/eval's definitions) and the primitive diversity."""
    inst = primitive_instances(clips, action)
    out = {"motions": len(clips), "frames": int(sum(len(p) for p, _ in clips)),
           "seconds": float(sum(len(p) * ft for p, ft in clips))}
    out.update(physical_stats(clips))
    out.update(diversity_cm=diversity_cm(inst),
               primitive_instances={k: int(len(v)) for k, v in sorted(inst.items())})
    return out


def load_clips(paths: Iterable) -> List[Clip]:
    """(positions float64 metres, frame_time) of BVH files (folders expand to their .bvh
    files), read as a user gets them (``load_clip``)."""
    from . import dataset
    files = dataset.find_files([os.fspath(p) for p in paths])
    return [load_clip(f) for f in files]


def evaluate(generated: Sequence[Clip], reference: Sequence[Clip], library=None,
             action: str = "walk") -> dict:
    """All measures for generated motion against reference motion: per set ``set_stats``,
    and the Gram style distance of generated from reference."""
    if not generated:
        raise ValueError("evaluate: no generated motion")
    if not reference:
        raise ValueError("evaluate: no reference motion")
    gen = set_stats(generated, action)
    ref = set_stats(reference, action)
    stats = frame_stats(reference) if library is None else None
    g_ref = gram_features(reference, library, stats)
    return {"generated": gen, "reference": ref,
            "gram_distance": gram_distance(gram_features(generated, library, stats), g_ref),
            "gram_space": "convae" if library is not None else "frames",
            "definitions": "../shared/eval/metrics.py (contacts per foot joint, 30 fps, cm)"}
