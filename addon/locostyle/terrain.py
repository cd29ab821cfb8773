"""Uneven ground: walks synthesised on flat ground put onto a terrain, feet planted on it.

A ground is any function ``ground(x, z) -> y`` over arrays (metres, Y up): a
``HeightField`` (a regular grid, bilinear), or the Blender layer's ray casts onto a mesh.
``place_on_ground`` takes a walk whose feet were already cleaned on flat ground
(``footclean``) and lifts it onto the terrain: each planted foot goes to the terrain's
height where it stands (the heel's spot while the foot is flat, the toe's once the heel
lifts), a swinging foot moves smoothly between the heights of its two footholds, the body
follows the mean of its feet (smoothed), lowered where a leg could not reach, and the
legs are solved again with the two-bone IK. Flat feet take the slope: their toes go to the
terrain's height under them.
"""
from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from . import contacts as ct
from . import footclean, pose
from .features import gaussian_smooth_numpy

Ground = Callable[[np.ndarray, np.ndarray], np.ndarray]

#: the body's height follows its feet's terrain smoothed over this long (s, sigma)
BODY_SIGMA = 0.25


class HeightField:
    """Terrain heights on a regular grid: ``heights[i, j]`` at x = x0 + j * cell,
    z = z0 + i * cell (metres); bilinear in between, the border held beyond it."""

    def __init__(self, heights, cell: float, origin=(0.0, 0.0)):
        h = np.asarray(heights, dtype=np.float64)
        if h.ndim != 2 or min(h.shape) < 2:
            raise ValueError(f"heights must be a 2D grid of at least 2 x 2, got shape {h.shape}")
        if not np.isfinite(h).all():
            raise ValueError("heights contain NaN or infinity")
        if not (math.isfinite(cell) and cell > 0):
            raise ValueError(f"cell must be a positive size in metres, got {cell!r}")
        self.h, self.cell = h, float(cell)
        self.x0, self.z0 = (float(v) for v in origin)

    def __call__(self, x, z) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        z = np.asarray(z, dtype=np.float64)
        fj = np.clip((x - self.x0) / self.cell, 0.0, self.h.shape[1] - 1.0)
        fi = np.clip((z - self.z0) / self.cell, 0.0, self.h.shape[0] - 1.0)
        j0 = np.minimum(np.floor(fj).astype(int), self.h.shape[1] - 2)
        i0 = np.minimum(np.floor(fi).astype(int), self.h.shape[0] - 2)
        u, v = fj - j0, fi - i0
        h = self.h
        return ((1 - v) * ((1 - u) * h[i0, j0] + u * h[i0, j0 + 1])
                + v * ((1 - u) * h[i0 + 1, j0] + u * h[i0 + 1, j0 + 1]))


def _heights(ground: Ground, xz: np.ndarray) -> np.ndarray:
    y = np.asarray(ground(xz[..., 0], xz[..., 1]), dtype=np.float64)
    if y.shape != xz.shape[:-1] or not np.isfinite(y).all():
        raise ValueError(f"the ground function must return finite heights of shape "
                         f"{xz.shape[:-1]}, got {y.shape}")
    return y


def foot_offsets(positions: np.ndarray, planted: np.ndarray, ankle: int, toe: int,
                 ground: Ground, ramp: int = footclean.DEFAULT_RAMP) -> np.ndarray:
    """(F,) the terrain height one foot stands at, frame by frame: during each contact the
    height under the planted ankle while the foot is flat and under the planted toe once
    the heel lifts (eased over `ramp` frames), and eased back to the height under the ankle
    where the walk ends standing on that foot and the heel comes down (``_foot_phases``);
    between contacts, a smoothstep from one foothold's height to the next."""
    F = positions.shape[0]
    keys = []   # (first frame, last frame, height) of each foothold phase
    for start, end, lift, rest in _foot_phases(positions, planted, ankle):
        flat = slice(start, max(lift, start + 1))
        h_heel = float(_heights(ground, positions[flat, ankle][:, [0, 2]].mean(0)))
        keys.append((start, max(lift, start + 1) - 1, h_heel))
        if lift < rest:
            h_toe = float(_heights(ground, positions[lift:rest, toe][:, [0, 2]].mean(0)))
            keys.append((min(lift + ramp, rest - 1), rest - 1, h_toe))
        if rest < end:   # the heel coming down: from the toe's height to the ankle's
            h_rest = float(_heights(ground, positions[end - 1, ankle][[0, 2]]))
            keys.append((end - 1, end - 1, h_rest))
    out = np.empty(F)
    if not keys:
        out[:] = _heights(ground, positions[:, ankle][:, [0, 2]])
        return gaussian_smooth_numpy(out, 3.0)
    out[:keys[0][0] + 1] = keys[0][2]
    for (a0, a1, ha), (b0, b1, hb) in zip(keys[:-1], keys[1:]):
        out[a0:a1 + 1] = ha
        n = b0 - a1
        for f in range(a1 + 1, b0):
            out[f] = ha + (hb - ha) * footclean.smoothstep((f - a1) / n)
    last = keys[-1]
    out[last[0]:] = last[2]
    return out


def _foot_phases(positions: np.ndarray, planted: np.ndarray, ankle: int):
    """(start, end, heel lift, rest) frames of each contact of one foot: flat from start to
    the heel lift, on its toe from there to `rest`; where the contact lasts to the walk's
    end and the heel comes down again after it lifted (the foot the walk ends standing on,
    ``footclean.rest_feet``), `rest` is where it starts down, else the contact's end."""
    F = positions.shape[0]
    out = []
    for start, end in ct.contact_intervals(planted):
        h = positions[start:end, ankle, 1]
        lift = start + footclean.heel_lift_frame(h)
        rest = end
        if end == F and lift < end - 1:
            top = lift + int(np.argmax(positions[lift:end, ankle, 1]))
            if positions[top, ankle, 1] - positions[end - 1, ankle, 1] > 0.5 * footclean.HEEL_LIFT:
                rest = top
        out.append((start, end, lift, rest))
    return out


def place_on_ground(positions: np.ndarray, frame_time: float, ground: Ground,
                    bone_lengths: Optional[np.ndarray] = None, primitives=None) -> np.ndarray:
    """A walk cleaned on flat ground (floor at y = 0) lifted onto `ground` (see the module
    doc). Returns new positions (F, 21, 3)."""
    pos = np.array(positions, dtype=np.float32, copy=True)
    F = pos.shape[0]
    if F < 2:
        return pos
    planted = footclean.planted_mask(pos, frame_time, primitives)
    feet = {}
    for side, col in (("L", ct.LEFT), ("R", ct.RIGHT)):
        _, _, ankle, toe = pose.LEGS[side]
        feet[side] = foot_offsets(pos, planted[:, col], ankle, toe, ground)
    body = gaussian_smooth_numpy(0.5 * (feet["L"] + feet["R"]), BODY_SIGMA / frame_time)
    flat = pos.copy()
    out = pos.copy()
    out[:, :, 1] += body[:, None].astype(np.float32)
    pins = {}
    for side in ("L", "R"):
        hip, knee, ankle, toe = pose.LEGS[side]
        target = flat[:, ankle].copy()
        target[:, 1] += feet[side].astype(np.float32)
        up, low = footclean.leg_lengths(bone_lengths, knee, ankle)
        # where the foot's terrain height is the body's, the leg just moves with the
        # body (exact); the more they differ, the more the IK solves it (fully from 5 mm)
        w = np.clip(np.abs(feet[side] - body) / 0.005, 0.0, 1.0).astype(np.float32)
        pins[side] = (target, w, up, low)
    # lowered where a planted foot is now out of its leg's reach (a foothold below the
    # body's mean height), as the flat clean-up does
    reach_pins = {s: (t, planted[:, col].astype(np.float32), up, low)
                  for (s, (t, _, up, low)), col in zip(pins.items(), (ct.LEFT, ct.RIGHT))}
    uneven = float(np.abs(feet["L"] - feet["R"]).max())
    # (a little more reach than the flat clean-up allowed, so that flat ground changes
    # nothing: its pins are already within the flat clean-up's reach, nearly)
    out = footclean.drop_pelvis(out, reach_pins, max_drop=footclean.PELVIS_DROP + uneven,
                                reach=footclean.REACH + 0.02)
    for side, col in (("L", ct.LEFT), ("R", ct.RIGHT)):
        hip, knee, ankle, toe = pose.LEGS[side]
        target, w, up, low = pins[side]
        # and a planted ankle that the lowered pelvis took more than 1 cm along: solved back
        # onto its foothold (it dropped 4 cm for a frame where only the weight above
        # decided; the few mm of flat ground's drops stay, so flat ground changes nothing)
        off = np.linalg.norm(out[:, ankle] - target, axis=1)
        force = planted[:, col] * np.clip((off - 0.01) / 0.005, 0.0, 1.0)
        w = np.maximum(w, force).astype(np.float32)
        out = pose.leg_ik(out, side, target, w, up, low)
        out = _toes_on_terrain(out, flat, planted[:, col], ankle, toe, ground)
    return out


def _toes_on_terrain(out: np.ndarray, flat: np.ndarray, planted: np.ndarray, ankle: int,
                     toe: int, ground: Ground, ramp: int = footclean.DEFAULT_RAMP) -> np.ndarray:
    """While a planted foot is flat (before its heel lifts, and at rest at the walk's end)
    and while its ankle eases from the heel's foothold height to the toe's (``ramp``
    frames after the lift: its toe popped back by the difference, 2.3 cm on a bumpy slope,
    before), its toe at the terrain's height under it plus the toe's own height on flat
    ground (the foot takes the slope), turning about the ankle."""
    res = out.copy()
    for start, end, lift, rest in _foot_phases(flat, planted, ankle):
        eased = min(lift + ramp, rest)
        for f in list(range(start, eased)) + list(range(rest, end)):
            want = float(_heights(ground, res[f, toe][[0, 2]].astype(np.float64))) + flat[f, toe, 1]
            footclean.toe_to_height(res, f, ankle, toe, want)
    return res


def slope_and_bumps(slope_deg: float = 10.0, bump: float = 0.3, wavelength: float = 3.0,
                    size: float = 40.0, cell: float = 0.1) -> HeightField:
    """A test terrain: a slope rising along +Z by `slope_deg` and bumps of `bump` metres
    (peak to trough) every `wavelength` metres, over a `size` metre square centred on the
    origin."""
    n = int(round(size / cell)) + 1
    c = np.linspace(-size / 2, size / 2, n)
    x, z = np.meshgrid(c, c)
    h = math.tan(math.radians(slope_deg)) * z + 0.5 * bump * np.sin(2 * math.pi * x / wavelength) \
        * np.sin(2 * math.pi * z / wavelength)
    return HeightField(h, cell, origin=(-size / 2, -size / 2))


__all__ = ["HeightField", "place_on_ground", "foot_offsets", "slope_and_bumps"]
