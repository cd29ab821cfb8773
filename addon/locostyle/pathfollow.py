"""Steer a synthesised walk along a ground path by bending its heading, nothing else.

The steps of a path walk are sampled as for a straight walk (typical, on the manifold of
real motion); this module then makes the walk follow the path by adding a smooth turning
rate to the root (feature 65). The body-frame root velocities (63, 64) and the pose
channels are untouched: the speed, the stride and the style stay the step's own, so the
feet do not skate and nothing drifts off the manifold. Choosing, per step, the one sample
of hundreds whose root lands on the path picked the least typical decodes instead
(docs/quality.md: neutral FD 36 straight, 71 along the path that way).

How: the walk's direction of travel (its world velocity, smoothed over about a gait cycle,
so sway and crab are kept) is compared with the path's tangent (the polyline with its
corners rounded over ``radius`` metres) at the walk's progress along the path; the
difference becomes a heading offset, applied smoothly. A few passes then remove the
lateral error that is left (from the progress estimate and the rounded corners).
"""
from __future__ import annotations

import math
from typing import Tuple

import numpy as np

from .features import TURN_VELOCITY, VELOCITY_X, VELOCITY_Z

#: the path's corners are rounded over this arc length (metres, Gaussian sigma): people
#: do not turn on the spot in mid-walk
CORNER_RADIUS = 0.5
#: the travel direction is the world velocity smoothed over this long (seconds, sigma):
#: about a gait cycle, so the left-right sway of every step stays in the motion
TRAVEL_SIGMA = 0.5
#: lateral corrections look this far ahead (metres): a walker aims back at the path
#: gently, not sideways
LOOKAHEAD = 2.0
PASSES = 4
_DS = 0.02   # arc-length sampling of the path tangent (metres)


def _gauss(x: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian smoothing along axis 0 of a 1D or 2D array, edges replicated (sigma in
    samples)."""
    x = np.asarray(x, dtype=np.float64)
    if sigma <= 0 or x.shape[0] < 2:
        return x.copy()
    r = int(math.ceil(3.0 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    if x.ndim == 1:
        return np.convolve(np.pad(x, r, mode="edge"), k, mode="valid")
    return np.stack([np.convolve(np.pad(x[:, j], r, mode="edge"), k, mode="valid")
                     for j in range(x.shape[1])], axis=1)


class SmoothTangent:
    """Unwrapped tangent heading of a polyline as a function of arc length, with the
    corners rounded over ``radius`` metres (heading 0 faces +Z, as the features)."""

    def __init__(self, points: np.ndarray, radius: float = CORNER_RADIUS):
        p = np.asarray(points, dtype=np.float64)
        seg = np.diff(p, axis=0)
        ln = np.linalg.norm(seg, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(ln)])
        self.length = float(cum[-1])
        n = max(2, int(math.ceil(self.length / _DS)) + 1)
        self.s = np.linspace(0.0, self.length, n)
        i = np.clip(np.searchsorted(cum, self.s, side="right") - 1, 0, len(ln) - 1)
        head = np.unwrap(np.arctan2(seg[:, 0], seg[:, 1]))
        self.heading = _gauss(head[i], radius / (self.s[1] - self.s[0]))

    def __call__(self, s: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(s, dtype=np.float64), self.s, self.heading)


def root_track(features: np.ndarray, frame_time: float, start: Tuple[float, float],
               heading: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ground positions (F, 2), headings (F,), world velocities (F, 2) in m/s) of the root,
    integrated as ``features.features_to_positions`` does."""
    f = np.asarray(features, dtype=np.float64)
    n = f.shape[0]
    w = f[:-1, TURN_VELOCITY] * frame_time
    h = np.concatenate([[heading], heading + np.cumsum(w)])
    hm = h[:-1] + 0.5 * w
    vx, vz = f[:-1, VELOCITY_X], f[:-1, VELOCITY_Z]
    c, s = np.cos(hm), np.sin(hm)
    vel = np.stack([vx * c + vz * s, -vx * s + vz * c], axis=1)
    pos = np.zeros((n, 2))
    pos[0] = start
    pos[1:] = np.asarray(start, dtype=np.float64) + np.cumsum(vel * frame_time, axis=0)
    vel = np.concatenate([vel, vel[-1:]], axis=0) if n > 1 else np.zeros((1, 2))
    return pos, h, vel


def _signed_offset(pos: np.ndarray, poly) -> np.ndarray:
    """Signed lateral offset (F,) of points from the polyline (+ = left of the path's
    direction). A walker facing heading h looks along (sin h, cos h); its left (+h) is
    (cos h, -sin h)."""
    _, s = poly.distance(pos)
    foot = np.empty_like(pos)
    tang = np.empty(len(s))
    for j, v in enumerate(s):
        foot[j], tang[j] = poly.point(float(v))
    r = pos - foot
    return r[:, 0] * np.cos(tang) - r[:, 1] * np.sin(tang)


def _progress(vel: np.ndarray, frame_time: float) -> Tuple[np.ndarray, np.ndarray]:
    """(travel direction (F,) unwrapped, progress (F,) in metres along it) of world root
    velocities (F, 2)."""
    sm = _gauss(vel, TRAVEL_SIGMA / frame_time)
    travel = np.unwrap(np.arctan2(sm[:, 0], sm[:, 1]))
    speed_along = np.maximum((vel * np.stack([np.sin(travel), np.cos(travel)], 1)).sum(1), 0.0)
    return travel, np.concatenate([[0.0], np.cumsum(speed_along[:-1] * frame_time)])


def travel_distance(features: np.ndarray, frame_time: float) -> float:
    """Metres a walk's root travels along its own smoothed direction of travel (the
    progress ``follow_path`` maps onto the path)."""
    if np.asarray(features).shape[0] < 2:
        return 0.0
    _, _, vel = root_track(features, frame_time, (0.0, 0.0), 0.0)
    return float(_progress(vel, frame_time)[1][-1])


def follow_path(features: np.ndarray, frame_time: float, poly, start_heading: float,
                radius: float = CORNER_RADIUS, passes: int = PASSES
                ) -> Tuple[np.ndarray, float]:
    """(features with the turning channel bent so the root follows `poly` (a
    ``synthesis.Polyline``), the start heading to integrate them from)."""
    f = np.array(features, dtype=np.float32, copy=True)
    n = f.shape[0]
    if n < 3:
        return f, float(start_heading)
    tangent = SmoothTangent(poly.p, radius)
    start = poly.p[0]
    _, _, vel = root_track(f, frame_time, start, start_heading)
    travel, progress = _progress(vel, frame_time)
    # the walk's travel direction, turned onto the path's (unwrapped: start near it)
    target = tangent(progress)
    k = round((travel[0] - target[0]) / (2 * math.pi))
    delta = target - (travel - 2 * math.pi * k)
    delta = _gauss(delta, TRAVEL_SIGMA / frame_time)
    for _ in range(int(passes)):
        g = _apply(f, delta, frame_time)
        pos, _, _ = root_track(g, frame_time, start, start_heading + delta[0])
        off = _signed_offset(pos, poly)
        # aim back at the path over LOOKAHEAD metres: a left offset turns right (-)
        corr = -np.arctan2(off, LOOKAHEAD)
        delta = delta + _gauss(corr, 2.0 * TRAVEL_SIGMA / frame_time)
    return _apply(f, delta, frame_time), float(start_heading + delta[0])


def _apply(f: np.ndarray, delta: np.ndarray, frame_time: float) -> np.ndarray:
    g = f.copy()
    g[:-1, TURN_VELOCITY] += (np.diff(delta) / frame_time).astype(np.float32)
    return g
