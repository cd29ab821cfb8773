"""The 66-number frame: joint positions in a body-local frame plus root velocities.

Channel layout of one frame (float32, 66 numbers)::

    [3*j + 0, 3*j + 1, 3*j + 2]  joint j (canonical order, j = 0..20) in the body-local
                                 frame: x = towards the character's left, y = height above
                                 the floor, z = forward (facing direction); metres
    [63]  root velocity along local x (sideways, + = left), m/s
    [64]  root velocity along local z (forward), m/s
    [65]  turning velocity about +Y, rad/s (+ = turning left, counter-clockwise from above)

The body-local frame of frame t has its origin at the hips' ground projection
``(hips.x, floor, hips.z)`` and its z axis along the smoothed facing direction.
Facing: the across vector ``(UpperLeg_L - UpperLeg_R) + (UpperArm_L - UpperArm_R)``
projected on the ground, forward = across x up, smoothed over time with a Gaussian
(sigma ``FACING_SIGMA`` seconds), normalised. Heading h is the angle about +Y with
forward = (sin h, 0, cos h); local -> world is ``R_y(h)``.

Velocities are forward differences expressed in the local frame turned half-way to the
next frame's heading (the midpoint rule):
``v[t] = R_y(-(h[t] + h[t+1]) / 2) (r[t+1] - r[t]) / dt`` and
``w[t] = (h[t+1] - h[t]) / dt``; the last frame repeats the previous one (a single frame
has zero velocity). The midpoint rule makes the integration second-order accurate, so a
turning clip resampled to another frame count still integrates to the same path. Rates in seconds
(not per frame) keep their meaning when a clip is resampled in time: a clip resampled to
n frames is played back with ``frame_time = duration / (n - 1)``.
The inverse integrates exactly the same scheme (in double precision), so
features -> positions reproduces the world positions up to float32 rounding.

Floor: ``estimate_floor`` takes a robust low level of the toe/foot joints (5th
percentile of the per-frame lowest foot joint) and subtracts the clearance of the toe
joint above the sole, ``TOE_CLEARANCE_RATIO`` x the foot length (Foot -> Toes), a ratio
calibrated on ../shared/mocap (toe joint 4.25 cm above the floor for an 11.75 cm foot).
World positions rebuilt from features have their floor at y = 0.

The numeric work runs in C (``ls_motion.h``); the ``*_numpy`` functions are the
reference implementation the tests compare against.
"""
from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np

from . import skeleton as sk

N_CHANNELS = 66
POSITION_CHANNELS = slice(0, 63)
VELOCITY_X, VELOCITY_Z, TURN_VELOCITY = 63, 64, 65
FACING_SIGMA = 0.2          # seconds
TOE_CLEARANCE_RATIO = 0.36  # toe joint height above the sole / foot length
FLOOR_PERCENTILE = 5.0

FOOT_JOINTS = (sk.FOOT_L, sk.TOES_L, sk.FOOT_R, sk.TOES_R)


def _check_positions(positions) -> np.ndarray:
    pos = np.ascontiguousarray(positions, dtype=np.float32)
    if pos.ndim != 3 or pos.shape[1:] != (sk.N_JOINTS, 3):
        raise ValueError(f"positions must have shape (frames, 21, 3), got {pos.shape}")
    if pos.shape[0] < 1:
        raise ValueError("positions hold no frame")
    if not np.isfinite(pos).all():
        raise ValueError("positions contain NaN or infinity")
    return pos


def _check_features(features) -> np.ndarray:
    feat = np.ascontiguousarray(features, dtype=np.float32)
    if feat.ndim != 2 or feat.shape[1] != N_CHANNELS or feat.shape[0] < 1:
        raise ValueError(f"features must have shape (frames, 66), got {feat.shape}")
    if not np.isfinite(feat).all():
        raise ValueError("features contain NaN or infinity")
    return feat


def _native():
    from . import _native
    return _native if hasattr(_native, "motion_features") else None


# ----------------------------------------------------------------------------------------
# numpy reference implementation


def gaussian_smooth_numpy(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter along axis 0 with edge ('nearest') padding, truncated at 4 sigma."""
    x = np.asarray(x, dtype=np.float64)
    if sigma <= 0 or x.shape[0] < 2:
        return x.copy()
    radius = int(4.0 * sigma + 0.5)
    k = np.arange(-radius, radius + 1)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    w /= w.sum()
    idx = np.clip(np.arange(x.shape[0])[:, None] + k[None, :], 0, x.shape[0] - 1)
    return np.tensordot(w, x[idx], axes=([0], [1])) if x.ndim > 1 else (x[idx] * w).sum(1)


def estimate_floor_numpy(positions: np.ndarray) -> float:
    pos = np.asarray(positions, dtype=np.float64)
    lowest = pos[:, FOOT_JOINTS, 1].min(axis=1)
    level = np.percentile(lowest, FLOOR_PERCENTILE)
    foot_len = np.median(np.concatenate([
        np.linalg.norm(pos[:, sk.TOES_L] - pos[:, sk.FOOT_L], axis=1),
        np.linalg.norm(pos[:, sk.TOES_R] - pos[:, sk.FOOT_R], axis=1)]))
    return float(level - TOE_CLEARANCE_RATIO * foot_len)


def heading_numpy(positions: np.ndarray, frame_time: float,
                  sigma: float = FACING_SIGMA) -> np.ndarray:
    """Unwrapped smoothed heading (radians) per frame."""
    pos = np.asarray(positions, dtype=np.float64)
    across = (pos[:, sk.UPPER_LEG_L] - pos[:, sk.UPPER_LEG_R]) + \
             (pos[:, sk.UPPER_ARM_L] - pos[:, sk.UPPER_ARM_R])
    # forward = across x up = (-az, 0, ax)
    fwd = np.stack([-across[:, 2], across[:, 0]], axis=1)
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-12)
    fwd = gaussian_smooth_numpy(fwd, sigma / frame_time)
    return np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 1]))


def _rotate_y(vx, vz, angle):
    """R_y(angle) applied to ground vectors (x, z): x' = x cos + z sin, z' = -x sin + z cos."""
    c, s = np.cos(angle), np.sin(angle)
    return vx * c + vz * s, -vx * s + vz * c


def positions_to_features_numpy(positions, frame_time: float, floor=None,
                                sigma: float = FACING_SIGMA) -> np.ndarray:
    pos = np.asarray(positions, dtype=np.float64)
    n = pos.shape[0]
    if floor is None:
        floor = estimate_floor_numpy(pos)
    h = heading_numpy(pos, frame_time, sigma)
    root = pos[:, 0, [0, 2]]
    rel = pos.copy()
    rel[:, :, 0] -= root[:, None, 0]
    rel[:, :, 2] -= root[:, None, 1]
    rel[:, :, 1] -= floor
    lx, lz = _rotate_y(rel[:, :, 0], rel[:, :, 2], -h[:, None])
    rel[:, :, 0], rel[:, :, 2] = lx, lz
    out = np.zeros((n, N_CHANNELS))
    out[:, :63] = rel.reshape(n, 63)
    if n > 1:
        d = root[1:] - root[:-1]
        vx, vz = _rotate_y(d[:, 0], d[:, 1], -0.5 * (h[:-1] + h[1:]))
        out[:-1, VELOCITY_X] = vx / frame_time
        out[:-1, VELOCITY_Z] = vz / frame_time
        out[:-1, TURN_VELOCITY] = (h[1:] - h[:-1]) / frame_time
        out[-1, 63:] = out[-2, 63:]
    return out.astype(np.float32)


def features_to_positions_numpy(features, frame_time: float, start_position=(0.0, 0.0),
                                start_heading: float = 0.0) -> np.ndarray:
    f = np.asarray(features, dtype=np.float64)
    n = f.shape[0]
    h = np.empty(n)
    root = np.empty((n, 2))
    h[0] = start_heading
    root[0] = start_position
    for t in range(n - 1):
        dx, dz = _rotate_y(f[t, VELOCITY_X], f[t, VELOCITY_Z],
                           h[t] + 0.5 * f[t, TURN_VELOCITY] * frame_time)
        root[t + 1, 0] = root[t, 0] + dx * frame_time
        root[t + 1, 1] = root[t, 1] + dz * frame_time
        h[t + 1] = h[t] + f[t, TURN_VELOCITY] * frame_time
    loc = f[:, :63].reshape(n, sk.N_JOINTS, 3)
    wx, wz = _rotate_y(loc[:, :, 0], loc[:, :, 2], h[:, None])
    out = np.empty_like(loc)
    out[:, :, 0] = wx + root[:, None, 0]
    out[:, :, 1] = loc[:, :, 1]
    out[:, :, 2] = wz + root[:, None, 1]
    return out.astype(np.float32)


# ----------------------------------------------------------------------------------------
# public API (C when available)


def estimate_floor(positions) -> float:
    """Floor height (metres) estimated from the feet (see the module doc)."""
    pos = _check_positions(positions)
    return estimate_floor_numpy(pos)


def root_trajectory(positions, frame_time: float, sigma: float = FACING_SIGMA
                    ) -> Tuple[np.ndarray, np.ndarray]:
    """(ground positions (F, 2) of the hips as (x, z), unwrapped heading (F,) in radians):
    the start_position/start_heading that features_to_positions needs to rebuild a file."""
    pos = _check_positions(positions)
    nat = _native()
    if nat is not None:
        heading = np.empty(pos.shape[0], dtype=np.float64)
        nat.motion_heading(pos, pos.shape[0], float(sigma / frame_time), heading)
    else:
        heading = heading_numpy(pos, frame_time, sigma)
    return pos[:, 0, [0, 2]].astype(np.float64), np.asarray(heading, dtype=np.float64)


def positions_to_features(positions, frame_time: float, floor: float | None = None,
                          sigma: float = FACING_SIGMA) -> np.ndarray:
    """(F, 21, 3) world positions (metres, Y up) -> (F, 66) float32 frames (layout above).

    floor: floor height in metres; None estimates it from the feet."""
    pos = _check_positions(positions)
    if not frame_time > 0:
        raise ValueError(f"frame_time must be positive, got {frame_time}")
    if floor is None:
        floor = estimate_floor(pos)
    nat = _native()
    if nat is None:
        return positions_to_features_numpy(pos, frame_time, floor, sigma)
    out = np.empty((pos.shape[0], N_CHANNELS), dtype=np.float32)
    nat.motion_features(pos, pos.shape[0], float(frame_time), float(floor),
                        float(sigma / frame_time), out, None)
    return out


def features_to_positions(features, frame_time: float,
                          start_position: Sequence[float] = (0.0, 0.0),
                          start_heading: float = 0.0) -> np.ndarray:
    """(F, 66) frames -> (F, 21, 3) float32 world positions, integrating the root
    velocities from start_position (x, z) and start_heading (radians); floor at y = 0."""
    feat = _check_features(features)
    if not frame_time > 0:
        raise ValueError(f"frame_time must be positive, got {frame_time}")
    x0, z0 = (float(v) for v in start_position)
    nat = _native()
    if nat is None:
        return features_to_positions_numpy(feat, frame_time, (x0, z0), start_heading)
    out = np.empty((feat.shape[0], sk.N_JOINTS, 3), dtype=np.float32)
    nat.motion_positions(feat, feat.shape[0], float(frame_time), x0, z0, float(start_heading), out)
    return out
