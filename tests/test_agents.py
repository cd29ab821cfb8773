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
