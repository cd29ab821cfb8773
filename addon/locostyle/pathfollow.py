"""Steer a synthesised walk along a ground path by bending its heading, nothing else.

The steps of a path walk are sampled as for a straight walk (typical, on the manifold of
real motion); this module then makes the walk follow the path by adding a turning rate to
the root (feature 65). The body-frame root velocities (63, 64) and the pose channels are
untouched: the speed, the stride and the style stay the step's own, so the feet do not
skate and nothing drifts off the manifold. Choosing, per step, the one sample of hundreds
whose root lands on the path picked the least typical decodes instead (docs/quality.md:
neutral FD 36 straight, 71 along the path that way).

How (``follow_path``): frame by frame the walk aims its direction of travel at the path
point ``LOOKAHEAD`` metres beyond its nearest point on the path (pure pursuit); the heading
offset follows that aim with a short lag (``AIM_LAG``) and a turning-rate limit
(``MAX_TURN_RATE``). The direction of travel is the walk's own, relative to its facing and
smoothed over about a gait cycle, so its sway and crab stay in the motion.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import numpy as np

from .features import TURN_VELOCITY, VELOCITY_X, VELOCITY_Z, gaussian_smooth_numpy

#: the travel direction is the world velocity smoothed over this long (seconds, sigma):
#: about a gait cycle, so the left-right sway of every step stays in the motion
TRAVEL_SIGMA = 0.5
#: a walker aims at the path this far (metres) beyond its nearest point on it
LOOKAHEAD = 0.7
#: ... from where its hips would be without their sway (their track smoothed over
#: TRAVEL_SIGMA), not from the swaying hips themselves
SWAY_FREE_AIM = True
#: the heading offset follows the aim with this time constant (seconds) ...
AIM_LAG = 0.25
#: ... turning at most this fast on top of the walk's own turning (rad/s)
MAX_TURN_RATE = math.radians(120.0)
#: the path is followed with its corners rounded: its points smoothed over this arc length
#: (metres, Gaussian sigma), as people do not turn on the spot
CORNER_ROUNDING = 0.25
_DS = 0.02   # arc-length sampling of the path tangent (metres)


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


def _progress(vel: np.ndarray, frame_time: float) -> Tuple[np.ndarray, np.ndarray]:
    """(travel direction (F,) unwrapped, progress (F,) in metres along it) of world root
    velocities (F, 2)."""
    sm = gaussian_smooth_numpy(vel, TRAVEL_SIGMA / frame_time)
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
                lookahead: Optional[float] = None) -> Tuple[np.ndarray, float]:
    """(features with the turning channel bent so the root follows `poly` (a
    ``synthesis.Polyline``), the start heading to integrate them from).

    Frame by frame, the walk aims its direction of travel at the path point `lookahead`
    metres beyond its own nearest path point (pure pursuit); the heading offset that takes
    follows that aim with a short lag and a turning-rate limit, on top of the walk's own
    heading. The walk's sway and crab (its velocity direction relative to its facing,
    smoothed over about a gait cycle, are kept: the aim is for where it goes)."""
    look = LOOKAHEAD if lookahead is None else float(lookahead)
    f = np.array(features, dtype=np.float32, copy=True)
    n = f.shape[0]
    if n < 3:
        return f, float(start_heading)
    dense = DensePath(poly, rounding=CORNER_ROUNDING)
    # the walk as generated: its own heading, and its direction of travel relative to it
    pos_nat, h_nat, vel = root_track(f, frame_time, (0.0, 0.0), 0.0)
    # the hips' sway about their smoothed track: the aim is taken from the smoothed track,
    # so the walker does not answer every step's sway with a turn
    sway = (pos_nat - gaussian_smooth_numpy(pos_nat, TRAVEL_SIGMA / frame_time)).tolist() \
        if SWAY_FREE_AIM else [[0.0, 0.0]] * n
    travel, _ = _progress(vel, frame_time)
    crab = travel - gaussian_smooth_numpy(h_nat, TRAVEL_SIGMA / frame_time)
    h_smooth = gaussian_smooth_numpy(h_nat, TRAVEL_SIGMA / frame_time)
    ft = float(frame_time)
    alpha = 1.0 - math.exp(-ft / AIM_LAG)
    max_step = MAX_TURN_RATE * ft
    vx, vz = f[:, VELOCITY_X].astype(np.float64), f[:, VELOCITY_Z].astype(np.float64)
    w = f[:, TURN_VELOCITY].astype(np.float64) * ft
    h0 = float(start_heading)
    # the loop runs on plain floats (it is per frame: numpy's call overhead would dominate)
    vx, vz, w = vx.tolist(), vz.tolist(), w.tolist()
    h_nat_l, aim_off = h_nat.tolist(), (h0 + h_smooth + crab).tolist()
    x, z = float(poly.p[0][0]), float(poly.p[0][1])
    delta = [0.0] * n
    ax, az = dense.point(look)
    delta[0] = _wrap(math.atan2(ax - x, az - z) - aim_off[0])
    idx = 0
    last = dense.m - 1
    ex, ez = dense.end_dir
    for t in range(n - 1):
        hm = h0 + h_nat_l[t] + delta[t] + 0.5 * w[t]
        c, s_ = math.cos(hm), math.sin(hm)
        x += ft * (vx[t] * c + vz[t] * s_)
        z += ft * (-vx[t] * s_ + vz[t] * c)
        idx = dense.nearest(x, z, idx)
        at = idx * dense.ds
        if idx == last:                  # past the end: on along the end's tangent line
            at = dense.length + max(0.0, (x - dense.px[last]) * ex + (z - dense.pz[last]) * ez)
        ax, az = dense.point(at + look)
        r = h0 + delta[t]
        cr, sr = math.cos(r), math.sin(r)
        sx, sz = sway[t + 1]
        qx, qz = x - (sx * cr + sz * sr), z - (-sx * sr + sz * cr)
        want = math.atan2(ax - qx, az - qz) - aim_off[t + 1]
        err = _wrap(want - delta[t])
        delta[t + 1] = delta[t] + min(max(alpha * err, -max_step), max_step)
    delta = np.asarray(delta)
    return _apply(f, delta - delta[0], frame_time), float(h0 + delta[0])


class DensePath:
    """A polyline sampled every few centimetres (uniformly in arc length), for
    nearest-point tracking."""

    def __init__(self, poly, ds: float = _DS, rounding: float = 0.0):
        self.length = float(poly.length)
        m = max(2, int(math.ceil(self.length / ds)) + 1)
        self.m, self.ds = m, self.length / (m - 1)
        s = np.linspace(0.0, self.length, m)
        p = np.stack([np.interp(s, poly.cum, poly.p[:, 0]), np.interp(s, poly.cum, poly.p[:, 1])], 1)
        if rounding > 0 and m > 3:
            p = gaussian_smooth_numpy(p, rounding / self.ds)
            p[0], p[-1] = poly.p[0], poly.p[-1]
        self.px, self.pz = p[:, 0].tolist(), p[:, 1].tolist()
        _, tangent = poly.point(self.length)
        self.end_dir = (math.sin(tangent), math.cos(tangent))

    def point(self, s: float) -> Tuple[float, float]:
        """The path point at arc length s; beyond the end, on the end's tangent line."""
        if s >= self.length:
            d = s - self.length
            return self.px[-1] + d * self.end_dir[0], self.pz[-1] + d * self.end_dir[1]
        u = max(s, 0.0) / self.ds
        i = min(int(u), self.m - 2)
        f = u - i
        return (self.px[i] + f * (self.px[i + 1] - self.px[i]),
                self.pz[i] + f * (self.pz[i + 1] - self.pz[i]))

    def nearest(self, x: float, z: float, prev: int) -> int:
        """Index of the sample nearest (x, z), walked to from `prev` (the walk moves a
        little each frame, so a path crossing itself does not confuse it)."""
        px, pz = self.px, self.pz
        i = prev
        d = (px[i] - x) ** 2 + (pz[i] - z) ** 2
        while i + 1 < self.m:
            e = (px[i + 1] - x) ** 2 + (pz[i + 1] - z) ** 2
            if e > d:
                break
            i, d = i + 1, e
        while i > 0:
            e = (px[i - 1] - x) ** 2 + (pz[i - 1] - z) ** 2
            if e >= d:
                break
            i, d = i - 1, e
        return i


def _wrap(a: float) -> float:
    return (float(a) + math.pi) % (2.0 * math.pi) - math.pi


def _apply(f: np.ndarray, delta: np.ndarray, frame_time: float) -> np.ndarray:
    g = f.copy()
    g[:-1, TURN_VELOCITY] += (np.diff(delta) / frame_time).astype(np.float32)
    return g
