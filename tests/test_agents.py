"""Crowds with routes and goals: planned together with reciprocal avoidance (ORCA, in C),
then every walk synthesised along its plan; judged on the synthesised hips."""
import numpy as np
import pytest

from locostyle import agents as ag
from locostyle import synthesis
from test_synthesis import lib  # noqa: F401  (the tiny trained library fixture)


def head_on(n_per_side=4, length=10.0, width=3.6):
    out = []
    for side in (0, 1):
        for i in range(n_per_side):
            x = -width / 2 + (i + 0.5) * width / n_per_side
            a, b = (x, 0.0), (x, length)
            out.append(ag.Agent(route=np.array([a, b] if side == 0 else [b, a])))
    return out


def test_agent_validation():
    with pytest.raises(ValueError, match="path"):
        ag.Agent(route=np.array([[0.0, 0.0]]))
    with pytest.raises(ValueError, match="speed"):
        ag.Agent(route=np.array([[0, 0], [0, 5.0]]), speed=-1.0)
    with pytest.raises(ValueError, match="radius"):
        ag.Agent(route=np.array([[0, 0], [0, 5.0]]), radius=0.0)


def test_plans_keep_agents_apart_and_get_them_home():
    agents = head_on()
    free = ag.plan_crowd(agents, avoid=False)
    plans = ag.plan_crowd(agents, avoid=True)
    def closest(ps):
        T = min(len(p.times) for p in ps)
        P = np.stack([p.positions[:T] for p in ps])
        d = np.linalg.norm(P[:, None] - P[None], axis=-1)
        d[np.arange(len(ps)), np.arange(len(ps))] = np.inf
        return d.min()
    assert closest(free) < 0.1                 # straight lines: they walk into each other
    assert closest(plans) >= 2 * ag.AGENT_RADIUS - 0.02
    for a, p in zip(agents, plans):
        assert p.arrival is not None
        assert np.linalg.norm(p.positions[-1] - a.route[-1]) < 0.3


def test_synthesised_crowd_keeps_its_distance(lib):  # noqa: F811
    agents = head_on(n_per_side=3)
    plans = ag.plan_crowd(agents, lib)
    motions = ag.synthesise_crowd(lib, agents, plans)
    closest, per_frame = ag.closest_approach([(g.positions, g.frame_time, a.delay)
                                               for a, g in zip(agents, motions)])
    assert closest >= 0.45, closest
    for a, g in zip(agents, motions):
        assert np.linalg.norm(g.positions[-1, 0, [0, 2]] - a.route[-1]) < 2.0
    # unplanned, the same walkers collide
    straight = [synthesis.generate_motion(lib, seed=k, path=a.route) for k, a in enumerate(agents)]
    worst, _ = ag.closest_approach([(g.positions, g.frame_time, 0.0) for g in straight])
    assert worst < 0.3


def test_closest_approach_counts_standing_before_and_after():
    a = np.zeros((10, 21, 3), np.float32)
    b = np.zeros((10, 21, 3), np.float32)
    b[:, :, 0] = 1.0
    b[5:, 0, 0] = 0.4
    d, per = ag.closest_approach([(a, 0.1, 0.0), (b, 0.1, 0.0)])
    assert d == pytest.approx(0.4)
    d2, _ = ag.closest_approach([(a, 0.1, 0.0), (b, 0.1, 5.0)])   # b starts later, standing
    assert d2 == pytest.approx(0.4)


def test_crowd_report_measures_the_final_motions(lib, tmp_path):  # noqa: F811
    import json
    agents = [ag.Agent(route=np.array([[0.4, 0.0], [0.4, 8.0]])),
              ag.Agent(route=np.array([[-0.4, 8.0], [-0.4, 0.0]]))]
    motions = ag.synthesise_crowd(lib, agents, ag.plan_crowd(agents, lib))
    trips = [(g.positions, g.frame_time, 0.0) for g in motions]
    rep = ag.crowd_report(agents, trips, tmp_path / "r.json", tmp_path / "r.png")
    back = json.loads((tmp_path / "r.json").read_text())
    assert back["agents"] == 2 and back["closest_m"] == pytest.approx(rep["closest_m"])
    assert back["closest_m"] == pytest.approx(ag.closest_approach(trips)[0])
    assert back["route_max_m"] < 0.3 and back["stop_from_goal_max_m"] < 0.5
    assert 0.2 < back["feet"]["contact_frac"] < 0.8
    assert (tmp_path / "r.png").stat().st_size > 5000


def test_walks_closer_than_the_minimum_are_drawn_again():
    """separate_walks redraws the walk of an agent that comes too close, keeps the best
    draw, and leaves the others alone (walks made by a stand-in for the synthesis whose
    lateral offset depends on the seed)."""
    frames, ft = 120, 1 / 30
    agents = [ag.Agent(route=np.array([[0.0, 0.0], [0.0, 4.0]])),
              ag.Agent(route=np.array([[0.0, 4.0], [0.0, 0.0]]))]
    drawn = []

    def walk(k, seed):
        drawn.append((k, seed))
        z = np.linspace(0.0, 4.0, frames) if k == 0 else np.linspace(4.0, 0.0, frames)
        x = 0.0 if k == 0 else (0.2 if seed % 3 else 0.6)   # only some draws pass clear
        pos = np.zeros((frames, 21, 3), np.float32)
        pos[:, :, 0], pos[:, :, 2] = x, z[:, None]
        return synthesis.GeneratedMotion(positions=pos, frame_time=ft, primitives=[])

    first = [walk(0, 1), walk(1, 1)]
    before, _ = ag.closest_approach([(g.positions, ft, 0.0) for g in first])
    assert before == pytest.approx(0.2, abs=0.01)
    drawn.clear()
    out = ag.separate_walks(agents, first, walk, seed=1, min_distance=0.45)
    after, per_frame = ag.closest_approach([(g.positions, ft, 0.0) for g in out])
    assert after >= 0.45 and (per_frame >= 0.45).all()
    assert out[0] is first[0] or out[1] is first[1]          # one redrawn, the other kept
    assert 1 <= len(drawn) <= ag.REDRAWS
    # nothing to do: no redraws at all
    drawn.clear()
    ag.separate_walks(agents, out, walk, seed=1, min_distance=0.45)
    assert drawn == []
    # no draw clears it: the walk it had is kept (never a worse one)
    stuck = ag.separate_walks(agents, first, lambda k, seed: walk(k, 1), seed=1, min_distance=0.45)
    assert stuck[0] is first[0] and stuck[1] is first[1]


def test_a_walk_longer_than_its_plan_finishes_at_its_own_pace():
    """Past the end of its plan a walk plays out at normal speed (it crept on at 1/2.5
    speed, or stood paused for tens of seconds, before)."""
    ft = 1 / 30
    n = int(5.0 / ft) + 1
    pos = np.zeros((n, 21, 3), np.float32)
    pos[:, :, 2] = np.linspace(0.0, 5.0, n)[:, None]       # 1 m/s for 5 s
    pos[:, :, 1] = 0.9
    g = synthesis.GeneratedMotion(positions=pos, frame_time=ft, primitives=[])
    path = np.array([[0.0, 0.0], [0.0, 4.0]])
    marks, t_at = np.array([0.0, 4.0]), np.array([0.0, 4.0])  # the plan ends after 4 m, at 4 s
    out = ag.retime_to_plan(g, path, marks, t_at)
    assert out.n_frames * ft == pytest.approx(5.0, abs=0.1)
    np.testing.assert_allclose(out.positions[-1], pos[-1], atol=1e-4)
    # while the plan runs the walk keeps to it
    k = int(round(2.0 / ft))
    assert abs(out.positions[k, 0, 2] - 2.0) < 0.05


def test_a_group_trades_goals_instead_of_queueing_behind_standing_members():
    """A row of five abreast and one behind the middle of it, whose goal lies beyond
    theirs. On their own goals the one behind ends up stuck behind the row once it stands
    (ORCA plans no way round); as a group they trade goals and all arrive in good time,
    each plan naming the route it walked."""
    xs = (np.arange(5) - 2) * 0.75
    row = [ag.Agent(route=np.array([[x, 1.0], [x, 9.0]]), speed=1.2) for x in xs]
    behind = ag.Agent(route=np.array([[0.0, 0.0], [0.0, 10.0]]), speed=1.2)
    crowd = row + [behind]
    alone = ag.plan_crowd(crowd, max_time=25.0)
    assert np.linalg.norm(alone[-1].positions[-1] - behind.route[-1]) > 0.5
    for a in crowd:
        a.group = 7
    plans = ag.plan_crowd(crowd, max_time=25.0)
    for p in plans:
        assert p.arrival is not None and p.arrival < 1.4 * 10.0 / 1.2
        assert np.linalg.norm(p.positions[-1] - p.route[-1]) < 0.3
    assert plans[-1].route[-1][1] == pytest.approx(9.0)        # it took a place in the row


def test_an_agent_pushed_past_its_goal_stops_there_instead_of_looping_back():
    """A walks north to (0, 5); B crosses just beyond A's goal as A arrives. The plan lets
    A stop where B's passing pushes it away from its goal (within PASS_RADIUS) rather
    than be carried on past it and loop back: without that rule A was carried 1 m past its
    goal and came back 2.8 s later, a hook that no walk follows. (Measured with the
    forward-only discs off: they, too, keep A from being carried as far.)"""
    def plan(pass_radius):
        old = ag.PASS_RADIUS, ag.FORWARD_ONLY
        ag.PASS_RADIUS, ag.FORWARD_ONLY = pass_radius, False
        try:
            a = ag.Agent(route=np.array([[0.0, 0.0], [0.0, 5.0]]), speed=1.2)
            b = ag.Agent(route=np.array([[-6.0, 5.3], [6.0, 5.3]]), speed=1.3)
            return ag.plan_crowd([a, b])[0]
        finally:
            ag.PASS_RADIUS, ag.FORWARD_ONLY = old
    carried = plan(0.0)
    assert carried.positions[:, 1].max() > 5.5        # the old rule: carried past, back later
    p = plan(ag.PASS_RADIUS)
    assert p.positions[:, 1].max() < 5.1              # never past its goal
    assert np.linalg.norm(p.positions[-1] - [0.0, 5.0]) <= ag.PASS_RADIUS
    assert p.arrival is not None and p.arrival < carried.arrival - 2.0


def test_a_planned_track_is_walked_without_its_hooks(lib):  # noqa: F811
    """A planned track that overshoots its end by 0.8 m and comes back (a disc carried
    past its goal) becomes a path without turns sharper than TRACK_MAX_TURN, ending where
    the plan ends; the walk along it stops within 0.3 m of that end (with the hook in the
    path the walk's end looked short of it, and walks overshot their goals by 1-1.5 m)."""
    t = np.arange(0.0, 8.01, 0.1)
    z = np.concatenate([np.linspace(0.0, 6.8, 60), np.linspace(6.8, 6.0, len(t) - 60)])
    x = np.where(t > 6.0, 0.1 * (t - 6.0) / 2.0, 0.0)
    plan = ag.Plan(times=t, positions=np.stack([x, z], 1), arrival=8.0, speed=1.2)
    path, t_at = ag._track_path(plan)
    seg = np.diff(path, axis=0)
    head = np.arctan2(seg[:, 0], seg[:, 1])
    turns = np.abs((np.diff(head) + np.pi) % (2 * np.pi) - np.pi)
    assert turns.max() <= ag.TRACK_MAX_TURN
    assert np.allclose(path[-1], plan.positions[-1]) and np.all(np.diff(t_at) > 0)
    assert path[:, 1].max() < 6.3                      # the hook is gone
    agent = ag.Agent(route=np.array([[0.0, 0.0], [0.1, 6.0]]))
    g = ag.synthesise_crowd(lib, [agent], [plan])[0]
    assert np.linalg.norm(g.positions[-1, 0, [0, 2]] - plan.positions[-1]) < 0.3
    assert g.positions[:, 0, 2].max() < 6.3


def test_a_walk_waits_before_a_planned_sidestep_not_after_it():
    """A disc that stepped 0.6 m aside (for another to pass) and came back: the hook is cut
    (turn of 143 degrees), and the walk is to be at the cut's start only in time to walk
    the cut (0.4 m at 1 m/s) when the plan comes back: it waits before the cut, where the
    plan was out of the other's way, not after it."""
    path = np.array([[0, 0], [0, 1], [0.6, 1.2], [0, 1.4], [0, 2.4]], dtype=float)
    t = np.array([0.0, 1.0, 3.0, 5.0, 6.0])
    p, tt = ag._unhook(path, t)
    assert p.tolist() == [[0, 0], [0, 1], [0, 1.4], [0, 2.4]] and tt.tolist() == [0, 1, 5, 6]
    p, tt = ag._unhook(path, t, speed=1.0)
    assert p.tolist() == [[0, 0], [0, 1], [0, 1.4], [0, 2.4]]
    np.testing.assert_allclose(tt, [0, 4.6, 5, 6])


def test_a_crowd_sizes_its_walks_from_one_stride_estimate_per_style(lib):  # noqa: F811
    """Every walk of a crowd in one style is sized by the same stride estimate
    (crowd_strides, cached on the library); and a path of L metres takes L / stride steps
    on a graph of steady steps only (the shared libraries' graphs have no begin or end
    nodes: counting two steps for them made every path walk 1.2 m too long, drawn again
    by the length fix)."""
    from types import SimpleNamespace

    from locostyle.graph import MotionGraph

    s1 = ag.crowd_strides(lib, "neutral")
    assert ag.crowd_strides(lib, "neutral") is s1
    assert set(s1) == set(lib.primitive_names("walk")) and all(v > 0.1 for v in s1.values())
    steady = MotionGraph("walk", ["L", "R"], {("L", "R"): 5, ("R", "L"): 5}, {}, {})
    fake = SimpleNamespace(graph=lambda action: steady)
    for length in (6.0, 9.0, 12.0):
        n = synthesis.steps_for_path(fake, "walk", length, strides={"L": 0.6, "R": 0.6})
        assert abs(n - length / 0.6) <= 1, (length, n)
    with_ends = MotionGraph("walk", ["B", "L", "R", "E"],
                            {("B", "R"): 5, ("R", "L"): 5, ("L", "R"): 5, ("L", "E"): 5},
                            {"B": 5}, {"E": 5})
    fake = SimpleNamespace(graph=lambda action: with_ends)
    n = synthesis.steps_for_path(fake, "walk", 9.0, strides={"B": 0.3, "E": 0.3, "L": 0.6, "R": 0.6})
    assert abs(n - (2 + 8.4 / 0.6)) <= 1     # a begin and an end step, the rest steady


def test_a_slow_crowd_looks_further_ahead(monkeypatch):
    """Avoidance looks TIME_HORIZON seconds ahead, or as long as the crowd's median
    preferred speed takes to walk AVOID_DISTANCE where that is longer (slow walkers that
    looked 2 s ahead saw each other too late and jammed)."""
    from locostyle import avoidance
    seen = []
    real = avoidance.orca_velocities

    def spy(*args, **kw):
        seen.append(kw["time_horizon"])
        return real(*args, **kw)
    monkeypatch.setattr(avoidance, "orca_velocities", spy)
    for speed, want in ((0.7, ag.AVOID_DISTANCE / 0.7), (1.3, ag.TIME_HORIZON)):
        seen.clear()
        crowd = [ag.Agent(route=np.array([[0.0, 0.0], [0.0, 4.0]]), speed=speed),
                 ag.Agent(route=np.array([[0.3, 4.0], [0.3, 0.0]]), speed=speed)]
        ag.plan_crowd(crowd)
        assert seen and np.allclose(seen, want)


def test_a_walk_stops_before_where_its_plan_waits(lib):  # noqa: F811
    """The plan walks 3 m, waits 5 s (creeping to its next point), walks on: the retimed
    walk pauses at a double support in time, however far its next one is: not more than
    0.2 m ahead of the plan over the first 3.5 s of the wait (0.06-0.15 m over seeds 3-5;
    pausing only once ahead, 0.31-0.61 m), and it does walk on to the end."""
    g = synthesis.generate_motion(lib, steps=12, seed=3)
    hips = g.positions[:, 0, [0, 2]].astype(np.float64)
    path = hips[::5]
    marks = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    speed = marks[-1] / (g.n_frames * g.frame_time)
    wait_at = min(3.0, 0.5 * marks[-1])
    t_at = marks / speed + 5.0 * (marks > wait_at)
    r = ag.retime_to_plan(g, path, marks, t_at)
    poly = synthesis.Polyline(path)
    _, s = poly.distance(r.positions[:, 0, [0, 2]].astype(np.float64))
    t = np.arange(r.positions.shape[0]) * r.frame_time
    waiting = (t > wait_at / speed) & (t < wait_at / speed + 3.5)   # (it may set off early)
    ahead = s - np.interp(t, t_at, marks)
    assert waiting.any() and ahead[waiting].max() < 0.2
    assert s[-1] > marks[-1] - 0.3


def test_a_disc_edging_sideways_stands_instead():
    """Slower than SIDESTEP_SPEED and more than SIDESTEP_ANGLE off its preferred way: the
    disc stands (a walk cannot step aside and back); forwards, or fast, it moves."""
    pref = np.array([[1.0, 0.0]] * 5)
    vel = np.array([[0.0, 0.2],      # sideways, slow: stands
                    [0.05, 0.2],     # 76 degrees off, slow: stands
                    [0.15, 0.15],    # 45 degrees off: moves
                    [0.0, 0.5],      # sideways but brisk: moves (a curve a walk can take)
                    [0.0, 0.0]])     # already still
    assert ag._edging(vel, pref).tolist() == [True, True, False, False, False]
    assert not ag._edging(vel, np.zeros((5, 2))).any()    # no preferred way: nothing to edge from


def crossing(n_per_stream=10, length=16.0, seed=0, speed=0.75):
    """Four streams at right angles, two lanes each on the right of their way (as
    bench/crowd.py's crossing scene)."""
    import math
    rng = np.random.default_rng(seed)
    out, half, rows = [], length / 2, (n_per_stream + 1) // 2
    for d in range(4):
        fwd = np.array([math.sin(d * math.pi / 2), math.cos(d * math.pi / 2)])
        side = np.array([fwd[1], -fwd[0]])
        for i in range(n_per_stream):
            lane, row = 0.8 + (i % 2) * 1.0 + rng.uniform(-0.1, 0.1), i // 2
            out.append(ag.Agent(route=np.array([-fwd * (half + row) + side * lane,
                                                fwd * (half + rows - 1 - row) + side * lane]),
                                group=d, speed=speed))
    return out


def test_planned_discs_never_walk_back_along_their_routes(monkeypatch):
    """With FORWARD_TANGENT a disc keeps v . (route tangent) >= 0 as well as v . pref >= 0
    while it heads on along its route: in a slow 4 x 10 crossing no planned step goes back
    along the route by more than the contact pass's few mm; without it one does (15 mm in
    a step of 0.1 s)."""
    def worst_step_back():
        plans = ag.plan_crowd(crossing())
        worst = 0.0
        for p in plans:
            r = p.route
            way = (r[-1] - r[0]) / np.linalg.norm(r[-1] - r[0])
            step = np.diff(p.positions, axis=0) @ way
            far = np.linalg.norm(p.positions[1:] - r[-1], axis=1) > 1.5
            worst = min(worst, float(step[far].min()))
            assert p.arrival is not None
        return worst
    assert worst_step_back() > -0.005
    monkeypatch.setattr(ag, "FORWARD_TANGENT", False)
    assert worst_step_back() < -0.01


def test_route_tangent_follows_the_agent():
    r = ag._Route(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]]))
    r.aim(np.array([1.0, 0.3]), 1.0)
    np.testing.assert_allclose(r.tangent(), [1, 0], atol=1e-9)
    r.aim(np.array([4.2, 2.0]), 1.0)
    np.testing.assert_allclose(r.tangent(), [0, 1], atol=1e-9)
    r.aim(np.array([4.0, 4.0]), 1.0)
    assert r.tangent().tolist() == [0.0, 0.0]


def test_walks_still_too_close_are_planned_again_with_larger_discs(lib, monkeypatch):  # noqa: F811
    """walk_crowd: with a minimum distance no walk can keep (1.5 m), it plans again with
    the discs of the agents concerned REPLAN_GROWTH larger, up to `replans` times, walks
    again only agents whose plans changed, and returns the round whose closest pair kept
    the most distance; without re-plans it plans once."""
    agents = head_on(n_per_side=2)
    radii, walked = [], []
    real_plan, real_walk = ag.plan_crowd, ag._walk_agent

    def plan_spy(crowd, *a, **kw):
        radii.append([c.radius for c in crowd])
        return real_plan(crowd, *a, **kw)

    def walk_spy(library, agent, *a, **kw):
        walked.append(agent)
        return real_walk(library, agent, *a, **kw)
    monkeypatch.setattr(ag, "plan_crowd", plan_spy)
    monkeypatch.setattr(ag, "_walk_agent", walk_spy)
    stats = {}
    plans, motions = ag.walk_crowd(lib, agents, min_distance=1.5, replans=2, stats=stats)
    assert stats["replans"] == 2 and len(radii) == 3
    assert radii[0] == [ag.AGENT_RADIUS] * 4
    assert all(r > ag.AGENT_RADIUS for r in radii[1])          # all four came within 1.5 m
    assert np.allclose(radii[2], ag.AGENT_RADIUS + 2 * ag.REPLAN_GROWTH)
    assert len(motions) == 4 and all(g.n_frames > 0 for g in motions)
    assert stats["plan_s"] > 0 and stats["synthesis_s"] > 0
    radii.clear()
    ag.walk_crowd(lib, agents, min_distance=1.5, replans=0)
    assert len(radii) == 1
    # 5 m apart, too close for 5.5 m, but out of each other's sight: larger discs change
    # no plan, so the second round walks nobody again (and the plans are that close
    # themselves, so no walk is drawn again either)
    apart = [ag.Agent(route=np.array([[0.0, 0.0], [0.0, 4.0]])),
             ag.Agent(route=np.array([[5.0, 0.0], [5.0, 4.0]]))]
    walked.clear()
    radii.clear()
    ag.walk_crowd(lib, apart, min_distance=5.5, replans=1)
    assert len(radii) == 2 and len(walked) == 2


def test_a_plan_that_ends_sooner_but_agrees_is_the_same_plan():
    """walk_crowd keeps the walk of an agent whose re-plan agrees with its plan: a plan
    that ends sooner stands at its last point; a move of more than SAME_PLAN does not."""
    walk = np.stack([np.linspace(0, 3, 31), np.zeros(31)], axis=1)
    a = ag.Plan(times=np.arange(31) * 0.1, positions=walk, arrival=2.0)
    longer = np.concatenate([walk, np.repeat(walk[-1:], 10, axis=0)])
    b = ag.Plan(times=np.arange(41) * 0.1, positions=longer, arrival=2.0)
    assert ag._same_plan(a, b) and ag._same_plan(b, a)
    moved = longer.copy()
    moved[35, 1] += 0.01
    assert not ag._same_plan(a, ag.Plan(times=b.times, positions=moved, arrival=2.0))
    nudged = walk.copy()
    nudged[10, 0] += 0.5 * ag.SAME_PLAN
    assert ag._same_plan(a, ag.Plan(times=a.times, positions=nudged, arrival=2.0))
    assert not ag._same_plan(a, ag.Plan(times=a.times, positions=walk, arrival=2.1))
