"""Automatic segmentation of walks and runs into the six motion primitives.

A *step* runs from one foot's touchdown (the first frame of a contact, see
``locostyle.contacts``) to the other foot's touchdown. We name a step after its
**stance foot**: ``leftStance`` is the step that starts when the left foot touches
down; the left foot carries the body while the right foot swings forward and the step
ends when the right foot touches down. So walking alternates
``leftStance -> rightStance -> leftStance ...``.

- ``begin{Left,Right}Stance``: the first step after standing. The clip starts when the
  body starts to move (the last frame before the first lift-off where the hips' ground
  speed is below ``stand_speed``) and ends at the swing foot's touchdown; it is named after
  the foot that stays planted (the right foot leaves first -> ``beginLeftStance``).
- ``end{Left,Right}Stance``: the last step before standing: from the stance foot's
  touchdown, over the other foot's closing step, until the hips have settled after the
  last touchdown (the first frame slower than ``stand_speed``, else the slowest frame
  within ``end_settle_max`` seconds).
- A clip "starts standing" when both feet are planted on its first frame and stay so for
  ``stand_time`` seconds with the hips slower than ``moving_speed``; it "ends standing"
  when no foot lifts off after the last touchdown, both feet are planted on the last
  frame and the hips slow down below ``moving_speed`` after the last touchdown. Partial steps at a clip that starts or ends mid-walk are dropped.

Frames: a ``Primitive(name, start, end, duration)`` covers frames ``start..end`` with
``end`` the first frame of the next primitive (the touchdown that closes the step), so
consecutive primitives share their seam frame; ``duration = (end - start) * frame_time``
seconds. The clip of a primitive is ``features[start:end + 1]`` (``end + 1 - start``
frames), which ``extract_instances`` resamples to 60 frames.
A step whose stance foot repeats (a touchdown of the other foot was missed) or whose
duration falls outside ``[min_step, max_step]`` breaks the sequence: it is dropped and
reported by ``analyse``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, NamedTuple, Sequence, Tuple

import numpy as np

from . import contacts as ct
from . import features as fe
from . import windows

SIDES = ("Left", "Right")
KINDS = ("begin", "", "end")


class Primitive(NamedTuple):
    """One primitive instance: frames start..end (end = first frame of the next one)."""
    name: str
    start: int
    end: int
    duration: float = 0.0

    @property
    def n_frames(self) -> int:
        """Frames of the clip including the closing seam frame (end + 1 - start)."""
        return self.end + 1 - self.start


def primitive_name(action: str, kind: str, side: int) -> str:
    """e.g. primitive_name('walk', 'begin', 0) -> 'walk_beginLeftStance'."""
    s = SIDES[side]
    return f"{action}_{kind}{s}Stance" if kind else f"{action}_{s.lower()}Stance"


def primitive_names(action: str = "walk") -> List[str]:
    """The six primitive names of an action, begin, steady and end, left then right."""
    return [primitive_name(action, k, s) for k in KINDS for s in (0, 1)]


@dataclass(frozen=True)
class SegmentParams:
    """Thresholds of the segmentation (seconds, m/s)."""
    stand_speed: float = 0.12   # hips ground speed below which the body is at rest
    moving_speed: float = 0.30  # a clip starting/ending faster than this is mid-walk
    stand_time: float = 0.20    # both feet planted this long at the start = standing
    min_step: float = 0.12      # shorter steps are errors
    max_step: float = 1.50      # longer steps are errors
    end_settle_max: float = 1.5  # the end step lasts at most this after the last touchdown
    contacts: ct.ContactParams = field(default_factory=ct.ContactParams)


@dataclass
class Analysis:
    """Everything segmentation found in one clip."""
    primitives: List[Primitive]
    contacts: np.ndarray
    touchdowns: List[Tuple[int, int]]   # (frame, foot)
    starts_standing: bool
    ends_standing: bool
    problems: List[str]

    @property
    def alternating(self) -> bool:
        """No repeated stance foot and no step of implausible length."""
        return not any(p.startswith(("repeated", "step")) for p in self.problems)

    @property
    def clean(self) -> bool:
        """Starts with a begin, ends with an end primitive, feet alternate, one sequence."""
        return (bool(self.primitives) and "_begin" in self.primitives[0].name and
                "_end" in self.primitives[-1].name and self.alternating and
                len(sequences(self.primitives)) == 1)


def _hip_speed(positions: np.ndarray, frame_time: float) -> np.ndarray:
    r = positions[:, 0, :][:, [0, 2]].astype(np.float64)
    if len(r) < 2:
        return np.zeros(len(r))
    v = np.gradient(r, axis=0) / frame_time
    return np.linalg.norm(v, axis=1)


def analyse(positions, frame_time: float, action: str = "walk",
            params: SegmentParams | None = None) -> Analysis:
    """Contacts, touchdowns, standing at the ends, primitives and problems of one clip."""
    p = params or SegmentParams()
    pos = fe._check_positions(positions)
    n = pos.shape[0]
    c = ct.detect_contacts(pos, frame_time, p.contacts)
    speed = _hip_speed(pos, frame_time)
    problems: List[str] = []

    downs, lifts = [], []
    for foot in (0, 1):
        for s, e in ct.contact_intervals(c[:, foot]):
            if s > 0:
                downs.append((s, foot))
            if e < n:
                lifts.append((e, foot))
    downs.sort()
    lifts.sort()

    stand_frames = max(1, int(round(p.stand_time / frame_time)))
    starts_standing = bool(
        c[0].all() and n > stand_frames and c[:stand_frames].all() and
        speed[:stand_frames].max() < p.moving_speed)
    last_down = downs[-1][0] if downs else -1
    ends_standing = bool(
        downs and not any(f > last_down for f, _ in lifts) and c[-1].all() and
        speed[last_down:].min() < p.moving_speed)

    prims: List[Primitive] = []
    ft = frame_time

    def add(kind: str, side: int, start: int, end: int):
        prims.append(Primitive(primitive_name(action, kind, side), int(start), int(end),
                               float((end - start) * ft)))

    # steady steps between consecutive touchdowns
    steps = []
    for (f0, foot0), (f1, foot1) in zip(downs[:-1], downs[1:]):
        dur = (f1 - f0) * ft
        if foot0 == foot1:
            problems.append(f"repeated {SIDES[foot0].lower()} touchdown at frames {f0} and {f1} "
                            f"(the {SIDES[1 - foot0].lower()} foot's touchdown was not seen)")
            steps.append(None)
        elif not p.min_step <= dur <= p.max_step:
            problems.append(f"step {f0}-{f1} lasts {dur:.2f} s (outside {p.min_step}-"
                            f"{p.max_step} s)")
            steps.append(None)
        else:
            steps.append((f0, f1, foot0))

    begin_done = False
    if starts_standing and lifts and downs:
        lo, swing = lifts[0]
        first = next((d for d in downs if d[0] > lo), None)
        if first is None or first[1] != swing:
            problems.append("start: the first lifted foot does not touch down first")
        else:
            s = lo
            while s > 0 and speed[s] >= p.stand_speed:
                s -= 1
            dur = (first[0] - s) * ft
            if dur <= p.max_step + 1.0:
                add("begin", 1 - swing, s, first[0])
                begin_done = True
            else:
                problems.append(f"begin step {s}-{first[0]} too long ({dur:.2f} s)")
    elif not starts_standing and n and speed[0] < p.moving_speed and c[0].all():
        problems.append("start: both feet planted and slow but not for "
                        f"{p.stand_time:.2f} s (too short to count as standing)")

    end_step = None
    if ends_standing and len(downs) >= 2 and steps and steps[-1] is not None:
        f0, f1, foot0 = steps[-1]
        limit = min(n - 1, f1 + int(round(p.end_settle_max / ft)))
        tail = speed[f1:limit + 1]
        slow = np.flatnonzero(tail < p.stand_speed)
        e = f1 + int(slow[0] if slow.size else np.argmin(tail))
        end_step = (f0, e, foot0)
        steps = steps[:-1]

    begin_end = prims[0].end if begin_done else -1
    for st in steps:
        if st is None:
            continue
        f0, f1, foot0 = st
        if f0 < begin_end:
            continue
        add("", foot0, f0, f1)
    if end_step is not None:
        f0, e, foot0 = end_step
        if f0 >= begin_end:
            add("end", foot0, f0, e)
    prims.sort(key=lambda q: q.start)
    return Analysis(prims, c, downs, starts_standing, ends_standing, problems)


def segment(positions, frame_time: float, action: str = "walk",
            params: SegmentParams | None = None) -> List[Primitive]:
    """The primitives of one clip in time order (see the module doc for the rules)."""
    return analyse(positions, frame_time, action, params).primitives


def sequences(primitives: Sequence[Primitive]) -> List[List[str]]:
    """Names of contiguous runs of primitives (a gap or a dropped step splits a run)."""
    out: List[List[str]] = []
    prev = None
    for q in primitives:
        if prev is None or q.start != prev.end:
            out.append([])
        out[-1].append(q.name)
        prev = q
    return out


def transitions(primitives: Sequence[Primitive]) -> List[Tuple[str, str]]:
    """Observed transitions (a, b): b starts on the frame where a ends."""
    return [(a.name, b.name) for a, b in zip(primitives[:-1], primitives[1:])
            if b.start == a.end]


def extract_instances(features, primitives: Sequence[Primitive], length: int = 60
                      ) -> Dict[str, Tuple[np.ndarray, np.ndarray]]:
    """{name: (clips float32 (n, length, 66), durations float64 (n,) seconds)}: every
    primitive's frames start..end resampled to `length` frames with
    ``windows.resample_clip`` (the root path is kept exactly). Play a resampled clip
    back with frame_time = duration / (length - 1)."""
    feat = fe._check_features(features)
    groups: Dict[str, list] = {}
    for q in primitives:
        if q.end >= feat.shape[0] or q.start < 0 or q.end <= q.start:
            raise ValueError(f"primitive {q} lies outside the clip of {feat.shape[0]} frames")
        clip = windows.resample_clip(feat[q.start:q.end + 1], length,
                                     q.duration / (q.end - q.start))
        groups.setdefault(q.name, []).append((clip, q.duration))
    return {k: (np.stack([c for c, _ in v]).astype(np.float32),
                np.array([d for _, d in v], dtype=np.float64)) for k, v in groups.items()}


def segment_dataset(clips: Sequence[Tuple[np.ndarray, float]], action: str = "walk",
                    length: int = 60, params: SegmentParams | None = None):
    """Segment many (positions, frame_time) clips: returns (instances {name: (clips (n,
    length, 66), durations (n,))}, sequences [[names]], transitions {(a, b): count})."""
    inst: Dict[str, Tuple[list, list]] = {}
    seqs: List[List[str]] = []
    trans: Dict[Tuple[str, str], int] = {}
    for pos, ft in clips:
        prims = segment(pos, ft, action, params)
        if not prims:
            continue
        feat = fe.positions_to_features(pos, ft)
        for name, (c, d) in extract_instances(feat, prims, length).items():
            a, b = inst.setdefault(name, ([], []))
            a.append(c)
            b.append(d)
        seqs.extend(sequences(prims))
        for t in transitions(prims):
            trans[t] = trans.get(t, 0) + 1
    out = {k: (np.concatenate(a), np.concatenate(b)) for k, (a, b) in inst.items()}
    return out, seqs, trans
