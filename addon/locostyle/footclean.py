"""Foot clean-up of generated motion: detect contacts, pin planted feet with leg IK.

For each foot, contacts come from ``locostyle.contacts.detect_contacts`` (the same
detector as for real capture). During a planted interval the ankle is held at one
ground position (x, z: the interval's weighted mean, heavier in the middle, where the
foot is flattest; its height stays as generated), ramping in and out over ``ramp``
frames around the interval so the foot does not pop; the knee is re-solved with
analytic two-bone IK keeping the skeleton's bone lengths (``locostyle.pose.leg_ik``)
and the toe follows the ankle rigidly. ``clean_feet`` returns the new positions and the
foot sliding (m/s while planted) before and after.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from . import contacts as ct
from .features import gaussian_smooth_numpy
from . import pose
from . import skeleton as sk

DEFAULT_RAMP = 4


def stance_mask(primitives, n_frames: int) -> np.ndarray:
    """(F, 2) bool: the stance foot of each generated primitive, planted over its frames.
    primitives: (name, start_frame, n_frames) as in GeneratedMotion.primitives."""
    out = np.zeros((n_frames, 2), dtype=bool)
    for name, start, n in primitives:
        short = name.split("_", 1)[-1].lower()
        side = ct.LEFT if "leftstance" in short else ct.RIGHT if "rightstance" in short else None
        if side is not None:
            out[start:min(start + n, n_frames), side] = True
    return out


RELAXED = ct.ContactParams(enter_height=0.05, exit_height=0.08, enter_speed=0.7, exit_speed=1.0)


def planted_mask(positions: np.ndarray, frame_time: float, primitives=None,
                 max_height: float = 0.08) -> np.ndarray:
    """Contacts to pin in generated motion: the relaxed detector (generated feet slide, so
    the strict one misses them) united with each primitive's stance foot, minus frames
    where the foot is clearly in the air (lowest of ankle/toe > max_height above its level)."""
    pl = ct.detect_contacts(positions, frame_time, RELAXED)
    if primitives:
        pl |= stance_mask(primitives, positions.shape[0])
    for col, (a, t) in ((ct.LEFT, (sk.FOOT_L, sk.TOES_L)), (ct.RIGHT, (sk.FOOT_R, sk.TOES_R))):
        ha = positions[:, a, 1] - np.percentile(positions[:, a, 1], 5)
        ht = positions[:, t, 1] - np.percentile(positions[:, t, 1], 5)
        pl[np.minimum(ha, ht) > max_height, col] = False
    return pl


def smoothstep(t: float) -> float:
    """Smoothstep 3t^2 - 2t^3: a ramp whose slope is zero at both ends (a linear ramp
    kinks the ankle's path where the pin starts and ends)."""
    return t * t * (3.0 - 2.0 * t)


#: a planted heel counts as lifting once the ankle is this far (m) above its lowest point in
#: the contact: from there the toe holds the ground and the foot rolls over it
HEEL_LIFT = 0.02


def heel_lift_frame(ankle_heights: np.ndarray, heel_lift: Optional[float] = None) -> int:
    """Frame (within a contact, 0-based) at which the heel lifts: the first after the
    ankle's lowest point where it is ``heel_lift`` above it (the contact's length if never)."""
    h = np.asarray(ankle_heights, dtype=np.float64)
    n = h.shape[0]
    if n <= 2:
        return n
    heel_lift = HEEL_LIFT if heel_lift is None else float(heel_lift)
    low = int(np.argmin(h))
    above = np.flatnonzero(h[low:] > h[low] + heel_lift)
    return low + int(above[0]) if above.size else n


def flatten_toes(positions: np.ndarray, planted: np.ndarray, ankle: int, toe: int,
                 toe_floor: float, ramp: int = DEFAULT_RAMP,
                 heel_lift: Optional[float] = None) -> np.ndarray:
    """While a planted foot is flat (from contact to heel lift) its toe is lowered to at
    most ``GROUND_TOLERANCE`` above ``toe_floor``, turning the foot about the ankle (the
    foot's length kept), faded in over `ramp` frames before the contact: generated feet
    otherwise stand toe-up. Returns new positions (F, 21, 3)."""
    out = np.array(positions, dtype=np.float32, copy=True)
    F = out.shape[0]
    weight = np.zeros(F)
    for start, end in ct.contact_intervals(planted):
        lift = start + heel_lift_frame(out[start:end, ankle, 1], heel_lift)
        for f in range(max(0, start - ramp), lift):
            w = 1.0 if f >= start else smoothstep(1.0 - (start - f) / (ramp + 1.0))
            weight[f] = max(weight[f], w)
    for f in np.flatnonzero(weight > 0):
        t_y = float(out[f, toe, 1])
        want = min(t_y, toe_floor + GROUND_TOLERANCE)
        toe_to_height(out, f, ankle, toe, weight[f] * want + (1.0 - weight[f]) * t_y)
    return out


def leg_lengths(bone_lengths: Optional[np.ndarray], knee: int, ankle: int) -> Tuple[float, float]:
    """(thigh, shin) lengths (m) for the two-bone leg IK from the skeleton's 20 bone lengths
    (child 1..20); (0, 0), each frame's own, without them."""
    if bone_lengths is None:
        return 0.0, 0.0
    return float(bone_lengths[knee - 1]), float(bone_lengths[ankle - 1])


def turned_to_height(pivot: np.ndarray, point: np.ndarray, height: float) -> Optional[np.ndarray]:
    """`point` turned about `pivot` (their distance and the direction between them on the
    ground kept) to stand at `height`; None where it cannot reach that height."""
    a = np.asarray(pivot, dtype=np.float64)
    v = np.asarray(point, dtype=np.float64) - a
    length = float(np.linalg.norm(v))
    dy = float(height) - a[1]
    flat = math.hypot(v[0], v[2])
    if length < 1e-6 or flat < 1e-6 or abs(dy) >= length:
        return None
    k = math.sqrt(length * length - dy * dy) / flat
    return a + np.array([v[0] * k, dy, v[2] * k])


def toe_to_height(positions: np.ndarray, frame: int, ankle: int, toe: int, height: float) -> None:
    """Turn one frame's foot about its ankle (in place, the foot's length kept, its
    direction on the ground kept) so that the toe is at `height`; left as it is where the
    foot cannot reach that height."""
    t = turned_to_height(positions[frame, ankle], positions[frame, toe], height)
    if t is not None:
        positions[frame, toe] = t.astype(positions.dtype)


def toe_towards_height(positions: np.ndarray, frame: int, ankle: int, toe: int, height: float) -> None:
    """``toe_to_height``, but where the ankle is too high (or low) for the toe to reach
    `height`, the toe goes as far towards it as the foot reaches (where the leg cannot
    bring a trailing heel down at the end of a walk, the toe left where it was jumped back
    up in the last frames: 1.1 m/s in one frame)."""
    reach = 0.999 * float(np.linalg.norm(positions[frame, toe] - positions[frame, ankle]))
    a = float(positions[frame, ankle, 1])
    toe_to_height(positions, frame, ankle, toe, min(max(float(height), a - reach), a + reach))


def pin_targets(positions: np.ndarray, planted: np.ndarray, ankle: int, ramp: int = DEFAULT_RAMP,
                toe: Optional[int] = None, heel_lift: Optional[float] = None,
                ground: Optional[Tuple[float, float]] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Ankle targets (F, 3) and blend weights (F,) for one foot: during each planted
    interval the ankle holds its ground position until the heel lifts (ankle more than
    heel_lift above its lowest point in the interval), then the toe holds its position
    and the ankle follows the generated foot orientation around it. Heights: with
    ``ground = (ankle_floor, toe_floor)`` the planted ankle stands at its floor height and,
    once the heel lifts, the toe stands at its own (the step between the two fading over
    a few frames), so a planted foot is on the ground; without it heights stay as
    generated. Around the interval the pin's offset (target minus generated ankle at the
    interval's first / last frame) is carried along the generated foot's own motion and
    fades over `ramp` frames (smoothstep weights), so the foot leaves and meets the
    ground with its own velocity instead of being pulled towards a fixed point."""
    F = positions.shape[0]
    heel_lift = HEEL_LIFT if heel_lift is None else float(heel_lift)
    targets = positions[:, ankle].astype(np.float64).copy()
    weights = np.zeros(F)
    for start, end in ct.contact_intervals(planted):
        n = end - start
        ank = positions[start:end, ankle].astype(np.float64)
        lift = heel_lift_frame(ank[:, 1], heel_lift) if toe is not None else n
        w = np.sin(np.pi * (np.arange(lift) + 0.5) / max(lift, 1)) + 1e-3 if lift > 0 else None
        anchor = (ank[:lift, [0, 2]] * w[:, None]).sum(0) / w.sum() if lift > 0 else ank[0, [0, 2]]
        tgt = ank.copy()
        tgt[:, [0, 2]] = anchor[None]
        if ground is not None:   # no higher than GROUND_TOLERANCE above the floor
            tgt[:lift, 1] = np.minimum(tgt[:lift, 1], ground[0] + GROUND_TOLERANCE)
        if toe is not None and lift < n:
            vec = (positions[start:end, toe] - positions[start:end, ankle]).astype(np.float64)
            toe_anchor = anchor + vec[lift, [0, 2]]
            tgt[lift:, 0] = toe_anchor[0] - vec[lift:, 0]
            tgt[lift:, 2] = toe_anchor[1] - vec[lift:, 2]
            if ground is not None:
                pivot = np.minimum(ank[lift:, 1], ground[1] + GROUND_TOLERANCE - vec[lift:, 1])
                if lift > 0:   # fade the step from the flat foot's height to the pivot's
                    k = np.arange(n - lift, dtype=np.float64)
                    fade = np.array([1.0 - smoothstep(min(x / (ramp + 1.0), 1.0)) for x in k])
                    pivot += (tgt[lift - 1, 1] - pivot[0]) * fade
                tgt[lift:, 1] = pivot
        lo, hi = max(0, start - ramp), min(F, end + ramp)
        for f in range(lo, hi):
            if start <= f < end:
                wf, t = 1.0, tgt[f - start]
            elif f < start:   # the pin's offset at its first frame, fading out before it
                wf = smoothstep(1.0 - (start - f) / (ramp + 1.0))
                t = positions[f, ankle] + (tgt[0] - ank[0])
            else:             # ... and after its last frame: the foot keeps its own motion
                wf = smoothstep(1.0 - (f - end + 1) / (ramp + 1.0))
                t = positions[f, ankle] + (tgt[-1] - ank[-1])
            if wf > weights[f]:
                weights[f] = wf
                targets[f] = t
    return targets.astype(np.float32), weights.astype(np.float32)


#: percentile of a foot joint's height over the clip taken as its floor height
FLOOR_PERCENTILE = 5.0
#: with on_ground, a planted joint is lowered to at most this far above its floor (m)
GROUND_TOLERANCE = 0.015
#: with on_ground, a flat planted foot's toe is lowered onto the floor too (``flatten_toes``)
FLATTEN_TOES = True


#: the whole body may be lowered by up to this much (m) where a pinned foot is out of the
#: leg's reach (``drop_pelvis``); 0 turns it off
PELVIS_DROP = 0.05
#: ... smoothly: a running maximum over this many frames either side, then a Gaussian of it
DROP_SMOOTH = 3.0
#: ... so that a pinned ankle is at most this share of the leg's length from its hip
REACH = 0.97


def drop_pelvis(positions: np.ndarray, pins: dict, max_drop: Optional[float] = None,
                reach: Optional[float] = None) -> np.ndarray:
    """Lower the whole body (every joint) by as much as it takes, up to `max_drop` metres
    and smoothly over time (so at the edges of a pin slightly less), for the pinned ankles
    to be within `reach` of their legs' length from the hips (the pelvis offset of game and film foot rigs: a leg that cannot
    reach its pin otherwise pulls the foot off it). pins: side -> (targets (F, 3), weights
    (F,), upper leg length, lower leg length). Returns new positions."""
    max_drop = PELVIS_DROP if max_drop is None else float(max_drop)
    reach = REACH if reach is None else float(reach)
    out = np.array(positions, dtype=np.float32, copy=True)
    F = out.shape[0]
    need = np.zeros(F)
    for side, (targets, weights, up, low) in pins.items():
        hip, knee, ankle, _ = pose.LEGS[side]
        if up <= 0 or low <= 0:
            up = float(np.median(np.linalg.norm(out[:, knee] - out[:, hip], axis=1)))
            low = float(np.median(np.linalg.norm(out[:, ankle] - out[:, knee], axis=1)))
        r = reach * (up + low)
        d = targets.astype(np.float64) - out[:, hip].astype(np.float64)
        flat2 = d[:, 0] ** 2 + d[:, 2] ** 2
        dy = -d[:, 1]                                   # hip above the target
        ok = flat2 < r * r
        drop = np.where(ok, dy - np.sqrt(np.maximum(r * r - flat2, 0.0)), max_drop)
        need = np.maximum(need, np.clip(drop, 0.0, max_drop) * np.asarray(weights, np.float64))
    if not need.any():
        return out
    # a running maximum over a few frames, then a smooth ramp: the body does not bob
    k = int(round(DROP_SMOOTH))
    padded = np.pad(need, k, mode="edge")
    env = np.max(np.stack([padded[i:i + F] for i in range(2 * k + 1)]), axis=0)
    env = gaussian_smooth_numpy(env, DROP_SMOOTH)
    out[:, :, 1] -= env[:, None].astype(np.float32)
    return out


def clean_feet(positions: np.ndarray, frame_time: float, bone_lengths: Optional[np.ndarray] = None,
               ramp: int = DEFAULT_RAMP, primitives=None, on_ground: bool = True
               ) -> Tuple[np.ndarray, dict]:
    """Pin planted feet (``planted_mask``), on the ground: a planted ankle (and, once the
    heel lifts, the toe) no higher than ``GROUND_TOLERANCE`` above its floor height (the
    ``FLOOR_PERCENTILE`` of its height over the clip); ``on_ground=False`` keeps the
    generated heights. bone_lengths: the skeleton's 20 bone lengths
    (child 1..20; None: each frame's own). Returns (positions, stats): foot sliding (m/s,
    the standard measure of ``contacts.foot_sliding``) before and after, the sliding of
    the pinned contacts before/after, and the planted fraction."""
    pos = np.ascontiguousarray(positions, dtype=np.float32)
    planted = planted_mask(pos, frame_time, primitives)
    out = pos.copy()
    pins = {}
    for side, col in (("L", ct.LEFT), ("R", ct.RIGHT)):
        hip, knee, ankle, toe = pose.LEGS[side]
        ground = (float(np.percentile(out[:, ankle, 1], FLOOR_PERCENTILE)),
                  float(np.percentile(out[:, toe, 1], FLOOR_PERCENTILE))) if on_ground else None
        targets, weights = pin_targets(out, planted[:, col], ankle, ramp, toe=toe, ground=ground)
        up, low = leg_lengths(bone_lengths, knee, ankle)
        pins[side] = (targets, weights, up, low, ground)
    dropped = np.zeros(out.shape[0], dtype=bool)
    if PELVIS_DROP > 0:
        before = out
        out = drop_pelvis(out, {s: p[:4] for s, p in pins.items()})
        dropped = np.abs(out[:, 0, 1] - before[:, 0, 1]) > 1e-5
    for side, col in (("L", ct.LEFT), ("R", ct.RIGHT)):
        hip, knee, ankle, toe = pose.LEGS[side]
        targets, weights, up, low, ground = pins[side]
        if dropped.any():   # where the body went down, a free foot keeps its height
            w = weights.astype(np.float64)[:, None]
            targets = (w * targets + (1.0 - w) * before[:, ankle]).astype(np.float32)
            weights = np.where(dropped, 1.0, weights).astype(np.float32)
        out = pose.leg_ik(out, side, targets, weights, up, low)
        if on_ground and FLATTEN_TOES:
            out = flatten_toes(out, planted[:, col], ankle, toe, ground[1], ramp)
    return out, {"sliding_before": ct.foot_sliding(pos, frame_time),
                 "sliding_after": ct.foot_sliding(out, frame_time),
                 "pinned_sliding_before": ct.foot_sliding(pos, frame_time, planted),
                 "pinned_sliding_after": ct.foot_sliding(out, frame_time, planted),
                 "planted_fraction": float(planted.mean()) if planted.size else 0.0}


def rest_feet(positions: np.ndarray, frames: int, bone_lengths: Optional[np.ndarray] = None,
              max_drop: Optional[float] = None) -> np.ndarray:
    """Both feet flat on the ground at the end of a walk that comes to rest (``arrive=
    "stand"``): over the last `frames` frames (smoothstep in), each foot whose heel is
    still up (the trailing foot stops on its toes at the last touchdown) turns about its
    toe, the toe lowered to its floor height and the ankle to its own (the
    ``FLOOR_PERCENTILE`` of each over the clip), the foot's length and direction on the
    ground kept; the other foot holds where it stands. The legs are solved by the same
    two-bone IK as ``clean_feet``, the body lowered (``drop_pelvis``, at most `max_drop`,
    default ``PELVIS_DROP``) where a leg cannot otherwise reach. Returns new positions."""
    out = np.array(positions, dtype=np.float32, copy=True)
    F = out.shape[0]
    frames = int(min(frames, F - 1))
    if frames < 2:
        return out
    f0 = F - frames
    ramp = np.array([smoothstep((f - f0 + 1) / frames) for f in range(f0, F)])
    pins, toes = {}, {}
    for side in ("L", "R"):
        hip, knee, ankle, toe = pose.LEGS[side]
        floor_a = float(np.percentile(out[:, ankle, 1], FLOOR_PERCENTILE))
        floor_t = float(np.percentile(out[:, toe, 1], FLOOR_PERCENTILE))
        targets = out[:, ankle].astype(np.float64).copy()
        weights = np.zeros(F)
        weights[f0:] = 1.0
        toe_y = out[:, toe, 1].astype(np.float64).copy()
        if out[-1, ankle, 1] - floor_a > HEEL_LIFT or out[-1, toe, 1] - floor_t > GROUND_TOLERANCE:
            for j, f in enumerate(range(f0, F)):
                a = out[f, ankle].astype(np.float64)
                t = out[f, toe].astype(np.float64).copy()
                t[1] = min(t[1], floor_t + GROUND_TOLERANCE)
                want = turned_to_height(t, a, floor_a)     # the heel down, about the toe
                if want is None:
                    continue
                targets[f] = ramp[j] * want + (1.0 - ramp[j]) * a
                toe_y[f] = ramp[j] * t[1] + (1.0 - ramp[j]) * out[f, toe, 1]
        up, low = leg_lengths(bone_lengths, knee, ankle)
        pins[side] = (targets.astype(np.float32), weights.astype(np.float32), up, low)
        toes[side] = toe_y
    out = drop_pelvis(out, pins, max_drop)
    for side in ("L", "R"):
        hip, knee, ankle, toe = pose.LEGS[side]
        targets, weights, up, low = pins[side]
        out = pose.leg_ik(out, side, targets, weights, up, low)
        for f in range(f0, F):
            toe_towards_height(out, f, ankle, toe, float(toes[side][f]))
    return out


__all__ = ["clean_feet", "rest_feet", "turned_to_height", "flatten_toes", "heel_lift_frame", "pin_targets", "planted_mask",
           "stance_mask", "toe_to_height", "toe_towards_height", "leg_lengths"]
