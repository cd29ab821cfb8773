"""ORCA reciprocal collision avoidance (locostyle.avoidance over native/src/crowd_orca.c):
hand-computed cases, grid against all pairs, bad input, crowds crossing in simulation."""
import threading

import numpy as np
import pytest

from locostyle import avoidance as av

PLAIN = dict(dense_pass=False, contact_iterations=0)


def test_lone_agent_keeps_its_preferred_velocity_or_is_clipped_to_max_speed():
    out = av.orca_velocities([[1, 2]], [[0, 0]], [[0.8, 0.6]], 0.25, 1.3)
    assert out.dtype == np.float32 and out.shape == (1, 2)
    assert out.tolist() == [[np.float32(0.8), np.float32(0.6)]]
    out = av.orca_velocities([[1, 2]], [[0, 0]], [[3, 4]], 0.25, 1.3)  # 5 m/s -> 1.3 along (0.6, 0.8)
    np.testing.assert_allclose(out, [[0.78, 1.04]], atol=1e-6)


def test_head_on_pair_deviates_to_opposite_sides_by_the_hand_computed_amount():
    # relative position (4, 0), relative velocity (2, 0), horizon 4 s: w = (1, 0), right leg
    # d = (-leg/4, 1/8) with leg = sqrt(15.75); u = (leg^2/8 - 2, -leg/16); half each
    pos, vel = [[-2, 0], [2, 0]], [[1, 0], [-1, 0]]
    out = av.orca_velocities(pos, vel, vel, 0.25, 1.3, time_horizon=4.0, **PLAIN)
    np.testing.assert_allclose(out[0], [1 - 1 / 64, -np.sqrt(15.75) / 32], atol=1e-6)
    assert np.array_equal(out[1], -out[0])
    # the default passes change nothing here; a 1 s horizon sees no conflict (collision in 1.75 s)
    assert np.array_equal(av.orca_velocities(pos, vel, vel, 0.25, 1.3, time_horizon=4.0), out)
    assert np.array_equal(av.orca_velocities(pos, vel, vel, 0.25, 1.3, time_horizon=1.0), vel)
    # a neighbour beyond neighbor_dist is not seen at all
    far = av.orca_velocities([[0, 0], [6, 0]], vel, vel, 0.25, 1.3, neighbor_dist=5.0)
    assert np.array_equal(far, np.asarray(vel, np.float32))


def test_static_agent_leaves_the_whole_avoidance_to_the_walker():
    # relative position (3, 0), relative velocity (1, 0), horizon 4 s: leg = sqrt(8.75),
    # u = (8.75/9 - 1, -leg/18), all of it for the walker
    pos, vel = [[-3, 0], [0, 0]], [[1, 0], [0, 0]]
    full = [8.75 / 9, -np.sqrt(8.75) / 18]
    out = av.orca_velocities(pos, vel, vel, 0.25, [1.3, 0.0], time_horizon=4.0, **PLAIN)
    np.testing.assert_allclose(out[0], full, atol=1e-6)
    assert out[1].tolist() == [0.0, 0.0]
    half = av.orca_velocities(pos, vel, vel, 0.25, 1.3, time_horizon=4.0, **PLAIN)  # it can move
    np.testing.assert_allclose(half[0], [1 + 0.5 * (full[0] - 1), 0.5 * full[1]], atol=1e-6)
    resp0 = av.orca_velocities(pos, vel, [[1, 0], [0.3, 0]], 0.25, 1.3, time_horizon=4.0,
                               responsibility=[1, 0], **PLAIN)
    np.testing.assert_allclose(resp0[0], full, atol=1e-6)
    assert resp0[1].tolist() == [np.float32(0.3), 0.0]  # weight 0: keeps its own way
    w31 = av.orca_velocities(pos, vel, vel, 0.25, 1.3, time_horizon=4.0, responsibility=[3, 1], **PLAIN)
    np.testing.assert_allclose(w31[0, 1], 0.75 * full[1], atol=1e-6)


def test_overlapping_agents_are_pushed_apart():
    # relative position (0.3, 0) < 0.5, standing, dt 0.1: u = (0.5/0.1 - 3)(-1, 0), half each
    pos, zero = [[0, 0], [0.3, 0]], np.zeros((2, 2))
    np.testing.assert_allclose(av.orca_velocities(pos, zero, zero, 0.25, 1.3, **PLAIN),
                               [[-1, 0], [1, 0]], atol=1e-6)
    # max speed 0.5: infeasible, linearProgram3's least violation is 0.5 m/s apart
    np.testing.assert_allclose(av.orca_velocities(pos, zero, zero, 0.25, 0.5, **PLAIN),
                               [[-0.5, 0], [0.5, 0]], atol=1e-6)
    # the same point: apart along x, (R / dt) / 2 each
    np.testing.assert_allclose(av.orca_velocities([[1, 1], [1, 1]], zero, zero, 0.25, 5.0, **PLAIN),
                               [[2.5, 0], [-2.5, 0]], atol=1e-6)
    # a walker pressing into a standing agent it overlaps: the contact pass leaves no overlap
    pos3, vel3 = np.array([[0, 0], [0.45, 0]]), np.array([[1.3, 0], [0, 0]])
    out = av.orca_velocities(pos3, vel3, vel3, 0.25, [1.3, 0.0])
    assert np.linalg.norm((pos3[1] + out[1] * 0.1) - (pos3[0] + out[0] * 0.1)) >= 0.5 - 1e-6


def test_grid_gives_exactly_the_all_pairs_result():
    rng = np.random.default_rng(7)
    for extent in (12.0, 40.0, 2e6):
        n = 200
        pos = rng.uniform(0, extent, (n, 2))
        if extent > 1e5:  # a dense cluster far from the rest
            pos[: n // 2] = [1e6, -1e6] + rng.uniform(0, 8, (n // 2, 2))
        vel, pref = rng.uniform(-1.5, 1.5, (n, 2)), rng.uniform(-1.5, 1.5, (n, 2))
        rad = rng.uniform(0.2, 0.35, n)
        vmax = np.where(rng.uniform(size=n) < 0.1, 0.0, rng.uniform(0.5, 2.0, n))
        resp = np.where(rng.uniform(size=n) < 0.1, 0.0, rng.uniform(0.5, 1.5, n))
        for nd, k in ((1.2, 500), (3.0, 8)):
            kw = dict(neighbor_dist=nd, max_neighbors=k, responsibility=resp)
            grid = av.orca_velocities(pos, vel, pref, rad, vmax, **kw)
            ref = av.orca_velocities(pos, vel, pref, rad, vmax, search="all_pairs", **kw)
            assert np.array_equal(grid, ref)
            assert np.all(np.linalg.norm(grid, axis=1) <= vmax * (1 + 1e-5) + 1e-6)
            clipped = pref * np.minimum(1, vmax / np.linalg.norm(pref, axis=1))[:, None]
            moved = np.any(np.abs(grid - clipped) > 1e-4, axis=1).sum()
            assert moved > (10 if extent == 40.0 else 50)  # avoidance did happen


def test_head_on_walk_keeps_the_discs_apart_symmetrically():
    for kw in (PLAIN, {}):
        track = av.simulate([[-4, 0], [4, 0]], [[4, 0], [-4, 0]], 0.25, 1.3, 150, **kw)
        d = av.min_distance(track)
        assert 0.5 - 1e-4 <= d < 0.55
        assert np.array_equal(track[:, 1], -track[:, 0])  # mirror images all the way
        assert np.abs(track[:, 0, 1]).max() > 0.2  # they stepped aside
        np.testing.assert_allclose(track[-1], [[4, 0], [-4, 0]], atol=1e-3)


def test_forward_only_stops_where_plain_orca_backs_away():
    # heading +x, a non-avoiding agent coming head-on, static discs either side: plain
    # ORCA backs away; forward_only keeps v . pref >= 0 exactly and stops instead
    pos = [[0, 0], [0.8, 0], [0, 0.6], [0, -0.6]]
    vel = [[1, 0], [-1.2, 0], [0, 0], [0, 0]]
    args = (pos, vel, vel, 0.25, [1.3, 1.3, 0, 0])
    kw = dict(responsibility=[1, 0, 1, 1], time_horizon=2.0, **PLAIN)
    assert av.orca_velocities(*args, **kw)[0, 0] < -0.1
    out = av.orca_velocities(*args, forward_only=True, **kw)
    assert -1e-6 <= out[0, 0] < 0.2
    assert out[1].tolist() == [np.float32(-1.2), 0.0]


def test_forward_keeps_a_second_direction():
    # alone, wanting (-1, -0.2) but keeping forward (0, 1) as well as the preferred
    # direction: the nearest velocity with v_z >= 0 is (-1, 0); a zero row keeps only the
    # preferred velocity's direction
    pref = [[-1, -0.2], [-1, -0.2]]
    kw = dict(time_horizon=2.0, forward_only=True, **PLAIN)
    out = av.orca_velocities([[0, 0], [10, 10]], np.zeros((2, 2)), pref, 0.25, 1.3,
                             forward=[[0, 1], [0, 0]], **kw)
    np.testing.assert_allclose(out, [[-1, 0], [-1, -0.2]], atol=1e-6)
    with pytest.raises(ValueError, match="agent 1: forward direction 0 z is nan"):
        av.orca_velocities([[0, 0], [10, 10]], np.zeros((2, 2)), pref, 0.25, 1.3,
                           forward=[[0, 1], [0, np.nan]], **kw)
    with pytest.raises(ValueError, match="forward"):
        av.orca_velocities([[0, 0]], [[0, 0]], [[1, 0]], 0.25, 1.3, forward=[[0, 1], [0, 1]], **kw)
    # two directions each: v_z >= 0 and v_x <= 0 as well as v . pref >= 0
    out = av.orca_velocities([[0, 0]], [[0, 0]], [[1, -1]], 0.25, 1.3,
                             forward=[[[0, 1], [-1, 0]]], **kw)
    np.testing.assert_allclose(out, [[0, 0]], atol=1e-6)
    with pytest.raises(ValueError, match="K <= 4"):
        av.orca_velocities([[0, 0]], [[0, 0]], [[1, 0]], 0.25, 1.3, forward=np.zeros((1, 5, 2)), **kw)


def test_walker_goes_around_a_static_agent():
    start, goal = [[-3, 0], [0, 0.01]], [[3, 0], [0, 0.01]]
    track = av.simulate(start, goal, 0.25, 1.3, 100, max_speed=[1.3, 0.0])
    assert av.min_distance(track) >= 0.5 - 1e-4
    assert np.abs(track[:, 0, 1]).max() > 0.4
    np.testing.assert_allclose(track[-1, 0], [3, 0], atol=1e-3)
    assert np.all(track[:, 1] == np.float32([0, 0.01]))
    # exactly on its line ORCA stalls in front of it (perfect symmetry, as RVO2)...
    stall = av.simulate([[-3, 0], [0, 0]], [[3, 0], [0, 0]], 0.25, 1.3, 100, max_speed=[1.3, 0.0])
    assert -0.55 < stall[-1, 0, 0] < -0.5 and stall[-1, 0, 1] == 0
    # ...and 1 mm/s of random offset in the preferred velocity frees it
    free = av.simulate([[-3, 0], [0, 0]], [[3, 0], [0, 0]], 0.25, 1.3, 100, max_speed=[1.3, 0.0],
                       perturb=1e-3, seed=1)
    assert av.min_distance(free) >= 0.5 - 1e-4
    np.testing.assert_allclose(free[-1, 0], [3, 0], atol=0.01)


def corridor(jitter, rng):
    """2 x 25 agents head-on in a 6 m corridor walled by static discs (z = +-3.25)."""
    block = np.array([(-9.0 + r, -2.4 + 1.2 * c) for r in range(5) for c in range(5)])
    start = np.concatenate([block, block * [-1, 1]]) + rng.uniform(-jitter, jitter, (50, 2))
    goal = np.concatenate([block + [14, 0], (block + [14, 0]) * [-1, 1]])
    xs = np.arange(61) * 0.4 - 12
    walls = np.concatenate([np.stack([xs, np.full(61, z)], 1) for z in (3.25, -3.25)])
    return np.concatenate([start, walls]), np.concatenate([goal, walls])


def crossing(jitter, rng):
    """4 x 10 agents from the four sides crossing at a right angle (2 rows x 5 at 1 m)."""
    block = np.array([(-8.0 - r, c - 2.0) for r in range(2) for c in range(5)])
    starts, goals = [], []
    for k in range(4):
        a = k * np.pi / 2
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        starts.append(block @ rot.T)
        goals.append((block + [16, 0]) @ rot.T)
    return np.concatenate(starts) + rng.uniform(-jitter, jitter, (40, 2)), np.concatenate(goals)


def crowd_figures(start, goal, n_walk, steps=500, **kw):
    vmax = np.where(np.arange(len(start)) < n_walk, 1.3, 0.0)
    track = av.simulate(start, goal, 0.25, 1.3, steps, max_speed=vmax, perturb=1e-3, seed=3, **kw)
    walk = track[:, :n_walk]
    err = np.linalg.norm(walk - goal[None, :n_walk], axis=2)
    arrived = err < 0.05
    t_arrive = np.where(arrived.any(0), arrived.argmax(0), 10**9) * av.DT
    free = np.linalg.norm(goal[:n_walk] - start[:n_walk], axis=1) / 1.3
    return (av.min_distance(track, movers=vmax > 0), err[-1].max(), (t_arrive / free).max(),
            np.abs(walk[..., 1]).max())


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_corridor_crowd_never_closer_than_045_and_everyone_arrives(jitter):
    start, goal = corridor(jitter, np.random.default_rng(11))
    dmin, err, late, zmax = crowd_figures(start, goal, 50)
    print(f"corridor 2 x 25, jitter {jitter}: min distance {dmin:.3f} m, arrival <= {late:.2f} x free time")
    assert dmin >= 0.45
    assert err < 0.05  # every agent on its goal
    assert late < 3.5  # (a straggler may squeeze past the ones already standing on their goals)
    assert zmax < 3.0 - 0.25 + 0.05  # between the walls


@pytest.mark.parametrize("jitter", [0.0, 0.1])
def test_right_angle_crossing_never_closer_than_045_and_everyone_arrives(jitter):
    start, goal = crossing(jitter, np.random.default_rng(12))
    dmin, err, late, _ = crowd_figures(start, goal, 40)
    print(f"crossing 4 x 10, jitter {jitter}: min distance {dmin:.3f} m, arrival <= {late:.2f} x free time")
    assert dmin >= 0.45
    assert err < 0.05
    assert late < 3.5


def test_plain_orca_overlaps_in_the_crossing_which_the_passes_prevent():
    start, goal = crossing(0.0, np.random.default_rng(12))
    plain, _, _, _ = crowd_figures(start, goal, 40, steps=300, **PLAIN)
    passes, _, _, _ = crowd_figures(start, goal, 40, steps=300)
    print(f"crossing 4 x 10: plain ORCA {plain:.3f} m, with the passes {passes:.3f} m")
    assert plain < 0.47 < passes


def test_min_distance_counts_the_motion_between_samples():
    track = np.array([[[0, -1], [0.2, 1]], [[0, 1], [0.2, -1]]], np.float32)  # they cross mid-step
    assert av.min_distance(track) == pytest.approx(0.2, abs=1e-6)
    assert av.min_distance(track, movers=[False, False]) == np.inf


def test_bad_input_is_refused_with_the_agent_and_field_named():
    n = 5
    pos = np.stack([np.arange(n, dtype=float), np.zeros(n)], 1)
    z = np.zeros((n, 2))
    ok = av.orca_velocities(pos, z, z, 0.25, 1.3)
    assert ok.shape == (n, 2)
    assert av.orca_velocities(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)), 0.25, 1.3).shape == (0, 2)

    def bad(msg, exc=ValueError, **change):
        args = dict(positions=pos, velocities=z, preferred=z, radius=0.25, max_speed=1.3)
        args.update(change)
        with pytest.raises(exc, match=msg):
            av.orca_velocities(**args)

    nan_vel = z.copy()
    nan_vel[3, 1] = np.nan
    bad(r"agent 3: velocity z is nan", velocities=nan_vel)
    inf_pos = pos.copy()
    inf_pos[3, 0] = np.inf
    bad(r"agent 3: position x is inf", positions=inf_pos)
    inf_pref = z.copy()
    inf_pref[3, 0] = -np.inf
    bad(r"agent 3: preferred velocity x is -inf", preferred=inf_pref)
    bad(r"agent 3: radius is 0; expected a finite value > 0", radius=[0.25, 0.25, 0.25, 0.0, 0.25])
    bad(r"agent 0: radius is -0.25", radius=-0.25)
    bad(r"agent 3: max_speed is -1; expected a finite value >= 0", max_speed=[1, 1, 1, -1, 1])
    bad(r"agent 3: responsibility is -0.5", responsibility=[1, 1, 1, -0.5, 1])
    bad(r"positions must have shape \(N, 2\)", positions=np.zeros((5, 3)))
    bad(r"velocities must have shape \(5, 2\)", velocities=np.zeros((4, 2)))
    bad(r"radius must be a number or have shape \(5,\)", radius=[0.25, 0.25])
    bad(r"real-valued", TypeError, preferred=np.full((5, 2), "a"))
    bad(r"time_horizon is 0", time_horizon=0.0)
    bad(r"neighbor_dist is nan", neighbor_dist=float("nan"))
    bad(r"dt is -0.1", dt=-0.1)
    bad(r"max_neighbors must be in 1\.\.", max_neighbors=0)
    bad(r"max_neighbors must be an int", TypeError, max_neighbors=2.5)
    bad(r"contact_iterations must be in 0\.\.1000", contact_iterations=-1)
    bad(r"search must be one of", search="kdtree")
    bad(r"time_horizon must be a number", TypeError, time_horizon="2")


def test_inputs_untouched_and_threads_agree():
    rng = np.random.default_rng(5)
    pos, vel, pref = rng.uniform(0, 15, (300, 2)), rng.uniform(-1, 1, (300, 2)), rng.uniform(-1, 1, (300, 2))
    keep = pos.copy(), vel.copy(), pref.copy()
    ref = av.orca_velocities(pos, vel, pref, 0.25, 1.3)
    for a, b in zip((pos, vel, pref), keep):
        assert np.array_equal(a, b)
    results = [None] * 4

    def work(k):
        results[k] = av.orca_velocities(pos, vel, pref, 0.25, 1.3)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.array_equal(r, ref) for r in results)
