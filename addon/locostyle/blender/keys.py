"""Fast keyframe writing: ``keyframe_points.add`` + ``foreach_set``.

(``keyframe_insert`` per frame is three orders of magnitude slower; see the field notes.)
"""
from __future__ import annotations

from typing import Iterable

import bpy
import numpy as np

from . import compat

LINEAR = 1  # the enum value of 'LINEAR' in FCurveKeyframePoints.interpolation
BEZIER = 2  # ... of 'BEZIER'


def new_action(obj: bpy.types.ID, name: str) -> bpy.types.Action:
    """A fresh action assigned to ``obj`` (animation data created when missing)."""
    action = compat.new_action(name, obj)
    compat.assign_action(obj, action)
    return action


def write_curve(action: bpy.types.Action, data_path: str, index: int, values: np.ndarray,
                frame_start: float = 1.0, group: str | None = None, constant_tol: float = 0.0,
                frames: np.ndarray | None = None) -> bpy.types.FCurve:
    """One F-Curve with a linear key per value, frames ``frame_start, frame_start+1, ...``
    (or the given ``frames``).  A curve whose values stay within ``constant_tol`` of its
    first value gets a single key, which evaluates identically at every frame."""
    values = np.asarray(values, dtype=np.float32).ravel()
    fcurve = compat.find_fcurve(action, data_path, index)
    if fcurve is None:
        fcurve = compat.new_fcurve(action, data_path, index, group or "")
    else:
        fcurve.keyframe_points.clear()
    if frames is None:
        frames = frame_start + np.arange(values.size, dtype=np.float32)
    if constant_tol >= 0 and values.size > 1 and float(np.abs(values - values[0]).max()) <= constant_tol:
        values, frames = values[:1], np.asarray(frames[:1], dtype=np.float32)
    n = values.size
    co = np.empty((n, 2), dtype=np.float32)
    co[:, 0] = frames
    co[:, 1] = values
    points = fcurve.keyframe_points
    points.add(n)
    flat = co.ravel()
    points.foreach_set("co", flat)
    points.foreach_set("interpolation", np.full(n, LINEAR, dtype=np.int8))
    # Linear keys in increasing frame order need neither the sort nor the automatic
    # handles of fcurve.update(); handles on the key itself keep the curve well formed
    # (Blender recomputes them whenever a key is edited).
    points.foreach_set("handle_left", flat)
    points.foreach_set("handle_right", flat)
    return fcurve


def write_bezier_curve(action: bpy.types.Action, data_path: str, index: int, frames: np.ndarray,
                       values: np.ndarray, slopes: np.ndarray, group: str | None = None) -> bpy.types.FCurve:
    """One F-Curve of Bezier keys at ``frames`` with ``values`` and aligned handles on
    the tangent ``slopes`` (value per frame), a third of the way to each neighbouring
    key (``locostyle.keyreduce.key_handles``): what key reduction writes.  An existing
    curve for the same channel is emptied first."""
    from .. import keyreduce

    fcurve = compat.find_fcurve(action, data_path, index)
    if fcurve is None:
        fcurve = compat.new_fcurve(action, data_path, index, group or "")
    else:
        fcurve.keyframe_points.clear()
    frames = np.asarray(frames, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    left, right = keyreduce.key_handles(frames, values, slopes)
    n = len(frames)
    points = fcurve.keyframe_points
    points.add(n)
    points.foreach_set("co", np.stack([frames, values], axis=1).astype(np.float32).ravel())
    points.foreach_set("interpolation", np.full(n, BEZIER, dtype=np.int8))
    # (foreach_set does not set handle types: one assignment per key, about 1 us each;
    # before the handles, since a type change realigns them)
    for point in points:
        point.handle_left_type = point.handle_right_type = 'ALIGNED'
    points.foreach_set("handle_left", left.astype(np.float32).ravel())
    points.foreach_set("handle_right", right.astype(np.float32).ravel())
    return fcurve


def evaluate_curves(fcurves, frames: np.ndarray) -> np.ndarray:
    """(F, C) values Blender plays for each F-Curve at each frame (``FCurve.evaluate``)."""
    frames = [float(f) for f in frames]
    return np.array([[fc.evaluate(f) for fc in fcurves] for f in frames], dtype=np.float64)


def write_curves(action: bpy.types.Action, curves: Iterable[tuple[str, int, str, np.ndarray]],
                 frame_start: float = 1.0, constant_tol: float = 0.0) -> int:
    """Write many curves ``(data_path, index, group, values)``; returns the key count."""
    total = 0
    for data_path, index, group, values in curves:
        fc = write_curve(action, data_path, index, values, frame_start, group, constant_tol)
        total += len(fc.keyframe_points)
    return total


class KeyWriter:
    """Writes many F-Curves that share one frame range ``frame_start .. frame_start+n-1``
    with one linear key per frame, or one key for a curve that stays within
    ``constant_tol`` of its first value (it evaluates identically at every frame).

    The (n, 2) key buffer and the interpolation buffer are allocated once and reused by
    every curve, so the per-curve work is one ``keyframe_points.add`` and four
    ``foreach_set`` calls on memory that is already mapped.  What a keyframe import
    costs is mostly Blender's: ``add`` allocates 72 bytes per key and the depsgraph
    copies them again, and on a VM where a first-touch page fault is expensive those
    faults dominate (bench/RESULTS.md, blender section).

    ``samples=True`` stores a varying curve as sampled points (``FCurve.sampled_points``,
    what Graph Editor > Key > Bake makes) instead of keyframes: one value per frame,
    evaluated exactly like linear keys (linear between frames, constant outside), in 16
    bytes per frame (an ``FPoint``) instead of 72 (a ``BezTriple``), so 4.5 times less
    memory to write and for the depsgraph to copy.  They are not editable point by
    point until converted back to keys (Graph Editor > Key > Un-Bake).  Constant curves
    keep their single keyframe.
    """

    def __init__(self, action: bpy.types.Action, n_frames: int, frame_start: int = 1, samples: bool = False):
        self.action = action
        self.samples = bool(samples)
        self.frame_start = int(frame_start)
        self.n = int(n_frames)
        self.co = np.empty((self.n, 2), dtype=np.float32)
        self.co[:, 0] = frame_start + np.arange(self.n, dtype=np.float32)
        self.flat = self.co.ravel()
        self.linear = np.full(self.n, LINEAR, dtype=np.int8)
        self.keys = 0

    def write(self, data_path: str, index: int, values: np.ndarray, group: str = "",
              constant_tol: float = 0.0, varies: bool | None = None) -> bpy.types.FCurve:
        """One curve from ``values`` (n,), any dtype and stride.  ``varies`` (when the
        caller already knows) skips the constancy test."""
        fcurve = compat.new_fcurve(self.action, data_path, index, group)
        if varies is None:
            varies = self.n > 1 and float(np.abs(values - values[0]).max()) > constant_tol
        points = fcurve.keyframe_points
        if not varies:
            points.add(1)
            key = self.co[:1].copy()
            key[0, 1] = values[0]
            flat = key.ravel()
            points.foreach_set("co", flat)
            points.foreach_set("interpolation", self.linear[:1])
            points.foreach_set("handle_left", flat)
            points.foreach_set("handle_right", flat)
            self.keys += 1
            return fcurve
        self.co[:, 1] = values
        if self.samples:
            points.add(1)
            points.foreach_set("co", self.flat[:2])
            fcurve.convert_to_samples(self.frame_start, self.frame_start + self.n)
            fcurve.sampled_points.foreach_set("co", self.flat)
            self.keys += self.n
            return fcurve
        points.add(self.n)
        points.foreach_set("co", self.flat)
        points.foreach_set("interpolation", self.linear)
        # linear keys in frame order need neither the sort nor the automatic handles of
        # fcurve.update(); handles on the key itself keep the curve well formed
        points.foreach_set("handle_left", self.flat)
        points.foreach_set("handle_right", self.flat)
        self.keys += self.n
        return fcurve


def continuous_quaternions(quats: np.ndarray) -> np.ndarray:
    """Flip signs along the time axis (axis 0) so consecutive quaternions stay in the
    same hemisphere, which keeps interpolation between keys short."""
    quats = np.array(quats, dtype=np.float64, copy=True)
    if len(quats) < 2:
        return quats
    dots = np.sum(quats[1:] * quats[:-1], axis=-1)
    flips = np.cumsum(dots < 0, axis=0) % 2 == 1
    quats[1:][flips] *= -1.0
    return quats
