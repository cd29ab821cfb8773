"""Path following by steering: only the root's turning rate changes, and the walk follows
the path (synthetic features, where every number is known)."""
import math

import numpy as np
import pytest

from locostyle import features, pathfollow, synthesis

FT = 1.0 / 30.0


def straight_walk(seconds=12.0, speed=1.3, sideways=0.0, sway=0.03):
    """Features of a walk straight ahead at `speed` m/s (plus a `sideways` crab component and
    a left-right sway of the root velocity, as real steps have); poses held still."""
    n = int(seconds / FT)
    f = np.zeros((n, 66), np.float32)
    t = np.arange(n) * FT
    f[:, :63] = np.tile(np.linspace(-0.3, 0.3, 63, dtype=np.float32), (n, 1))
    f[:, [0, 2]] = 0.0                                          # the hips over the root
    f[:, 63] = sideways + sway * np.sin(2 * math.pi * t / 1.1)   # one gait cycle 1.1 s
    f[:, 64] = speed
    return f


def polyline(points):
    return synthesis.Polyline(synthesis.path_polyline(np.asarray(points, float)))


def world_track(f, heading, start=(0.0, 0.0)):
    pos = features.features_to_positions(f, FT, start_position=start, start_heading=heading)
    return pos[:, 0, [0, 2]].astype(np.float64)


@pytest.mark.parametrize("points,mean_off,max_off", [
    ([(0, 0), (0, 4), (1, 7.5), (0, 11), (0, 15.6)], 0.05, 0.2),     # S-bend
    ([(0, 0), (0, 7), (8.6, 7)], 0.12, 0.5),                         # 90 degrees: cut round
])
def test_steered_walk_follows_the_path(points, mean_off, max_off):
    f = straight_walk()
    poly = polyline(points)
    g, h0 = pathfollow.follow_path(f, FT, poly, poly.point(0.0)[1])
    d, s = poly.distance(world_track(g, h0, poly.p[0]))
    assert d.mean() < mean_off and d.max() < max_off, (d.mean(), d.max())
    assert s[-1] > poly.length - 0.3
    # unsteered, the same walk leaves the path
    d0, _ = poly.distance(world_track(f, poly.point(0.0)[1], poly.p[0]))
    assert d0.max() > 0.8
    # only the turning channel changed; the turning it adds is smooth and bounded
    np.testing.assert_array_equal(g[:, :65], f[:, :65])
    assert np.abs(g[:, 65]).max() <= pathfollow.MAX_TURN_RATE + 1e-4
    assert np.abs(np.diff(g[:, 65])).max() / FT < math.radians(600)   # a brisk human turn


def test_steering_follows_the_direction_of_travel_not_the_facing():
    """A walker that drifts sideways as it walks (a crab component) is steered by where it
    goes, so it stays on the path (facing slightly off it, as it does on a straight line)."""
    f = straight_walk(sideways=0.12)
    poly = polyline([(0, 0), (0, 15)])
    g, h0 = pathfollow.follow_path(f, FT, poly, 0.0)
    d, _ = poly.distance(world_track(g, h0))
    assert d.mean() < 0.05
    d0, _ = poly.distance(world_track(f, 0.0))
    assert d0[-1] > 1.0


def test_travel_distance():
    assert pathfollow.travel_distance(straight_walk(seconds=10.0, speed=1.2), FT) == \
        pytest.approx(1.2 * (10.0 - 2 * FT), rel=0.01)
    assert pathfollow.travel_distance(np.zeros((1, 66), np.float32), FT) == 0.0


def _self_crossings(p):
    """Pairs of non-adjacent segments of polyline p that cross (orientation test)."""
    def side(a, b, c):
        return np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    return [(i, j) for i in range(len(p) - 1) for j in range(i + 2, len(p) - 1)
            if side(p[i], p[i + 1], p[j]) * side(p[i], p[i + 1], p[j + 1]) < 0
            and side(p[j], p[j + 1], p[i]) * side(p[j], p[j + 1], p[i + 1]) < 0]


def test_small_loops_are_cut_from_a_lane_and_big_crossings_kept():
    """A lane 1.4 m inside an S whose bends have a 1.24 m radius loops back on itself
    (the planner then never got its agent past it); remove_small_loops cuts the loops,
    keeps the rest of the lane, and leaves a figure of eight (a crossing 12 m of path
    apart) as it is."""
    from locostyle import synthesis
    z = np.linspace(0.0, 7.0, 80)
    ramp = np.clip(z / 3.0, 0.0, 1.0)
    path = np.stack([np.sin(2 * np.pi * z / 7.0) * ramp * ramp * (3 - 2 * ramp), z], 1)
    d = np.gradient(path, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    lane = path + 1.4 * np.stack([d[:, 1], -d[:, 0]], 1)
    assert _self_crossings(lane)
    cut = synthesis.remove_small_loops(lane, 8 * 1.4)
    assert not _self_crossings(cut)
    np.testing.assert_allclose(cut[0], lane[0])
    np.testing.assert_allclose(cut[-1], lane[-1])
    assert len(cut) < len(lane)
    t = np.linspace(-0.5, 2 * np.pi - 0.5, 121)
    eight = np.stack([2 * np.sin(t), np.sin(2 * t)], 1)      # crosses itself at the origin
    assert _self_crossings(eight)
    np.testing.assert_allclose(synthesis.remove_small_loops(eight, 3.0), eight)
