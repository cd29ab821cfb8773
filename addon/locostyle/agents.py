"""Crowds of agents with routes and goals: plan them together, then synthesise each walk.

``plan_crowd(agents)`` moves every agent as a disc on the ground plane, step by step
(``dt``): each wants to go along its route at its own speed (pure pursuit of a point a
little ahead on the route, slowing into its goal), and reciprocal avoidance (ORCA, in C:
``locostyle.avoidance``) turns those preferred velocities into velocities that keep every
pair apart, so agents slow down, wait or side-step for each other, as a walker can: never
backing away, nor back along the route (ORCA's forward-only half-planes), and standing
rather than edging sideways slowly. The result is each agent's planned ground track over
time.

``synthesise_crowd(library, agents, plans)`` then walks every agent along its planned
track with the style's own steps (``synthesis.generate_motion`` along a path: typical
steps, the heading steered onto the track, the foot clean-up), with a speed profile taken
from the plan, so it passes each point of its track about when the plan does; the
``timing`` step retimes the result to the plan within what looks natural (see
``retime_to_plan``). ``closest_approach`` measures what the artist gets: the smallest
distance between any two agents' hips over time.

``walk_crowd(library, agents)`` does both, and checks the walks: where two still come
closer than ``MIN_DISTANCE`` after their walks were drawn again, it plans once more with
those agents' discs larger and walks again those whose plans changed.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from . import synthesis
from .library import NEUTRAL, Library
from .pathfollow import DensePath

#: radius (m) of an agent's disc in the plan: two agents' planned tracks stay twice that
#: apart; the walks follow them within about 10 cm (the hips stay >= 0.45 m apart)
AGENT_RADIUS = 0.35
#: planning time step (s) and how far ahead avoidance looks (s) ...
PLAN_DT = 0.1
TIME_HORIZON = 2.0
#: ... or, for a slow crowd, as long as it takes to walk this far (m) at the crowd's median
#: preferred speed (2 s at the neutral library's 1.12 m/s): slow walkers who looked 2 s ahead
#: saw each other 1.5 m away and jammed (elderly, 0.73 m/s, in the corridor: 1.66 x free
#: walking time in the plan, 1.15 looking 3 s ahead)
AVOID_DISTANCE = 2.24
NEIGHBOR_DIST = 4.0
MAX_NEIGHBORS = 12
#: an agent aims at the route point this far (m) beyond its nearest one ...
PLAN_LOOKAHEAD = 1.0
#: ... slows into its goal over this many seconds, and has arrived within this (m)
ARRIVE_TIME = 1.0
ARRIVE_RADIUS = 0.2
#: an agent that has moved less than SETTLE_MOVE (m) in SETTLE_TIME (s) within SETTLE_RADIUS
#: (m) of its goal (others stand on it) stops there: it has arrived as near as it can
SETTLE_TIME = 2.0
SETTLE_MOVE = 0.15
SETTLE_RADIUS = 1.5
#: ... and one within PASS_RADIUS (m) of its goal that is pushed away from it stops too
PASS_RADIUS = 0.6
#: every GOAL_SWAP_TIME seconds the agents of a group (``Agent.group``) still walking trade
#: routes pairwise wherever that lowers the sum of their squared distances to their goals
#: (assignments that minimise it do not cross): in the 4 x 10 crossing, streams whose order
#: got shuffled in the middle otherwise jam in front of their own standing members
GOAL_SWAP_TIME = 1.0
#: right of way for who has waited: an agent behind its free-walking schedule by t seconds
#: takes the share exp(-t / RIGHT_OF_WAY) (at least MIN_RESPONSIBILITY) of the avoidance
#: (ORCA's responsibility), the others the rest, so nobody waits without end while others
#: pass (0: the classic half and half). Measured on the plans of the corridor and the
#: crossing over 4 seeds (bench/RESULTS.md, crowd): the corridor's worst time 1.41 / 1.15 /
#: never / 1.19 -> 1.37 / 1.13 / 1.19 / 1.17 x free walking time
RIGHT_OF_WAY = 4.0
MIN_RESPONSIBILITY = 0.1
#: the planned discs never move against their preferred velocity (ORCA's forward-only
#: half-plane, ``avoidance.orca_velocities``): a disc pushed back makes a track no walk
#: follows (a walk does not step backwards; it waited ahead of its plan, in the others' way)
FORWARD_ONLY = True
#: ... nor against its route's tangent while it heads on along the route (a second
#: forward-only half-plane): a disc pushed far off its route otherwise comes back to it
#: diagonally backwards, a hook the walk cuts into the others' way (exhausted, crossing
#: seed 1: closest hips 0.30 -> 0.50 m); an agent that has stood for SIDESTEP_PATIENCE
#: (slower than STILL_SPEED) is freed of it until it moves again (neutral crossing seed 6:
#: one stood 6 s, 1.55 x its free walking time to come within 2 m of its goal)
FORWARD_TANGENT = True
STILL_SPEED = 0.1
#: ... and a disc that would only edge sideways, slower than SIDESTEP_SPEED (m/s) at more
#: than SIDESTEP_ANGLE from where it wants to go, stands instead: a walk cannot step aside
#: and back (its track cuts the excursion and stays in the other's way: elderly, 0.73 m/s,
#: in the corridor, closest hips 0.06 -> 0.56 m; the plans keep 0.68-0.70 m)
SIDESTEP_ANGLE = math.radians(60.0)
SIDESTEP_SPEED = 0.3
#: ... for at most this long (s) at a time: then it does edge aside (else two who wait for
#: each other, or one before a standing agent, wait for ever)
SIDESTEP_PATIENCE = 2.0


@dataclass
class Agent:
    """One character of a crowd: where it goes and how.

    route: (N >= 2, 2) ground points (x, z) in metres, its last point the goal; style: a
    style of the library; speed: preferred walking speed (m/s; None: the style's natural
    speed, ``synthesis.speed_range``); delay: seconds before it sets off; group: agents
    of one group (the lanes of one route, say) share their routes' goals as places to
    fill: while planning, who walks which of the group's routes is swapped wherever that
    brings the agents nearer their goals (``plan_crowd``), so that nobody ends up behind a
    group-mate who already stands on its way (None: the agent keeps its own route)."""
    route: np.ndarray
    style: str = NEUTRAL
    speed: Optional[float] = None
    radius: float = AGENT_RADIUS
    delay: float = 0.0
    style_changes: Sequence[Tuple[float, str]] = ()   # (metres along, style) marks
    group: Optional[int] = None

    def __post_init__(self):
        self.route = synthesis.path_polyline(self.route)
        if self.speed is not None and not (math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"agent speed must be a positive number of m/s, got {self.speed!r}")
        if not (math.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"agent radius must be a positive number of metres, got {self.radius!r}")
        if not (math.isfinite(self.delay) and self.delay >= 0):
            raise ValueError(f"agent delay must be >= 0 seconds, got {self.delay!r}")


@dataclass
class Plan:
    """An agent's planned ground track: positions (T, 2) at times (T,) seconds."""
    times: np.ndarray
    positions: np.ndarray
    arrival: Optional[float] = None      # seconds, None if it did not arrive in time
    speed: float = 0.0                   # its preferred speed (m/s)
    route: Optional[np.ndarray] = None   # the route it walked (its group's, see Agent.group)

    def progress(self) -> np.ndarray:
        """Metres travelled along the track at each time (T,)."""
        step = np.linalg.norm(np.diff(self.positions, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(step)])


def preferred_speeds(library: Optional[Library], agents: Sequence[Agent],
                     action: str = "walk") -> np.ndarray:
    """Each agent's preferred speed: its own, or its style's natural one (1.2 m/s without
    a library)."""
    out = np.empty(len(agents))
    cache = {}
    for i, a in enumerate(agents):
        if a.speed is not None:
            out[i] = a.speed
        elif library is None:
            out[i] = 1.2
        else:
            if a.style not in cache:
                cache[a.style] = synthesis.speed_range(library, a.style, action)[1]
            out[i] = cache[a.style]
    return out


class _Route:
    """A route tracked while planning: its nearest point follows the agent along it
    (``pathfollow.DensePath``, so a route that crosses itself is walked in order)."""

    def __init__(self, points: np.ndarray, ds: float = 0.05):
        self.path = DensePath(synthesis.Polyline(points), ds=ds)
        self.length = self.path.length
        self.goal = np.array([self.path.px[-1], self.path.pz[-1]])
        self.idx = 0

    def aim(self, q: np.ndarray, lookahead: float) -> Tuple[np.ndarray, float]:
        """(the point to head for, metres left to the goal) from position q: the route
        point `lookahead` beyond q's nearest one; near the goal, the goal itself."""
        self.idx = self.path.nearest(float(q[0]), float(q[1]), self.idx)
        at = self.idx * self.path.ds
        along = self.length - at
        if along <= lookahead:
            return self.goal, float(np.linalg.norm(self.goal - q))
        return np.array(self.path.point(at + lookahead)), float(along)

    def tangent(self, span: float = 0.5) -> np.ndarray:
        """The route's unit direction at the nearest point found by the last ``aim`` (over
        `span` metres ahead of it), (0, 0) at the goal."""
        at = self.idx * self.path.ds
        a = np.array(self.path.point(at))
        d = np.array(self.path.point(min(at + span, self.length))) - a
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-9 else np.zeros(2)


def plan_crowd(agents: Sequence[Agent], library: Optional[Library] = None, avoid: bool = True,
               dt: float = PLAN_DT, max_time: Optional[float] = None, action: str = "walk",
               time_horizon: Optional[float] = None, neighbor_dist: float = NEIGHBOR_DIST,
               max_neighbors: int = MAX_NEIGHBORS,
               right_of_way: float = RIGHT_OF_WAY) -> List[Plan]:
    """Plan every agent's ground track together (see the module doc). Without `avoid`
    each agent simply follows its route. max_time: seconds to plan at most (default: long
    enough for the slowest agent to walk its route three times); right_of_way: seconds
    (``RIGHT_OF_WAY``; 0: off) of lateness over which an agent's share of the avoidance
    falls, so that those who waited go first; time_horizon: seconds avoidance looks ahead
    (default: ``TIME_HORIZON``, or the time to walk ``AVOID_DISTANCE`` at the crowd's
    median preferred speed where that is longer)."""
    from . import avoidance

    if not agents:
        return []
    n = len(agents)
    speeds = preferred_speeds(library, agents, action)
    if time_horizon is None:
        time_horizon = max(TIME_HORIZON, AVOID_DISTANCE / max(float(np.median(speeds)), 1e-3))
    routes = [_Route(a.route) for a in agents]
    radius = np.array([a.radius for a in agents], dtype=np.float32)
    delay = np.array([a.delay for a in agents])
    if max_time is None:
        max_time = float(max(3.0 * r.length / v + d for r, v, d in zip(routes, speeds, delay)))
    steps = int(math.ceil(max_time / dt))
    pos = np.array([a.route[0] for a in agents], dtype=np.float64)
    vel = np.zeros((n, 2))
    arrived = np.full(n, np.nan)
    track = [pos.copy()]
    last_left = np.full(n, np.inf)
    settle_steps = int(round(SETTLE_TIME / dt))
    route_of = np.arange(n)                 # which route each agent walks (groups trade)
    lengths = np.array([r.length for r in routes])
    left_of = lengths.copy()
    groups = _groups(agents)
    swap_steps = max(1, int(round(GOAL_SWAP_TIME / dt)))
    stood = np.zeros(n, dtype=np.int64)        # steps each has stood instead of edging aside
    still = np.zeros(n, dtype=np.int64)        # steps each has (nearly) stood, for any reason
    patience = int(round(SIDESTEP_PATIENCE / dt))
    for k in range(steps):
        t = k * dt
        pref = np.zeros((n, 2))
        forward = np.zeros((n, 2))           # a second direction each keeps (FORWARD_ONLY)
        moving = (t >= delay) & np.isnan(arrived)
        if groups and k % swap_steps == 0:
            _trade_routes(groups, moving, pos, routes, route_of)
        for i in np.flatnonzero(moving):
            target, left = routes[route_of[i]].aim(pos[i], PLAN_LOOKAHEAD)
            left_of[i] = left
            stalled = (k >= settle_steps and left <= SETTLE_RADIUS and
                       np.linalg.norm(pos[i] - track[k - settle_steps][i]) < SETTLE_MOVE)
            # near its goal and being pushed away from it (others pass across it): it stops
            # where it is, rather than be carried past and loop back (a hook no walk follows)
            pushed = left <= PASS_RADIUS and left > last_left[i] + 1e-3
            last_left[i] = left
            if left <= ARRIVE_RADIUS or stalled or pushed:
                arrived[i] = t
                continue
            d = target - pos[i]
            dist = float(np.linalg.norm(d))
            if dist > 1e-9:
                v = min(speeds[i], left / ARRIVE_TIME + 0.2)
                pref[i] = d / dist * v
                tangent = routes[route_of[i]].tangent()
                if left > PLAN_LOOKAHEAD and float(tangent @ d) > 0.0 and still[i] <= patience:
                    forward[i] = tangent
        moving = (t >= delay) & np.isnan(arrived)
        max_speed = np.where(moving, 1.15 * speeds, 0.0).astype(np.float32)
        if avoid and n > 1:
            resp = None
            if right_of_way > 0:
                late = np.maximum(t - delay, 0.0) - (lengths[route_of] - left_of) / speeds
                resp = np.clip(np.exp(-np.maximum(late, 0.0) / right_of_way),
                               MIN_RESPONSIBILITY, 1.0).astype(np.float32)
            vel = avoidance.orca_velocities(pos, vel, pref, radius, max_speed,
                                            responsibility=resp,
                                            time_horizon=time_horizon,
                                            neighbor_dist=neighbor_dist,
                                            max_neighbors=max_neighbors, dt=dt,
                                            forward_only=FORWARD_ONLY,
                                            forward=forward if FORWARD_TANGENT else None)
            vel = np.asarray(vel, dtype=np.float64)
            edging = _edging(vel, pref)
            stood = np.where(edging, stood + 1, 0)
            vel[edging & (stood <= patience)] = 0.0
        else:
            vel = pref
        vel[~moving] = 0.0
        still = np.where(np.linalg.norm(vel, axis=1) < STILL_SPEED, still + 1, 0)
        pos = pos + vel * dt
        track.append(pos.copy())
        if not np.isnan(arrived).any() and t > delay.max():
            break
    track = np.stack(track, axis=1)                          # (n, T, 2)
    times = np.arange(track.shape[1]) * dt
    return [Plan(times=times, positions=track[i], speed=float(speeds[i]),
                 arrival=None if np.isnan(arrived[i]) else float(arrived[i]),
                 route=np.asarray(agents[route_of[i]].route, dtype=np.float64))
            for i in range(n)]


def _edging(vel: np.ndarray, pref: np.ndarray) -> np.ndarray:
    """(n,) bool: velocities slower than ``SIDESTEP_SPEED`` and more than ``SIDESTEP_ANGLE``
    away from the preferred ones (a disc edging sideways)."""
    vn, pn = np.linalg.norm(vel, axis=1), np.linalg.norm(pref, axis=1)
    ok = (vn > 1e-9) & (pn > 1e-9) & (vn < SIDESTEP_SPEED)
    cos = np.ones(len(vel))
    cos[ok] = (vel[ok] * pref[ok]).sum(axis=1) / (vn[ok] * pn[ok])
    return ok & (cos < math.cos(SIDESTEP_ANGLE))


def _groups(agents: Sequence[Agent]) -> List[np.ndarray]:
    """Indices of the agents of each group with more than one member."""
    by: dict = {}
    for i, a in enumerate(agents):
        if a.group is not None:
            by.setdefault(a.group, []).append(i)
    return [np.array(v) for v in by.values() if len(v) > 1]


def _trade_routes(groups: List[np.ndarray], moving: np.ndarray, pos: np.ndarray,
                  routes: List["_Route"], route_of: np.ndarray, passes: int = 4) -> None:
    """Within each group, walking agents swap routes pairwise while a swap lowers the
    sum of squared distances to their routes' goals (in place on ``route_of``)."""
    for members in groups:
        m = members[moving[members]]
        if len(m) < 2:
            continue
        goals = np.array([routes[r].goal for r in route_of[m]])
        d2 = ((pos[m][:, None, :] - goals[None, :, :]) ** 2).sum(axis=2)  # agent x goal
        assign = np.arange(len(m))          # agent a walks to goals[assign[a]]
        rows = np.arange(len(m))
        for _ in range(passes):
            swapped = False
            for a in range(len(m)):
                # a against every later b, in order: the first b that a swap improves is
                # swapped, and the scan goes on from there with a's new goal
                start = a + 1
                while start < len(m):
                    b = rows[start:]
                    gain = (d2[a, assign[a]] + d2[b, assign[b]]) - (d2[a, assign[b]] + d2[b, assign[a]])
                    hit = np.flatnonzero(gain > 1e-6)
                    if hit.size == 0:
                        break
                    j = start + int(hit[0])
                    assign[a], assign[j] = assign[j], assign[a]
                    swapped = True
                    start = j + 1
            if not swapped:
                break
        route_of[m] = route_of[m][assign]


#: a plan's track is smoothed over this long (s, sigma) before it is walked (the jostling
#: of a disc among others is not a path a person walks) ...
TRACK_SIGMA = 0.15
#: ... and followed tightly: the walk aims this far ahead on it (m; artists' paths: 0.7)
TRACK_LOOKAHEAD = 0.4


def _track_path(plan: Plan, spacing: float = 0.25) -> Tuple[np.ndarray, np.ndarray]:
    """(the plan's track, smoothed, as a path of points about `spacing` apart (P, 2), the
    time at which the plan passes each (P,))."""
    from .features import gaussian_smooth_numpy
    sigma = TRACK_SIGMA / max(float(plan.times[1] - plan.times[0]), 1e-6) if len(plan.times) > 1 else 0
    smooth = gaussian_smooth_numpy(plan.positions, sigma)
    smooth[0], smooth[-1] = plan.positions[0], plan.positions[-1]
    plan = Plan(times=plan.times, positions=smooth, arrival=plan.arrival, speed=plan.speed)
    prog = plan.progress()
    if prog[-1] < 1e-6:
        return plan.positions[[0, -1]], plan.times[[0, -1]]
    marks = np.arange(0.0, prog[-1], spacing)
    marks = np.append(marks, prog[-1])
    # times at which the plan reaches each mark (progress is non-decreasing)
    keep = np.concatenate([[True], np.diff(prog) > 1e-9])
    t = np.interp(marks, prog[keep], plan.times[keep])
    x = np.interp(marks, prog[keep], plan.positions[keep, 0])
    z = np.interp(marks, prog[keep], plan.positions[keep, 1])
    return _unhook(np.stack([x, z], 1), t, plan.speed)


#: a planned track's corner sharper than this (radians) is a disc's jostle, not a turn a
#: walker makes: its point is dropped (``_unhook``). 100 degrees rather than 75: a disc's
#: sidestep out of another's way (and back) turns by 75-100 degrees; cut out, the walk
#: stayed in the other's way (crossing seeds 0-7, closest hips: 0.46-0.61 m against
#: 0.33-0.61 at 75; 1,000 agents: 2 pairs under 0.45 m against 4; at 130 a reversal is
#: kept and the walk turns round into its neighbour, 0.15 m)
TRACK_MAX_TURN = math.radians(100.0)
#: ... and of two corners in a row that together turn further than this, the sharper (a
#: reversal rounded over two points by the smoothing)
TRACK_MAX_REVERSAL = math.radians(150.0)


def _unhook(path: np.ndarray, t: np.ndarray, speed: Optional[float] = None
            ) -> Tuple[np.ndarray, np.ndarray]:
    """(path, times) without the points where the track turns sharper than
    ``TRACK_MAX_TURN``: where a disc was pushed back and forth among others, or hooked
    round at its goal. The walk waits there instead (``retime_to_plan``), and its length
    is measured to the real end of the track (a hook at the end made the walk's end look
    short of it, and the walk overshot its goal by a metre or more). With `speed` (m/s),
    the walk waits before a hook, not after it: it reaches the hook's first point only in
    time to walk the cut across at that speed when the plan leaves the hook (a disc that
    stepped aside for another to pass and came back: crossing the cut early put the walk
    in the other's way)."""
    keep = np.ones(len(path), bool)
    while True:
        idx = np.flatnonzero(keep)
        if len(idx) < 3:
            break
        seg = np.diff(path[idx], axis=0)
        head = np.arctan2(seg[:, 0], seg[:, 1])
        turn = np.abs(synthesis.wrap_angle(np.diff(head)))
        sharp = np.flatnonzero(turn > TRACK_MAX_TURN)
        if sharp.size == 0 and len(idx) >= 4:   # a U-turn over two corners
            turn2 = np.abs(synthesis.wrap_angle(head[2:] - head[:-2]))
            u = np.flatnonzero(turn2 > TRACK_MAX_REVERSAL)
            if u.size:
                j = u[np.argmax(turn2[u])]
                sharp = np.array([j if turn[j] >= turn[j + 1] else j + 1])
        if sharp.size == 0:
            break
        keep[idx[1 + sharp[np.argmax(turn[sharp])]]] = False   # the sharpest first
    idx = np.flatnonzero(keep)
    t = t.astype(np.float64, copy=True)
    if speed is not None and speed > 0:
        for a, b in zip(idx[:-1], idx[1:]):
            if b - a > 1:     # points dropped between a and b: be at a when the cut starts
                t[a] = max(t[a], t[b] - float(np.linalg.norm(path[b] - path[a])) / speed)
    return path[idx], t[idx]


#: after synthesis, an agent whose hips come closer than MIN_DISTANCE (m) to another's has
#: its walk drawn again with other seeds, up to REDRAWS times per round, for at most
#: REDRAW_ROUNDS rounds (a walk follows its planned track within 0.1 m at 90 % of frames but
#: up to 0.5-0.8 m where the track turns sharply or waits, differently for every draw)
MIN_DISTANCE = 0.45
REDRAWS = 8
REDRAW_ROUNDS = 3


def synthesise_crowd(library: Library, agents: Sequence[Agent], plans: Sequence[Plan],
                     seed: int = 0, action: str = "walk", ground=None,
                     min_distance: Optional[float] = MIN_DISTANCE,
                     keep: Optional[dict] = None) -> List["synthesis.GeneratedMotion"]:
    """Each agent walked along its planned track (see the module doc), on `ground` (a
    terrain ``f(x, z) -> y``) when given; motion k starts at ``agents[k].delay``. With
    `min_distance` (m; None: off) the walks of agents that come closer than that are
    drawn again (``separate_walks``). keep: {k: motion} walks already made for these plans
    (not walked again)."""
    strides = {a.style: crowd_strides(library, a.style, action) for a in agents}
    walk = lambda k, s: _walk_agent(library, agents[k], plans[k], s, action, ground,  # noqa: E731
                                    strides[agents[k].style])
    keep = keep or {}
    out = [keep[k] if k in keep else walk(k, seed + 7919 * k) for k in range(len(agents))]
    if min_distance is not None and len(out) > 1:
        out = separate_walks(agents, out, walk, seed, float(min_distance), plans=plans)
    return out


#: where walks still come closer than MIN_DISTANCE after their redraws, the crowd is planned
#: again with those agents' discs REPLAN_GROWTH (m) larger, up to REPLANS times, and the
#: agents whose plans changed are walked again; the closest-kept result is returned (a walk
#: cannot follow every plan: where it cut a planned sidestep it stood in another's way)
REPLANS = 2
REPLAN_GROWTH = 0.1
#: ... already where walks come closer than min_distance + REPLAN_MARGIN (m): a margin for
#: the walks of other libraries (the 26 of 84 scenes that kept 0.45-0.48 m: now 0.458-0.572 m)
REPLAN_MARGIN = 0.03
#: a re-planned agent whose plan moved nowhere more than this (m) keeps its walk
SAME_PLAN = 1e-3


def walk_crowd(library: Library, agents: Sequence[Agent], avoid: bool = True, seed: int = 0,
               action: str = "walk", ground=None, min_distance: Optional[float] = MIN_DISTANCE,
               replans: int = REPLANS, stats: Optional[dict] = None,
               **plan_options) -> Tuple[List[Plan], List]:
    """(plans, motions) of a crowd: ``plan_crowd`` then ``synthesise_crowd``; where walks
    still come closer than `min_distance` (+ ``REPLAN_MARGIN``), planned again with the
    discs of the agents concerned ``REPLAN_GROWTH`` larger (up to `replans` times; only
    agents whose plans changed are walked again), and the result whose closest two agents
    keep the most distance is returned. plan_options go to ``plan_crowd``; stats, a dict,
    gets the seconds spent planning and walking, the number of re-plans, and per round the
    agents walked and the closest two agents' distance (None: none too close)."""
    stats = {} if stats is None else stats
    stats.update(plan_s=0.0, synthesis_s=0.0, replans=0, walked=[], closest=[])
    crowd = list(agents)
    best = None
    plans, motions = None, None
    for r in range(max(0, int(replans)) + 1):
        stats["replans"] = r
        t0 = time.perf_counter()
        new_plans = plan_crowd(crowd, library, avoid=avoid, action=action, **plan_options)
        t1 = time.perf_counter()
        stats["plan_s"] += t1 - t0
        keep = {} if plans is None else {k: motions[k] for k, (a, b) in enumerate(zip(plans, new_plans))
                                         if _same_plan(a, b)}
        plans = new_plans
        stats["walked"].append(len(agents) - len(keep))
        motions = synthesise_crowd(library, agents, plans, seed=seed, action=action, ground=ground,
                                   min_distance=min_distance, keep=keep)
        stats["synthesis_s"] += time.perf_counter() - t1
        if min_distance is None or not avoid or len(agents) < 2:
            return plans, motions
        close, closest = _close_agents(agents, motions, float(min_distance) + REPLAN_MARGIN)
        stats["closest"].append(closest if close.size else None)
        if best is None or closest > best[0]:
            best = (closest, plans, motions)
        if close.size == 0:
            break
        grown = set(close.tolist())
        crowd = [dataclasses.replace(a, radius=a.radius + REPLAN_GROWTH) if k in grown else a
                 for k, a in enumerate(crowd)]
    return best[1], best[2]


def _same_plan(a: Plan, b: Plan, tolerance: float = SAME_PLAN) -> bool:
    """Whether two plans of one agent agree within `tolerance` (m) at every time (a plan
    that ends sooner stands at its last point)."""
    if a.arrival != b.arrival:
        return False
    T = min(len(a.positions), len(b.positions))
    if T == 0 or np.abs(a.positions[:T] - b.positions[:T]).max() > tolerance:
        return False
    return all(np.abs(p.positions[T:] - p.positions[T - 1]).max(initial=0.0) <= tolerance
               for p in (a, b))


def _close_agents(agents: Sequence[Agent], motions, min_distance: float
                  ) -> Tuple[np.ndarray, float]:
    """(indices of the agents whose hips come closer than min_distance to another's, the
    closest two agents' distance among them: inf where none is that close)."""
    hips, _ = _hips_tracks(agents, motions)
    lo, hi = hips.min(axis=1), hips.max(axis=1)
    close, closest = [], math.inf
    for k in range(len(agents)):
        d = _nearest_other(k, hips[k], hips, lo, hi, min_distance)
        if d is not None and d.min() < min_distance:
            close.append(k)
            closest = min(closest, float(d.min()))
    return np.array(close, dtype=np.int64), closest


#: steps drawn per primitive for a crowd's one estimate of a style's strides (a walk alone
#: estimates them from 64 of its own draws: 60 % of a crowd's synthesis time)
CROWD_STRIDE_SAMPLES = 256


def crowd_strides(library: Library, style: str, action: str = "walk") -> dict:
    """The style's stride per primitive (m, ``synthesis.style_strides``) that every walk of
    a crowd in that style is sized by: estimated once per library (cached)."""
    return library.derived(("crowd_strides", action, style), lambda: synthesis.style_strides(
        library, action, style, n=CROWD_STRIDE_SAMPLES))


def _hips_tracks(agents: Sequence[Agent], motions) -> Tuple[np.ndarray, float]:
    """((n, F, 2) every agent's hips on the ground plane over the crowd's frames (standing
    before its start and after its end), frame time)."""
    ft = motions[0].frame_time
    end = max(a.delay + g.n_frames * ft for a, g in zip(agents, motions))
    frames = int(math.ceil(end / ft))
    hips = np.empty((len(motions), frames, 2))
    for i, (a, g) in enumerate(zip(agents, motions)):
        hips[i] = _hips_of(g, a.delay, frames)
    return hips, ft


def _hips_of(g, start: float, frames: int) -> np.ndarray:
    """(frames, 2) the hips of motion g on the ground plane at the crowd's frames."""
    return _hips_at(g.positions, g.frame_time, start, frames, g.frame_time)


def _hips_at(positions: np.ndarray, frame_time: float, start: float, frames: int,
             crowd_frame_time: float) -> np.ndarray:
    """(frames, 2) hips (x, z) of positions (F, 21, 3) starting at `start` seconds,
    sampled at the crowd's frames: standing at its first frame before, its last after."""
    t = np.arange(frames) * crowd_frame_time - start
    j = np.clip(np.round(t / frame_time).astype(int), 0, positions.shape[0] - 1)
    return positions[j][:, 0, [0, 2]].astype(np.float64)


def _shortfall(d: np.ndarray, min_distance: float) -> Tuple[int, float]:
    """(frames closer than min_distance, how much closer at worst) of distances (F,)."""
    return int((d < min_distance).sum()), float(max(0.0, min_distance - d.min()))


def _clearance(k: int, h: np.ndarray, tracks: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               min_distance: float) -> Tuple[int, float]:
    """``_shortfall`` of track h (F, 2) (agent k's) against the other tracks (n, F, 2),
    whose bounding boxes are lo, hi (n, 2): only those whose boxes come near are measured."""
    d = _nearest_other(k, h, tracks, lo, hi, min_distance)
    return (0, 0.0) if d is None else _shortfall(d, min_distance)


def _nearest_other(k: int, h: np.ndarray, tracks: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   within: float) -> Optional[np.ndarray]:
    """(F,) the distance from track h (agent k's) to the nearest of the other tracks whose
    bounding boxes (lo, hi) come within `within` of its own; None where none does."""
    a, b = h.min(axis=0) - within, h.max(axis=0) + within
    near = np.flatnonzero(np.all(lo <= b, axis=1) & np.all(hi >= a, axis=1))
    near = near[near != k]
    if near.size == 0:
        return None
    return np.linalg.norm(tracks[near] - h[None], axis=2).min(axis=0)


def separate_walks(agents: Sequence[Agent], motions: List, walk, seed: int,
                   min_distance: float = MIN_DISTANCE, redraws: int = REDRAWS,
                   rounds: int = REDRAW_ROUNDS, plans: Optional[Sequence[Plan]] = None,
                   budget: Optional[int] = None) -> List:
    """`motions` with the walks of agents whose hips come closer than `min_distance` to
    another's drawn again: ``walk(k, seed)`` makes agent k's walk; of its `redraws` other
    seeds, the walk that is closer than that in the fewest frames (then by the least) is
    kept, if better than the one it had. Agents are taken worst first; `rounds` passes;
    at most `budget` walks drawn in all (default: one per agent, at least 4 x
    `redraws`).
    With `plans`, an agent whose plan itself comes that close is left as it is (no draw
    can follow a plan better than the plan)."""
    motions = list(motions)
    n = len(agents)
    hips, ft = _hips_tracks(agents, motions)
    frames = hips.shape[1]
    budget = max(n, 4 * redraws) if budget is None else int(budget)
    lo, hi = hips.min(axis=1), hips.max(axis=1)

    def clearance(k, h, tracks=hips, lo=lo, hi=hi):
        return _clearance(k, h, tracks, lo, hi, min_distance)

    tight = np.zeros(n, bool)
    if plans is not None:
        t = np.arange(frames) * ft
        planned = np.stack([np.stack([np.interp(t, p.times, p.positions[:, 0]),
                                      np.interp(t, p.times, p.positions[:, 1])], 1) for p in plans])
        plo, phi = planned.min(axis=1), planned.max(axis=1)
        tight = np.array([clearance(k, planned[k], planned, plo, phi)[0] > 0 for k in range(n)])

    for r in range(rounds):
        bad = [(clearance(k, hips[k]), k) for k in range(n) if not tight[k]]
        bad = sorted((c, k) for c, k in bad if c[0] > 0)
        if not bad or budget <= 0:
            break
        for _, k in reversed(bad):          # the worst first
            best, best_c = None, clearance(k, hips[k])
            if best_c[0] == 0:              # cleared by redrawing its neighbour
                continue
            for t in range(redraws):
                if budget <= 0:
                    break
                budget -= 1
                g = walk(k, seed + 7919 * k + 104729 * (1 + t + r * redraws))
                h = _hips_of(g, agents[k].delay, frames)
                c = clearance(k, h)
                if c < best_c:
                    best, best_c, best_h = g, c, h
                    if c[0] == 0:
                        break
            if best is not None:
                motions[k], hips[k] = best, best_h
                lo[k], hi[k] = best_h.min(axis=0), best_h.max(axis=0)
    return motions


def _walk_agent(library: Library, a: Agent, p: Plan, seed: int, action: str, ground,
                strides: Optional[dict] = None) -> "synthesis.GeneratedMotion":
    """One agent walked along its planned track, retimed to the plan."""
    path, t_at = _track_path(p)
    if len(path) < 2 or np.linalg.norm(path[-1] - path[0]) < 1e-3:
        path = np.stack([a.route[0], a.route[0] + 0.01 * (a.route[1] - a.route[0])])
        t_at = np.array([0.0, 1.0])
    marks = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    # the plan's speed at each metre of its track: where it slowed, the walk slows
    dts = np.maximum(np.diff(t_at), 1e-6)
    v_seg = np.diff(marks) / dts

    def profile(walked, marks=marks, v_seg=v_seg, vmax=p.speed):
        j = int(np.clip(np.searchsorted(marks, walked, side="right") - 1, 0, len(v_seg) - 1))
        return float(np.clip(v_seg[j], 0.3 * vmax, 1.15 * vmax))

    g = synthesis.generate_motion(library, style=a.style, seed=seed, path=path,
                                  action=action, speed=profile, ground=ground,
                                  style_changes=a.style_changes,
                                  path_lookahead=TRACK_LOOKAHEAD, arrive="stand",
                                  strides=strides)
    return retime_to_plan(g, path, marks, t_at)


#: the retiming to a plan plays the walk at most RETIME_LIMIT times faster, and at most
#: RETIME_SLOW times slower (where the plan waits for others to pass, the walk slows
#: down this far rather than walk into them)
RETIME_LIMIT = 1.3
RETIME_SLOW = 2.5
#: ... and pauses (on both feet) only where it would otherwise be this far ahead (s), now
#: or, played at its slowest, by its next double support (it cannot stop before then: a
#: fast walk, 13 % of its frames on both feet, went on 0.9 m past where its plan waited,
#: masculine in the corridor, closest hips 0.33 -> 0.43 m; neutral crossing seed 2 0.46 ->
#: 0.54 m)
PAUSE_AHEAD = 0.15


def retime_to_plan(motion, path: np.ndarray, marks: np.ndarray, t_at: np.ndarray,
                   limit: float = RETIME_LIMIT, slow: float = RETIME_SLOW):
    """The motion played so that its hips pass each point of the planned track when the
    plan does (marks: metres along `path`, t_at: the plan's time there), its playback rate
    kept within [1/slow, limit] (and pausing where both its feet are planted, if it would be
    ahead of the plan now or by its next double support); it stands
    at its last frame once done. Positions are
    interpolated between frames (planted feet stay planted). Returns a new GeneratedMotion."""

    pos = np.asarray(motion.positions)
    ft = motion.frame_time
    F = pos.shape[0]
    if F < 3 or len(marks) < 2:
        return motion
    poly = synthesis.Polyline(path)
    _, sigma = poly.distance(pos[:, 0, [0, 2]].astype(np.float64))
    sigma = np.maximum.accumulate(sigma) + np.arange(F) * 1e-9      # strictly increasing
    src_t = np.arange(F) * ft
    end_t = max(float(t_at[-1]), 0.0)
    n_out = int(math.ceil(max(end_t, src_t[-1]) * slow / ft)) + 2
    tau = np.empty(n_out)
    tau[0] = 0.0
    lo, hi = ft / slow, ft * limit
    # where both feet are planted the walk may also pause (a person waiting for another
    # to pass stands on both feet); elsewhere it only slows down
    from . import footclean
    both = footclean.planted_mask(pos, ft, motion.primitives).all(axis=1)
    # the first frame of the next double support after each frame's own (F - 1: none)
    starts = np.flatnonzero(both & ~np.concatenate([[False], both[:-1]]))
    nxt = np.searchsorted(starts, np.arange(F), side="right")
    next_both = (np.where(nxt < len(starts), starts[np.minimum(nxt, len(starts) - 1)], F - 1)
                 if len(starts) else np.full(F, F - 1))
    for k in range(1, n_out):
        if k * ft >= end_t:      # the plan has ended: what is left of the walk plays on
            tau[k] = min(tau[k - 1] + ft, src_t[-1])        # (not crept through slowly)
            continue
        want_s = np.interp(k * ft, t_at, marks)             # where the plan is now
        want_tau = np.interp(want_s, sigma, src_t)          # when the walk is there
        ahead = (tau[k - 1] + lo) - want_tau      # seconds the walk would be ahead of the plan
        j = min(int(round(tau[k - 1] / ft)), F - 1)
        if both[j] and ahead <= PAUSE_AHEAD:
            # going on, the walk cannot pause before its next double support: would it be
            # ahead by then, even played at its slowest? then it waits now
            t_next = k * ft + (src_t[next_both[j]] - tau[k - 1]) * slow
            s_next = np.interp(t_next, t_at, marks)
            ahead = src_t[next_both[j]] - np.interp(s_next, sigma, src_t)
        floor = 0.0 if (ahead > PAUSE_AHEAD and both[j]) else lo
        tau[k] = min(tau[k - 1] + min(max(want_tau - tau[k - 1], floor), hi), src_t[-1])
    # trailing frames where the walk has ended: it stands (drop all but one of them)
    done = np.flatnonzero(tau >= src_t[-1] - 1e-9)
    if done.size:
        tau = tau[:done[0] + 1]
    f = tau / ft
    i0 = np.clip(np.floor(f).astype(int), 0, F - 1)
    i1 = np.clip(i0 + 1, 0, F - 1)
    u = (f - i0)[:, None, None].astype(np.float32)
    new = (1 - u) * pos[i0] + u * pos[i1]
    frame_of = lambda src: int(np.searchsorted(f, src))
    prims = [(name, frame_of(st), max(2, frame_of(st + n - 1) - frame_of(st) + 1))
             for name, st, n in motion.primitives]
    return dataclasses.replace(motion, positions=new.astype(np.float32), primitives=prims)


def closest_approach(motions: Sequence[Tuple[np.ndarray, float, float]]) -> Tuple[float, np.ndarray]:
    """(the smallest ground distance (m) between any two agents' hips at the same time,
    the per-frame minimum (F,)) of motions given as (positions (F, 21, 3), frame_time,
    start time s); before its start an agent stands at its first frame, after its end at
    its last."""
    if len(motions) < 2:
        return float("inf"), np.zeros(0)
    ft = motions[0][1]
    end = max(start + pos.shape[0] * ft for pos, _, start in motions)
    frames = int(math.ceil(end / ft))
    hips = np.stack([_hips_at(pos, f, start, frames, ft) for pos, f, start in motions])
    best = np.full(frames, np.inf)
    for i in range(len(motions) - 1):
        d = np.linalg.norm(hips[i + 1:] - hips[i][None], axis=2).min(axis=0)
        best = np.minimum(best, d)
    return float(best.min()), best


__all__ = ["Agent", "Plan", "plan_crowd", "synthesise_crowd", "walk_crowd", "closest_approach",
           "preferred_speeds"]


def crowd_report(agents: Sequence[Agent], motions: Sequence[Tuple[np.ndarray, float, float]],
                 json_path=None, png_path=None) -> dict:
    """What the artist gets, measured on the final motions (positions (F, 21, 3) metres Y
    up, frame_time, start time s; e.g. read back from the baked armatures): the closest two
    agents' hips over time, each agent's distance from its route (mean, max) and of its stop
    from its goal, and the foot figures (``locostyle.evaluate``: the independent evaluator's
    definitions). Written as JSON and, where matplotlib is present, a PNG (the tracks from
    above, the closest distance over time)."""
    import json
    import os

    from . import evaluate

    closest, per_frame = closest_approach(motions)
    rows = []
    for a, (pos, ft, start) in zip(agents, motions):
        poly = synthesis.Polyline(a.route)
        track = np.asarray(pos)[:, 0, [0, 2]].astype(np.float64)
        d, _ = poly.distance(track)
        rows.append({"route_mean_m": float(d.mean()), "route_max_m": float(d.max()),
                     "stop_from_goal_m": float(np.linalg.norm(track[-1] - a.route[-1])),
                     "seconds": float(pos.shape[0] * ft), "start_s": float(start)})
    feet = evaluate.physical_stats([(np.asarray(p, dtype=np.float64), ft) for p, ft, _ in motions])
    report = {"agents": len(rows), "closest_m": closest,
              "frames_closer_than_0.45_m": int((per_frame < 0.45).sum()),
              "route_mean_m": float(np.mean([r["route_mean_m"] for r in rows])) if rows else 0.0,
              "route_max_m": float(max((r["route_max_m"] for r in rows), default=0.0)),
              "stop_from_goal_max_m": float(max((r["stop_from_goal_m"] for r in rows), default=0.0)),
              "feet": {k: float(v) for k, v in feet.items()}, "per_agent": rows}
    if json_path:
        tmp = f"{json_path}.tmp"
        with open(tmp, "w") as fh:
            json.dump(report, fh, indent=1)
        os.replace(tmp, json_path)
    if png_path:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            report["png"] = "matplotlib is not installed: no PNG written"
        else:
            fig, (top, near) = plt.subplots(1, 2, figsize=(11, 4.5))
            for a, (pos, _, _) in zip(agents, motions):
                top.plot(a.route[:, 0], a.route[:, 1], color="0.8", lw=1)
                top.plot(pos[:, 0, 0], pos[:, 0, 2], lw=1)
            top.set_aspect("equal")
            top.set_title("hips from above (grey: routes)")
            top.set_xlabel("x (m)")
            top.set_ylabel("z (m)")
            ft = motions[0][1] if motions else 1.0
            near.plot(np.arange(len(per_frame)) * ft, per_frame)
            near.axhline(0.45, color="r", ls="--", lw=1)
            near.set_title(f"closest two agents: {closest:.2f} m")
            near.set_xlabel("time (s)")
            near.set_ylabel("hips distance (m)")
            fig.tight_layout()
            fig.savefig(png_path, dpi=90)
            plt.close(fig)
    return report
