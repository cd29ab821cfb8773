"""Read and write BVH motion capture; world joint positions by forward kinematics.

The parsing, validation, writing and forward kinematics run in C
(``native/src/bvh_*.c``) with the GIL released; this module only wraps the
flat arrays into a :class:`Motion`.

>>> m = read("walk.bvh")
>>> m.values.shape            # (frames, channels), float32, no copy
>>> m.positions().shape       # (frames, joints, 3), file units
>>> write("copy.bvh", m, precision=6)

A malformed file raises :class:`locostyle.BVHError` (a ``ValueError``) whose
message starts with ``FILE:LINE:`` and says what was found and what was
expected.
"""
from __future__ import annotations

import os
from typing import Iterable, Optional, Sequence

import numpy as np

from . import _native
from ._native import BVHError

__all__ = ["Motion", "read", "write", "CHANNEL_NAMES", "BVHError"]

#: Channel names in the order of their codes.
CHANNEL_NAMES = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CODE = {name.lower(): code for code, name in enumerate(CHANNEL_NAMES)}


def _channel_codes(channels: Sequence[Sequence[str]]) -> tuple:
    """(counts int32 (J,), codes uint8 (C,), normalised channel tuples) from names."""
    counts, codes, names = [], [], []
    for j, chans in enumerate(channels):
        if isinstance(chans, str):
            raise ValueError(f"channels[{j}]: expected a sequence of channel names, got a str")
        tup = []
        for name in chans:
            code = _CODE.get(str(name).lower())
            if code is None:
                raise ValueError(f"channels[{j}]: unknown channel {name!r}, expected one of "
                                 + ", ".join(CHANNEL_NAMES))
            codes.append(code)
            tup.append(CHANNEL_NAMES[code])
        counts.append(len(tup))
        names.append(tuple(tup))
    return np.asarray(counts, np.int32), np.asarray(codes, np.uint8), names


class Motion:
    """A BVH skeleton and its motion.

    Attributes:
        path: the file it was read from (None when built in memory).
        joint_names: one name per joint, in file (depth-first) order.
        parents: int32 (J,), parent index of each joint, -1 for a root.
        offsets: float32 (J, 3), OFFSET of each joint in file units.
        channels: per joint a tuple of channel names in file order, e.g.
            ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation").
        end_site_parents: int32 (E,), the joint each End Site hangs from.
        end_site_offsets: float32 (E, 3).
        frame_time: seconds per frame.
        values: float32 (F, C), every channel of every frame in file order (rotations
            in degrees). After :func:`read` it is a view of the buffer C filled.
    """

    def __init__(self, joint_names, parents, offsets, channels, frame_time, values,
                 end_site_parents=(), end_site_offsets=(), path: Optional[str] = None,
                 _codes: Optional[tuple] = None):
        self.path = path
        self.joint_names = list(joint_names)
        self.parents = np.ascontiguousarray(parents, dtype=np.int32).reshape(-1)
        self.offsets = np.ascontiguousarray(offsets, dtype=np.float32).reshape(-1, 3)
        if _codes is None:
            counts, codes, channels = _channel_codes(channels)
        else:
            counts, codes = _codes
        self.channels = list(channels)
        self._channel_count = counts
        self._channel_types = codes
        self.end_site_parents = np.ascontiguousarray(end_site_parents, dtype=np.int32).reshape(-1)
        self.end_site_offsets = np.ascontiguousarray(end_site_offsets,
                                                     dtype=np.float32).reshape(-1, 3)
        self.frame_time = float(frame_time)
        values = np.asarray(values)
        if values.ndim != 2 or values.shape[1] != len(codes):
            raise ValueError(f"values: shape {values.shape}, expected (frames, {len(codes)}) "
                             "with one column per channel")
        self.values = np.ascontiguousarray(values, dtype=np.float32)

    # -- construction -------------------------------------------------------
    @classmethod
    def from_arrays(cls, joint_names: Sequence[str], parents, offsets,
                    channels: Sequence[Sequence[str]], frame_time: float, values,
                    end_site_parents: Iterable[int] = (), end_site_offsets=()) -> "Motion":
        """Build a motion from plain arrays (for writers and generators).

        Checks the structure (parents before children, 0..6 distinct known channels
        per joint, values of shape (frames, channels), End Site parents valid) and
        raises ValueError naming the bad field.
        """
        names = [str(n) for n in joint_names]
        m = cls(names, parents, offsets, channels, frame_time, values,
                end_site_parents, end_site_offsets)
        if len(names) != len(m.parents) or len(m.offsets) != len(m.parents):
            raise ValueError(f"joint_names ({len(names)}), parents ({len(m.parents)}) and "
                             f"offsets ({len(m.offsets)}) must have one entry per joint")
        if len(m.channels) != len(names):
            raise ValueError(f"channels: {len(m.channels)} entries, expected one per joint "
                             f"({len(names)})")
        if len(m.end_site_parents) != len(m.end_site_offsets):
            raise ValueError("end_site_parents and end_site_offsets must have the same length")
        if not (m.frame_time > 0 and np.isfinite(m.frame_time)):
            raise ValueError(f"frame_time: {frame_time!r}, expected a positive number of seconds")
        _native.bvh_check(*m._skeleton_arrays())
        return m

    # -- sizes ----------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.values.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints (End Sites not counted)."""
        return len(self.joint_names)

    @property
    def n_channels(self) -> int:
        """Number of channels per frame (columns of values)."""
        return int(self._channel_types.shape[0])

    @property
    def n_end_sites(self) -> int:
        """Number of End Sites."""
        return int(self.end_site_parents.shape[0])

    # -- lookups --------------------------------------------------------------
    def joint_index(self, name: str) -> int:
        """Index of the joint called name (ValueError if absent)."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(f"no joint {name!r} in this motion; joints: "
                             + ", ".join(self.joint_names)) from None

    def channel_index(self, joint, channel: str) -> int:
        """Column of values holding `channel` (e.g. "Yposition") of `joint` (index or name)."""
        j = self.joint_index(joint) if isinstance(joint, str) else int(joint)
        start = int(self._channel_count[:j].sum())
        want = CHANNEL_NAMES[_CODE[channel.lower()]] if channel.lower() in _CODE else channel
        try:
            return start + self.channels[j].index(want)
        except ValueError:
            raise ValueError(f"joint {self.joint_names[j]!r} has no channel {channel!r}; it has "
                             f"{self.channels[j]}") from None

    # -- kinematics -----------------------------------------------------------
    def _skeleton_arrays(self) -> tuple:
        return (self.parents, self.offsets, self._channel_count, self._channel_types,
                self.end_site_parents, self.end_site_offsets)

    def positions(self, end_sites: bool = False) -> np.ndarray:
        """World positions, float32 (F, J, 3) in file units, one row per joint in file order;
        with end_sites=True the End Sites follow as rows J..J+E-1 (F, J+E, 3)."""
        values = np.ascontiguousarray(self.values, dtype=np.float32)
        if values.shape != (self.n_frames, self.n_channels):
            raise ValueError(f"values: shape {values.shape}, expected "
                             f"({self.n_frames}, {self.n_channels})")
        points = self.n_joints + (self.n_end_sites if end_sites else 0)
        out = np.empty((self.n_frames, points, 3), np.float32)
        _native.bvh_fk(*self._skeleton_arrays(), values, self.n_frames, bool(end_sites), out)
        return out

    def copy(self) -> "Motion":
        """A deep copy (values copied too)."""
        return Motion(self.joint_names, self.parents.copy(), self.offsets.copy(), self.channels,
                      self.frame_time, self.values.copy(), self.end_site_parents.copy(),
                      self.end_site_offsets.copy(), self.path,
                      (self._channel_count.copy(), self._channel_types.copy()))

    def __repr__(self) -> str:
        src = f" from {os.path.basename(self.path)!r}" if self.path else ""
        return (f"<Motion{src}: {self.n_joints} joints, {self.n_end_sites} end sites, "
                f"{self.n_channels} channels, {self.n_frames} frames at "
                f"{1.0 / self.frame_time:.4g} fps>")


def read(path) -> Motion:
    """Read a BVH file into a :class:`Motion` (values are a numpy view of the buffer C
    parsed into, no copy). Raises BVHError (file and line in the message) on malformed
    input, OSError when the file cannot be read."""
    path = os.fspath(path)
    (names, parents, offsets, counts, types, es_parents, es_offsets, frame_time, n_frames,
     values) = _native.bvh_read(path)
    counts_a = np.frombuffer(counts, np.int32)
    types_a = np.frombuffer(types, np.uint8)
    channels, k = [], 0
    for n in counts_a.tolist():
        channels.append(tuple(CHANNEL_NAMES[c] for c in types_a[k:k + n].tolist()))
        k += n
    vals = np.frombuffer(values, np.float32).reshape(n_frames, len(types_a))
    # the small arrays are copied so they are writable; values stay a view
    return Motion(names, np.frombuffer(parents, np.int32).copy(),
                  np.frombuffer(offsets, np.float32).copy(), channels, frame_time, vals,
                  np.frombuffer(es_parents, np.int32).copy(),
                  np.frombuffer(es_offsets, np.float32).copy(), path=path,
                  _codes=(counts_a.copy(), types_a.copy()))


def write(path, motion: Motion, precision: int = 6) -> None:
    """Write motion as a BVH file with `precision` decimals per value (0..9).

    The file is written to a temporary file beside it and renamed over `path` only
    once complete, so an existing file is never left half overwritten. Raises
    ValueError for an invalid motion (non-finite values, joints not in depth-first
    order, bad names) and OSError when the file cannot be written.
    """
    path = os.fspath(path)
    values = np.ascontiguousarray(motion.values, dtype=np.float32)
    if values.shape != (motion.n_frames, motion.n_channels):
        raise ValueError(f"values: shape {values.shape}, expected "
                         f"({motion.n_frames}, {motion.n_channels})")
    _native.bvh_write(path, list(motion.joint_names), motion.parents, motion.offsets,
                      motion._channel_count, motion._channel_types, motion.end_site_parents,
                      motion.end_site_offsets, float(motion.frame_time), values,
                      motion.n_frames, int(precision))
