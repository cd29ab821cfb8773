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
