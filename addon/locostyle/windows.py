"""Fixed-length clips: overlapping windows of long recordings and time resampling.

``make_windows(features)`` cuts (F, 66) frames into 60-frame windows with 30 frames of
overlap (window k covers frames 30k .. 30k + 59); a recording shorter than one window
gives none (``pad=True`` pads it with its last frame instead). ``resample(clip, n)``
stretches a clip to n frames by linear interpolation in time, both end frames kept;
``resample_clip(clip, n, frame_time)`` does the same for a 66-number feature clip while
keeping its root path exactly (the primitive instances are resampled with it).

Angles: the 66-number frame holds no absolute angle (the heading lives only as the
turning *rate*, rad/s, which interpolates linearly like the velocities); channels that
do hold angles (radians) can be named in ``angle_channels`` and are interpolated along
the shorter arc. Rates in seconds stay valid after resampling as long as the clip is
played back with ``frame_time = duration / (n - 1)``.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

WINDOW = 60
HOP = 30


def make_windows(features, length: int = WINDOW, hop: int = HOP, pad: bool = False
                 ) -> np.ndarray:
    """(n, length, C) float32 windows of (F, C) frames, starting every `hop` frames."""
    x = np.ascontiguousarray(features, dtype=np.float32)
    if x.ndim != 2:
        raise ValueError(f"features must be (frames, channels), got shape {x.shape}")
    if length < 1 or hop < 1:
        raise ValueError(f"length and hop must be >= 1, got {length}, {hop}")
    n_frames = x.shape[0]
    if n_frames < length:
        if not pad or n_frames == 0:
            return np.zeros((0, length, x.shape[1]), dtype=np.float32)
        x = np.concatenate([x, np.repeat(x[-1:], length - n_frames, axis=0)])
        n_frames = length
    starts = np.arange(0, n_frames - length + 1, hop)
    idx = starts[:, None] + np.arange(length)[None, :]
    return np.ascontiguousarray(x[idx])


def windows_of_clips(clips: Sequence[np.ndarray], length: int = WINDOW, hop: int = HOP
                     ) -> np.ndarray:
    """All windows of several recordings stacked: (n, length, C)."""
    parts = [make_windows(c, length, hop) for c in clips]
    parts = [p for p in parts if len(p)]
    if not parts:
        channels = np.asarray(clips[0]).shape[1] if len(clips) else 66
        return np.zeros((0, length, channels), dtype=np.float32)
    return np.concatenate(parts)


def resample(clip, n_out: int = WINDOW, angle_channels: Sequence[int] | None = None
             ) -> np.ndarray:
    """(n_in, C) -> (n_out, C) float32: output frame k samples input time
    k (n_in - 1) / (n_out - 1); angle channels (radians) take the shorter arc (C)."""
    x = np.ascontiguousarray(clip, dtype=np.float32)
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] < 1:
        raise ValueError(f"clip must be (frames >= 1, channels >= 1), got shape {x.shape}")
    if n_out < 1:
        raise ValueError(f"n_out must be >= 1, got {n_out}")
    out = np.empty((n_out, x.shape[1]), dtype=np.float32)
    ang = None if not angle_channels else np.ascontiguousarray(angle_channels, dtype=np.int32)
    from . import _native
    _native.motion_resample(x, x.shape[0], x.shape[1], out, n_out, ang)
    return out


def _integrate_root(clip: np.ndarray, frame_time: float):
    """Root ground path (x, z) and unwrapped heading of a feature clip, starting at the
    origin facing +z, with the midpoint rule of locostyle.features."""
    f = clip.astype(np.float64)
    w = f[:, 65] * frame_time
    h = np.concatenate([[0.0], np.cumsum(w[:-1])])
    hm = h[:-1] + 0.5 * w[:-1]
    vx, vz = f[:-1, 63] * frame_time, f[:-1, 64] * frame_time
    dx = vx * np.cos(hm) + vz * np.sin(hm)
    dz = -vx * np.sin(hm) + vz * np.cos(hm)
    x = np.concatenate([[0.0], np.cumsum(dx)])
    z = np.concatenate([[0.0], np.cumsum(dz)])
    return x, z, h


def resample_clip(clip, n_out: int, frame_time: float) -> np.ndarray:
    """Resample a (n_in, 66) feature clip recorded at frame_time to n_out frames that
    play back with ``frame_time * (n_in - 1) / (n_out - 1)`` (same duration), keeping
    its path: the root trajectory (ground position and unwrapped heading, an angle) is
    integrated, interpolated linearly in time and differentiated again with the same
    midpoint rule, so the resampled clip ends exactly where the original ends; the
    body-local joint channels are interpolated linearly. (``resample`` interpolates
    the velocity channels directly, which drifts by a few millimetres per step.)"""
    x = np.ascontiguousarray(clip, dtype=np.float32)
    if x.ndim != 2 or x.shape[1] != 66 or x.shape[0] < 2:
        raise ValueError(f"clip must be (frames >= 2, 66), got shape {x.shape}")
    if n_out < 2:
        raise ValueError(f"n_out must be >= 2, got {n_out}")
    if not frame_time > 0:
        raise ValueError(f"frame_time must be positive, got {frame_time}")
    n_in = x.shape[0]
    out = resample(x, n_out)
    rx, rz, rh = _integrate_root(x, frame_time)
    t_in = np.arange(n_in, dtype=np.float64)
    t_out = np.linspace(0.0, n_in - 1.0, n_out)
    nx, nz, nh = (np.interp(t_out, t_in, v) for v in (rx, rz, rh))
    dt = frame_time * (n_in - 1) / (n_out - 1)
    hm = 0.5 * (nh[:-1] + nh[1:])
    dx, dz = np.diff(nx), np.diff(nz)
    vel = np.empty((n_out, 3))
    vel[:-1, 0] = (dx * np.cos(hm) - dz * np.sin(hm)) / dt
    vel[:-1, 1] = (dx * np.sin(hm) + dz * np.cos(hm)) / dt
    vel[:-1, 2] = np.diff(nh) / dt
    vel[-1] = vel[-2]
    out[:, 63:] = vel.astype(np.float32)
    return out


def clip_frame_time(duration: float, n_frames: int = WINDOW) -> float:
    """Frame time to play back a clip of `duration` seconds resampled to n_frames."""
    if n_frames < 2:
        raise ValueError("a clip needs at least 2 frames to have a frame time")
    return float(duration) / (n_frames - 1)
