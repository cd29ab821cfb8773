"""Foot contacts from foot and toe heights and speeds, with hysteresis (C: ls_motion.h).

For each foot, the ankle (Foot_*) and the toe (Toes_*) joints are tracked separately; a
joint touches down when it is both within ``enter_height`` of its rest level (the
``rest_percentile`` of its own height over the clip, so the skeleton's joint heights and
the floor do not matter) and slower than ``enter_speed``; it leaves contact when it rises
above ``exit_height`` or moves faster than ``exit_speed``. The foot is planted while its
ankle or its toe is (heel strike to toe-off). Gaps shorter than ``min_gap`` frames are
filled, then contacts shorter than ``min_contact`` frames are dropped (runs touching
the clip's ends are kept: they may be cut by the clip).

The defaults come from ../shared/mocap: standing and stance joints move below 0.1 m/s
(walk) and 0.3 m/s (run, the foot rolls), swinging feet above 1.5 m/s. Enter/exit speeds
of 0.50/0.60 m/s catch touchdowns on the frame they happen (walks then keep double
support and no flight frames, runs the reverse) and still release a toe that pivots
on the ground during a turn; see bench/RESULTS.md (pipeline) for the check over all
walk and run files.
"""
from __future__ import annotations

from dataclasses import astuple, dataclass

import numpy as np

from . import skeleton as sk
from .features import _check_positions

LEFT, RIGHT = 0, 1


@dataclass(frozen=True)
class ContactParams:
    """Thresholds of the contact detector (metres, m/s, frames)."""
    enter_height: float = 0.04
    exit_height: float = 0.07
    enter_speed: float = 0.50
    exit_speed: float = 0.60
    min_contact: int = 3
    min_gap: int = 3
    rest_percentile: float = 5.0


def detect_contacts(positions, frame_time: float, params: ContactParams | None = None
                    ) -> np.ndarray:
    """Bool array (F, 2): column 0 the left foot, column 1 the right foot, True = planted."""
    pos = _check_positions(positions)
    if not frame_time > 0:
        raise ValueError(f"frame_time must be positive, got {frame_time}")
    p = params or ContactParams()
    out = np.zeros((pos.shape[0], 2), dtype=np.uint8)
    from . import _native
    _native.motion_contacts(pos, pos.shape[0], float(frame_time),
                            (float(p.enter_height), float(p.exit_height), float(p.enter_speed),
                             float(p.exit_speed), int(p.min_contact), int(p.min_gap),
                             float(p.rest_percentile)), out)
    return out.astype(bool)


def contact_intervals(contacts_1d) -> list:
    """[(start, end)] half-open frame ranges where a foot's contact signal is True."""
    c = np.asarray(contacts_1d, dtype=bool)
    if c.size == 0:
        return []
    d = np.diff(np.concatenate([[0], c.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), ends.tolist()))


def foot_sliding(positions, frame_time: float, contacts=None) -> float:
    """Mean horizontal speed (m/s) of planted feet: per planted frame the slower of the
    foot's ankle and toe (the point the foot pivots about: the heel rises while the toe
    stays, or the reverse), averaged over both feet. 0 for perfectly pinned feet."""
    pos = _check_positions(positions)
    if contacts is None:
        contacts = detect_contacts(pos, frame_time)
    speeds = []
    for side, joints in ((LEFT, (sk.FOOT_L, sk.TOES_L)), (RIGHT, (sk.FOOT_R, sk.TOES_R))):
        both = contacts[1:, side] & contacts[:-1, side]
        v = np.stack([np.linalg.norm(np.diff(pos[:, j, :][:, [0, 2]], axis=0), axis=1)
                      for j in joints]).min(axis=0) / frame_time
        speeds.append(v[both])
    allv = np.concatenate(speeds)
    return float(allv.mean()) if allv.size else 0.0


def default_params_tuple() -> tuple:
    """The C defaults (ls_contact_params_default) as a tuple, for checks."""
    return astuple(ContactParams())
