"""The motion graph: construction from primitive sequences, walks, serialisation."""
import json

import numpy as np
import pytest

from locostyle.graph import MotionGraph

SEQS = [
    ["walk_beginLeftStance", "walk_rightStance", "walk_leftStance", "walk_rightStance",
     "walk_endLeftStance"],
    ["walk_beginRightStance", "walk_leftStance", "walk_rightStance", "walk_endLeftStance"],
    ["walk_beginLeftStance", "walk_rightStance", "walk_endLeftStance"],
    ["walk_beginRightStance", "walk_leftStance", "walk_endRightStance"],
]


def graph():
    return MotionGraph.from_sequences("walk", SEQS)


def test_counts_and_probabilities():
    g = graph()
    assert g.begin == {"walk_beginLeftStance": 2, "walk_beginRightStance": 2}
    assert g.edges[("walk_beginLeftStance", "walk_rightStance")] == 2
    p = g.successors("walk_rightStance")
    assert set(p) == {"walk_leftStance", "walk_endLeftStance"}
    assert abs(sum(p.values()) - 1) < 1e-12
    assert p["walk_leftStance"] == pytest.approx(1 / 4)


@pytest.mark.parametrize("steps", [3, 4, 5, 10, 21])
def test_walks_are_valid_paths_of_exact_length(steps):
    g = graph()
    rng = np.random.default_rng(steps)
    for _ in range(20):
        w = g.walk(steps, rng)
        assert len(w) == steps
        assert w[0] in g.begin and w[-1] in g.end
        for a, b in zip(w[:-1], w[1:]):
            assert (a, b) in g.edges
        # feet alternate: no two left (or right) stances in a row
        sides = ["L" if "left" in n.lower() else "R" for n in w]
        assert all(a != b for a, b in zip(sides[:-1], sides[1:]))


def test_impossible_length_is_a_clear_error():
    g = graph()
    with pytest.raises(ValueError, match="no walk of exactly 1"):
        g.walk(1, np.random.default_rng(0))
    with pytest.raises(ValueError, match="positive integer"):
        g.walk(0)


def test_round_trip_through_json():
    g = graph()
    h = MotionGraph.from_dict(json.loads(json.dumps(g.to_dict())))
    assert h.edges == g.edges and h.begin == g.begin and h.end == g.end and h.nodes == g.nodes
    assert h.walk(6, np.random.default_rng(1)) == g.walk(6, np.random.default_rng(1))
    with pytest.raises(ValueError, match="malformed"):
        MotionGraph.from_dict({"action": "walk"})


def test_walks_follow_the_observed_frequencies():
    g = graph()
    rng = np.random.default_rng(0)
    firsts = [g.walk(5, rng)[0] for _ in range(400)]
    share = firsts.count("walk_beginLeftStance") / len(firsts)
    assert 0.3 < share < 0.7


def test_graph_without_standing_primitives_still_walks():
    g = MotionGraph.from_sequences("walk", [["walk_leftStance", "walk_rightStance",
                                             "walk_leftStance"]])
    assert not g.stands
    w = g.walk(5, np.random.default_rng(0))
    assert len(w) == 5 and all((a, b) in g.edges for a, b in zip(w[:-1], w[1:]))
    assert graph().stands


def test_nearest_feasible_length():
    g = MotionGraph.from_sequences("walk", [["walk_beginLeftStance", "walk_rightStance",
                                             "walk_leftStance", "walk_rightStance",
                                             "walk_endLeftStance"]])
    assert g.possible_lengths(9) == [3, 5, 7, 9]
    with pytest.raises(ValueError, match="no walk of exactly 6"):
        g.walk(6, np.random.default_rng(0))
    assert len(g.walk(6, np.random.default_rng(0), exact=False)) == 7
    assert len(g.walk(5, np.random.default_rng(0), exact=False)) == 5


@pytest.mark.parametrize("change", [-2, -1, 1, 2, 5])
def test_resized_keeps_the_start_and_ends_standing(change):
    g = graph()
    w = g.walk(8, np.random.default_rng(1))
    r = g.resized(w, len(w) + change)
    assert r is not None and len(r) == len(w) + change
    keep = min(len(w) - 2, len(r) - 1)
    assert r[:keep] == w[:keep]
    assert r[-1] in g.end
    for a, b in zip(r[:-1], r[1:]):
        assert (a, b) in g.edges
    assert g.resized(w[:2], 1) is None          # nothing left to keep
