"""Key reduction for baked animation: keep only the keys a curve needs.

A per-frame bake gives every channel a key on every frame: exact, but far too dense for
an animator to edit.  This module chooses, per channel, the few frames whose keys (Bezier
keys with aligned handles along the curve's tangent) reproduce the per-frame values, and
then checks the result where it matters: the joint positions, through forward
kinematics, at every frame.  Where a joint strays farther than the tolerance, keys are
added to the channels that move it, until every joint of every frame is within it.

No ``bpy`` here.  The Blender layer writes the chosen keys, evaluates the curves Blender
actually made (``FCurve.evaluate``) and hands them back to ``refine`` so the tolerance
holds for what Blender plays, not only for this module's model of it.

- ``key_handles`` / ``hermite_curve``: Bezier keys whose handles lie on the sampled
  curve's tangent, a third of the way to the neighbouring keys (Blender plays such a span
  as the cubic Hermite of its ends), and their values at any frame.
- ``reduce_channel(values, tol)``: the kept frame indices of one channel.
- ``bone_points`` / ``bone_influence``: FK of Blender bone channels (location and
  quaternion in each bone's rest space) to head and tail positions, and which channels
  move which point.
- ``reduce_pose(...)``: every channel reduced, then refined until the points hold.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .rotations import quaternions_to_matrices

def key_handles(frames: np.ndarray, values: np.ndarray, slopes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right Bezier handles ((K, 2) each) for keys at (frames, values) with the
    given slopes (value per frame): on the tangent, a third of the interval to the
    neighbouring key on each side (so the curve's time runs linearly and each span is
    exactly the cubic Hermite of its ends); the two handles of a key are collinear
    (Blender's ALIGNED handle type) and the ends get flat outer handles."""
    x = np.asarray(frames, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    m = np.asarray(slopes, dtype=np.float64)
    gaps = np.diff(x)
    before = np.concatenate([[gaps[0] if len(gaps) else 1.0], gaps]) / 3.0
    after = np.concatenate([gaps, [gaps[-1] if len(gaps) else 1.0]]) / 3.0
    left = np.stack([x - before, y - m * before], axis=1)
    right = np.stack([x + after, y + m * after], axis=1)
    return left, right


def hermite_curve(frames: np.ndarray, values: np.ndarray, slopes: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Values at ``at`` of the F-Curve with keys (frames, values) and the handles of
    ``key_handles`` (cubic Hermite spans), constant before the first and after the last
    key (Blender's constant extrapolation)."""
    x = np.asarray(frames, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    m = np.asarray(slopes, dtype=np.float64)
    at = np.asarray(at, dtype=np.float64)
    if len(x) == 1:
        return np.full(at.shape, y[0])
    seg = np.clip(np.searchsorted(x, at, side="right") - 1, 0, len(x) - 2)
    h = x[seg + 1] - x[seg]
    s = np.clip((at - x[seg]) / h, 0.0, 1.0)
    s2, s3 = s * s, s * s * s
    out = ((2 * s3 - 3 * s2 + 1) * y[seg] + (s3 - 2 * s2 + s) * h * m[seg]
           + (-2 * s3 + 3 * s2) * y[seg + 1] + (s3 - s2) * h * m[seg + 1])
    out = np.where(at <= x[0], y[0], out)
    return np.where(at >= x[-1], y[-1], out)


def slopes_of(values: np.ndarray) -> np.ndarray:
    """Per-frame slopes of a sampled channel (central differences, one-sided at the ends)."""
    values = np.asarray(values, dtype=np.float64)
    return np.gradient(values) if len(values) > 1 else np.zeros_like(values)


def evaluate_kept(values: np.ndarray, kept: np.ndarray, slopes: np.ndarray | None = None) -> np.ndarray:
    """The curve keyed at frame indices ``kept`` (values and slopes of the samples
    there) at every frame."""
    values = np.asarray(values, dtype=np.float64)
    slopes = slopes_of(values) if slopes is None else slopes
    frames = np.arange(len(values), dtype=np.float64)
    kept = np.asarray(kept, dtype=np.int64)
    return hermite_curve(frames[kept], values[kept], slopes[kept], frames)


def reduce_channel(values: np.ndarray, tol: float, max_span: int = 64) -> np.ndarray:
    """Sorted frame indices to key so that the curve through them stays within ``tol``
    of ``values`` at every frame.  With the handles on the sampled curve's tangent each
    span between two keys depends on its two ends only, so a forward sweep chooses from
    each key the farthest next key (at most ``max_span`` frames on) whose span holds
    every frame in between within ``tol``.  A channel that never moves more than ``tol``
    keeps one key."""
    values = np.asarray(values, dtype=np.float64).ravel()
    n = len(values)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if n == 1 or float(np.abs(values - values[0]).max()) <= tol:
        return np.zeros(1, dtype=np.int64)
    slopes = slopes_of(values)
    kept, a = [0], 0
    while a < n - 1:
        hi = min(n - 1, a + max_span)
        ends = np.arange(a + 1, hi + 1)
        inner = np.arange(a + 1, hi + 1)
        h = (ends - a).astype(np.float64)[:, None]
        u = (inner[None, :] - a) / h                     # (candidate end, frame) in span units
        inside = u < 1.0
        u = np.where(inside, u, 0.0)
        u2, u3 = u * u, u * u * u
        curve = ((2 * u3 - 3 * u2 + 1) * values[a] + (u3 - 2 * u2 + u) * h * slopes[a]
                 + (-2 * u3 + 3 * u2) * values[ends][:, None] + (u3 - u2) * h * slopes[ends][:, None])
        bad = inside & (np.abs(curve - values[inner][None, :]) > tol)
        good = np.flatnonzero(~bad.any(axis=1))
        a = int(ends[good[-1]]) if len(good) else a + 1
        kept.append(a)
    return np.asarray(kept, dtype=np.int64)


# ---------------------------------------------------------------- bones

@dataclass
class BoneRig:
    """What forward kinematics of Blender pose bones needs: armature-space rest matrices
    (B, 4, 4), parent indices (-1 for a root; parents before children) and bone lengths
    (B,).  Channels are laid out per bone: location x, y, z, quaternion w, x, y, z."""
    rest: np.ndarray
    parents: Sequence[int]
    lengths: np.ndarray

    @property
    def n_bones(self) -> int:
        return len(self.parents)


def bone_points(rig: BoneRig, channels: np.ndarray) -> np.ndarray:
    """(F, 2B, 3) armature-space head (first B) and tail (last B) positions of every bone
    for channels (F, 7B) (Blender normalises the quaternions, so does this)."""
    channels = np.asarray(channels, dtype=np.float64)
    n_frames, b = len(channels), rig.n_bones
    ch = channels.reshape(n_frames, b, 7)
    basis = np.zeros((n_frames, b, 4, 4))
    basis[..., :3, :3] = quaternions_to_matrices(ch[..., 3:])
    basis[..., :3, 3] = ch[..., :3]
    basis[..., 3, 3] = 1.0
    rest = np.asarray(rig.rest, dtype=np.float64)
    pose = np.empty_like(basis)
    for j, p in enumerate(rig.parents):
        if p < 0:
            pose[:, j] = rest[j] @ basis[:, j]
        else:
            rel = np.linalg.inv(rest[p]) @ rest[j]
            pose[:, j] = pose[:, p] @ rel @ basis[:, j]
    heads = pose[..., :3, 3]
    tails = heads + pose[..., :3, 1] * np.asarray(rig.lengths, dtype=np.float64)[None, :, None]
    return np.concatenate([heads, tails], axis=1)


def bone_influence(parents: Sequence[int]) -> np.ndarray:
    """(2B, 7B) booleans: which channels move each head (first B) and tail: a head
    moves with its own location and its ancestors' locations and rotations; a tail
    also with its own rotation."""
    b = len(parents)
    out = np.zeros((2 * b, 7 * b), dtype=bool)
    for j in range(b):
        out[j, 7 * j:7 * j + 3] = True
        out[b + j, 7 * j:7 * j + 7] = True
        p = parents[j]
        while p >= 0:
            out[j, 7 * p:7 * p + 7] = True
            out[b + j, 7 * p:7 * p + 7] = True
            p = parents[p]
    return out


def channel_tolerances(rig: BoneRig, tol: float, share: float = 0.3) -> np.ndarray:
    """(7B,) a first tolerance per channel for a point tolerance ``tol`` (metres): a
    location channel ``share * tol``; a quaternion component ``share * tol / (2 r)``,
    ``r`` the farthest point it moves (a component error d turns the bone by about 2d
    radians).  The point check of ``reduce_pose`` makes the final guarantee."""
    rest = np.asarray(rig.rest, dtype=np.float64)
    zero = np.zeros((1, 7 * rig.n_bones))
    zero[0, 3::7] = 1.0
    points = bone_points(rig, zero)[0]
    influence = bone_influence(rig.parents)
    out = np.empty(7 * rig.n_bones)
    for j in range(rig.n_bones):
        moved = influence[:, 7 * j + 3]
        reach = float(np.linalg.norm(points[moved] - rest[j, :3, 3], axis=1).max(initial=0.0))
        out[7 * j:7 * j + 3] = share * tol
        out[7 * j + 3:7 * j + 7] = share * tol / max(2.0 * reach, 1e-3)
    return out


def point_errors(reference: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(F, P) distances between two point sets (F, P, 3)."""
    return np.linalg.norm(np.asarray(points) - np.asarray(reference), axis=-1)


def refine(values: np.ndarray, kept: list[np.ndarray], evaluated: np.ndarray, reference: np.ndarray,
           points_fn: Callable[[np.ndarray], np.ndarray], influence: np.ndarray,
           tolerances: np.ndarray, tol: float) -> tuple[list[np.ndarray], int]:
    """Add keys where the points of ``evaluated`` (F, C), the curves as played, stray
    more than ``tol`` from ``reference`` (F, P, 3): at each such frame, to the channels
    moving the point whose own error there is largest (relative to their tolerance;
    every channel within half of the largest).  Returns the new kept indices and the
    number of keys added (0: every point of every frame is within ``tol``)."""
    values = np.asarray(values, dtype=np.float64)
    err = point_errors(reference, points_fn(evaluated))
    bad_f, bad_p = np.nonzero(err > tol)
    if not len(bad_f):
        return kept, 0
    ratio = np.abs(np.asarray(evaluated, dtype=np.float64) - values) / np.asarray(tolerances)[None, :]
    add: dict[int, set[int]] = {}
    for f, p in zip(bad_f.tolist(), bad_p.tolist()):
        chans = np.flatnonzero(influence[p])
        r = ratio[f, chans]
        if not len(chans) or float(r.max()) <= 0.0:
            continue
        for c in chans[r >= 0.5 * r.max()].tolist():
            add.setdefault(c, set()).add(f)
    added = 0
    out = list(kept)
    for c, frames in add.items():
        new = np.union1d(out[c], sorted(frames)).astype(np.int64)
        added += len(new) - len(out[c])
        out[c] = new
    return out, added


@dataclass
class Reduction:
    """The result of ``reduce_pose``: kept frame indices per channel, the model's
    largest point error (metres) and key counts."""
    kept: list[np.ndarray]
    max_error: float
    keys: int
    keys_per_frame: int
    rounds: int


def reduce_pose(values: np.ndarray, points_fn: Callable[[np.ndarray], np.ndarray], influence: np.ndarray,
                tolerances: np.ndarray, tol: float, max_rounds: int = 50) -> Reduction:
    """Reduce every channel of ``values`` (F, C) to its own tolerance, then add keys
    until the points (``points_fn(channels) -> (F, P, 3)``) of the model curves stay
    within ``tol`` of those of ``values`` at every frame.  ``keys_per_frame`` counts the
    keys of a per-frame bake (a channel that never moves counts one)."""
    values = np.asarray(values, dtype=np.float64)
    n_frames, n_channels = values.shape
    reference = points_fn(values)
    kept = [reduce_channel(values[:, c], float(tolerances[c])) for c in range(n_channels)]
    rounds = 0
    evaluated = np.stack([evaluate_kept(values[:, c], kept[c]) for c in range(n_channels)], axis=1)
    for rounds in range(1, max_rounds + 1):
        kept, added = refine(values, kept, evaluated, reference, points_fn, influence, tolerances, tol)
        if not added:
            break
        evaluated = np.stack([evaluate_kept(values[:, c], kept[c]) for c in range(n_channels)], axis=1)
    err = float(point_errors(reference, points_fn(evaluated)).max(initial=0.0))
    still = [float(np.abs(values[:, c] - values[0, c]).max()) for c in range(n_channels)]
    per_frame = sum(n_frames if s > 0 else 1 for s in still)
    return Reduction(kept, err, sum(len(k) for k in kept), per_frame, rounds)
