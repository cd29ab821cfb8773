"""The generative path's stages chosen by measurement (docs/quality.md): aggregate-posterior
latents with each instance's timing, the straight-ahead instance choice, the rigid skeleton
before the foot clean-up (the export keeps the cleaned feet), smooth foot pins, the
minimum instance count of a primitive, the annealed autoencoder, style posterior pools."""
import math

import numpy as np
import pytest

from locostyle import bvh, dataset, export, footclean, store, synthesis, training
from locostyle import skeleton as sk
from locostyle.library import Library, ModelError

from test_library import synthetic_walks


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("genwalks")
    synthetic_walks(d, neutral=4, examples=1)
    path = d / "tiny.lib"
    st = training.TrainSettings.tiny(epochs_ae=6, epochs_ae_anneal=2, epochs_vae=30,
                                     style_example_share=0.3, style_pool="both")
    training.train_library([str(d)], str(path), settings=st)
    training.add_style(str(path), "proud", [str(p) for p in d.glob("*_proud_*.bvh")], epochs=2)
    lib = Library.load(path)
    lib.data_dir = d
    return lib


def test_annealed_autoencoder_trains_all_its_epochs(lib):
    assert lib.settings["epochs_ae_anneal"] == 2 and lib.settings["ae_steps"] is True
    assert np.isfinite(lib.timings["autoencoder_final_loss"])


def test_posterior_latents_centre_on_training_instances(lib):
    name = "walk_leftStance"
    post = lib.posterior(name)
    n_clips = len(lib.primitives[name].clips)
    lat = lib.vae_config["latent"]
    assert post.shape == (n_clips, 2 * lat) and np.isfinite(post).all()
    rng = np.random.default_rng(0)
    z, idx = synthesis.sample_latents(lib, name, "neutral", 50, rng, temperature=0.0)
    np.testing.assert_allclose(z, post[idx, :lat], atol=1e-6)
    z1, idx1 = synthesis.sample_latents(lib, name, "neutral", 2000, np.random.default_rng(1),
                                        temperature=1.0)
    # the spread around each mean is the posterior's own standard deviation
    r = (z1 - post[idx1, :lat]) / np.exp(0.5 * post[idx1, lat:])
    assert abs(r.std() - 1.0) < 0.05 and abs(r.mean()) < 0.05
    assert synthesis.sample_latents(lib, name, "neutral", 5, rng, z="prior") == (None, None)
    with pytest.raises(ValueError, match="z must be one of"):
        synthesis.sample_latents(lib, name, "neutral", 5, rng, z="uniform")


def test_each_step_keeps_the_timing_of_its_instance(lib):
    name = "walk_rightStance"
    base = lib.primitives[name].durations
    rng = np.random.default_rng(3)
    seed = 11
    _, d = synthesis.sample_steps(lib, name, "neutral", 200, seed, rng)
    _, idx = synthesis.sample_latents(lib, name, "neutral", 200, np.random.default_rng(seed))
    ratio = np.log(d / base[idx])
    assert np.abs(ratio).max() < 6 * synthesis.DURATION_JITTER
    # the prior draws from the duration model instead (independent of any instance)
    _, dp = synthesis.sample_steps(lib, name, "neutral", 200, seed, rng, z="prior")
    assert not np.allclose(dp, d)


def _planned_track(lib, walk, picks):
    """Heading and lateral offset after each step when the walk plays these instances."""
    pos, head, out = np.zeros(2), 0.0, []
    for name, i in zip(walk, picks):
        end, dh = synthesis.instance_geometry(lib, name)
        c, s_ = math.cos(head), math.sin(head)
        e = end[i]
        pos = pos + np.array([e[0] * c + e[1] * s_, -e[0] * s_ + e[1] * c])
        head += dh[i]
        out.append((abs(pos[0]), abs(head)))
    return np.array(out)


def test_without_a_path_the_walk_keeps_straight_ahead(lib):
    walk = lib.graph("walk").walk(16, np.random.default_rng(0), exact=False)
    # instances that turn left, right or not at all, each 0.6 m long (the planner's input)
    saved = {}
    for name in set(walk):
        key = ("geometry", name, "neutral")
        saved[key] = lib._derived.get(key)
        n = len(lib.posterior(name))
        dh = np.resize(np.array([-0.3, 0.0, 0.3, 0.15, -0.15]), n)
        end = np.stack([0.6 * np.sin(dh / 2), 0.6 * np.cos(dh / 2)], axis=1)
        lib._derived[key] = (end, dh)
    try:
        chosen, random = [], []
        for seed in range(8):
            rng = np.random.default_rng(seed)
            picks = synthesis.straight_indices(lib, walk, rng)
            rand = [int(rng.integers(len(synthesis.instance_geometry(lib, n)[1]))) for n in walk]
            chosen.append(_planned_track(lib, walk, picks))
            random.append(_planned_track(lib, walk, rand))
    finally:
        for key, v in saved.items():
            if v is None:
                lib._derived.pop(key, None)
            else:
                lib._derived[key] = v
    chosen, random = np.array(chosen), np.array(random)
    # lateral drift and heading error stay far smaller than with random instances
    assert chosen[:, :, 0].mean() < 0.2 * random[:, :, 0].mean()
    assert chosen[:, :, 1].mean() < 0.2 * random[:, :, 1].mean()
    # and generate_motion uses the choice by default
    g = synthesis.generate_motion(lib, steps=8, seed=1)
    g2 = synthesis.generate_motion(lib, steps=8, seed=1, straight=False)
    assert g.positions.shape != g2.positions.shape or not np.allclose(g.positions, g2.positions)


def test_export_keeps_the_cleaned_feet(lib, tmp_path):
    g = synthesis.generate_motion(lib, steps=10, seed=4)
    # synthesis already holds the skeleton's bone lengths ...
    bones = sk.bone_lengths(g.positions.astype(np.float64))
    np.testing.assert_allclose(bones, np.broadcast_to(lib.skeleton.bone_lengths(), bones.shape),
                               atol=2e-4)
    # ... so the written BVH reproduces the cleaned positions, feet included
    path = tmp_path / "w.bvh"
    rep = export.write_bvh(path, g.positions, lib.skeleton, g.frame_time)
    back, _ = dataset.load_canonical(path)
    feet = [sk.FOOT_L, sk.TOES_L, sk.FOOT_R, sk.TOES_R]
    assert np.abs(back[:, feet] - g.positions[:, feet]).max() < 2e-3
    assert rep["mean_m"] < 2e-3
    # without the rigid step the export moves the joints much more
    loose = synthesis.generate_motion(lib, steps=10, seed=4, rigid=False)
    assert export.fit_report(loose.positions, lib.skeleton)["mean_m"] > 2 * rep["mean_m"]


def test_foot_pins_can_stand_on_the_floor():
    F = 20
    pos = np.zeros((F, 21, 3), np.float32)
    pos[:, sk.FOOT_L, 1] = 0.10 + 0.03 * np.sin(np.arange(F))   # a bobbing planted ankle
    pos[:, sk.TOES_L, 1] = 0.04
    pos[:, sk.TOES_L, 2] = 0.15
    planted = np.ones(F, bool)
    t_on, _ = footclean.pin_targets(pos, planted, sk.FOOT_L, toe=sk.TOES_L, heel_lift=1.0,
                                    ground=(0.08, 0.03))
    t_off, _ = footclean.pin_targets(pos, planted, sk.FOOT_L, toe=sk.TOES_L, heel_lift=1.0)
    # no higher than the tolerance above its floor height, never raised
    lim = 0.08 + footclean.GROUND_TOLERANCE
    np.testing.assert_allclose(t_on[:, 1], np.minimum(pos[:, sk.FOOT_L, 1], lim), atol=1e-6)
    assert (t_on[:, 1] < pos[:, sk.FOOT_L, 1] - 1e-3).any()
    np.testing.assert_allclose(t_off[:, 1], pos[:, sk.FOOT_L, 1], atol=1e-6)  # as generated


def test_foot_pin_ramps_are_smooth():
    assert footclean.smoothstep(0.0) == 0.0 and footclean.smoothstep(1.0) == 1.0
    assert footclean.smoothstep(0.5) == pytest.approx(0.5)
    # zero slope at both ends
    assert footclean.smoothstep(1e-3) < 1e-5 and 1.0 - footclean.smoothstep(1.0 - 1e-3) < 1e-5
    # one foot moving at constant speed, planted over frames 10..19
    F = 30
    pos = np.zeros((F, 21, 3), np.float32)
    pos[:, :, 2] = np.linspace(0, 1.5, F)[:, None]
    planted = np.zeros(F, bool)
    planted[10:20] = True
    targets, w = footclean.pin_targets(pos, planted, sk.FOOT_L, ramp=4)
    assert (w[10:20] == 1).all() and w[5] == 0 and w[24] == 0
    assert np.all(np.diff(w[5:11]) >= 0) and np.all(np.diff(w[19:25]) <= 0)
    # after the pin the target moves with the foot, keeping the pin's last offset
    off = targets[20:24, 2] - pos[20:24, sk.FOOT_L, 2]
    np.testing.assert_allclose(off, off[0], atol=1e-6)
    blended = w * targets[:, 2] + (1 - w) * pos[:, sk.FOOT_L, 2]
    assert np.abs(np.diff(blended, 2)).max() < 0.1   # no kink where the pin starts or ends


def standing_leg(F=30, hip_height=0.95):
    """One left leg, hip above the origin, ankle planted 0.30 m in front of it (thigh and
    shin 0.45 m each, so the pin is out of reach from a hip higher than 0.85 m)."""
    pos = np.zeros((F, 21, 3), np.float32)
    pos[:, :, 1] = hip_height            # everything at hip height ...
    pos[:, sk.UPPER_LEG_L] = (0.1, hip_height, 0.0)
    pos[:, sk.JOINT_INDEX["LowerLeg_L"]] = (0.1, hip_height - 0.45, 0.05)
    pos[:, sk.FOOT_L] = (0.1, 0.08, 0.30)
    pos[:, sk.TOES_L] = (0.1, 0.06, 0.45)
    return pos


def test_pelvis_drops_where_a_pin_is_out_of_reach():
    F = 30
    pos = standing_leg(F)
    targets = pos[:, sk.FOOT_L].copy()
    weights = np.zeros(F, np.float32)
    weights[10:20] = 1.0
    out = footclean.drop_pelvis(pos, {"L": (targets, weights, 0.45, 0.45)}, max_drop=0.1,
                                reach=0.97)
    drop = pos[:, 0, 1] - out[:, 0, 1]
    hip = out[:, sk.UPPER_LEG_L]
    reach = np.linalg.norm(targets - hip, axis=1)
    before = np.linalg.norm(targets - pos[:, sk.UPPER_LEG_L], axis=1)
    assert (before[10:20] > 0.9).all()                                # out of reach before
    assert (reach[12:18] <= 0.97 * 0.9 + 0.002).all()                 # in reach now ...
    assert (reach[10:20] <= 0.97 * 0.9 + 0.01).all()                  # ... nearly, at the edges
    assert drop[0] < 1e-3 and drop[-1] < 1e-3 and drop[15] > 0.045    # only around the pin
    assert np.abs(np.diff(drop, 2)).max() < 0.02                       # smoothly
    np.testing.assert_allclose(out[:, :, [0, 2]], pos[:, :, [0, 2]])    # straight down
    # capped, and nothing to do when the pin is in reach
    capped = footclean.drop_pelvis(pos, {"L": (targets, weights, 0.45, 0.45)}, max_drop=0.02)
    assert (pos[:, 0, 1] - capped[:, 0, 1]).max() == pytest.approx(0.02, abs=5e-4)
    near = targets.copy()
    near[:, 1] = 0.3
    same = footclean.drop_pelvis(pos, {"L": (near, weights, 0.45, 0.45)}, max_drop=0.1)
    np.testing.assert_array_equal(same, pos)


def test_flat_planted_feet_put_their_toes_down():
    F = 20
    pos = standing_leg(F)
    planted = np.zeros(F, bool)
    planted[5:15] = True
    out = footclean.flatten_toes(pos, planted, sk.FOOT_L, sk.TOES_L, toe_floor=0.0, ramp=3,
                                 heel_lift=1.0)
    lim = footclean.GROUND_TOLERANCE
    assert (out[5:15, sk.TOES_L, 1] <= lim + 1e-6).all()
    np.testing.assert_array_equal(out[16:], pos[16:])                  # after the contact
    np.testing.assert_array_equal(out[:1], pos[:1])                    # before its ramp
    length = np.linalg.norm(out[:, sk.TOES_L] - out[:, sk.FOOT_L], axis=1)
    np.testing.assert_allclose(length, np.linalg.norm(pos[0, sk.TOES_L] - pos[0, sk.FOOT_L]),
                               rtol=1e-5)                              # the foot keeps its length
    np.testing.assert_array_equal(out[:, sk.FOOT_L], pos[:, sk.FOOT_L])  # turned about the ankle
    assert footclean.heel_lift_frame(np.array([0.1, 0.08, 0.08, 0.09, 0.11, 0.2]), 0.02) == 4
    assert footclean.heel_lift_frame(np.array([0.1, 0.1, 0.1]), 0.02) == 3


def test_rare_primitives_are_left_out(tmp_path):
    synthetic_walks(tmp_path, neutral=3, examples=0)
    st = training.TrainSettings.tiny(epochs_ae=1, epochs_vae=1, min_instances=5,
                                     mirror_below=0)
    lib = training.train_library([str(tmp_path)], tmp_path / "r.lib", settings=st)
    names = lib.primitive_names("walk")
    # three files: at most three starts and stops, dozens of steady steps
    assert not any("begin" in n or "end" in n for n in names)
    assert {"walk_leftStance", "walk_rightStance"} <= set(names)
    g = lib.graph("walk")
    assert not g.stands
    walk = synthesis.generate_motion(lib, steps=6, seed=0)
    assert np.isfinite(walk.positions).all()


def test_style_pool_round_trips_and_is_validated(lib, tmp_path):
    s = lib.style_models["proud"]
    assert s.posteriors and set(s.posteriors) == set(s.pool_durations)
    for p, post in s.posteriors.items():
        n_neutral = len(lib.primitives[p].clips)
        assert len(post) >= n_neutral   # neutral clips plus the example's instances
        assert len(s.pool_durations[p]) == len(post) and (s.pool_durations[p] > 0).all()
    path = tmp_path / "copy.lib"
    lib.save(path)
    back = Library.load(path)
    for p in s.posteriors:
        np.testing.assert_array_equal(back.style_models["proud"].posteriors[p], s.posteriors[p])
        np.testing.assert_array_equal(back.style_models["proud"].pool_durations[p],
                                      s.pool_durations[p])
    # a pool-duration tensor that does not match its posterior is refused, naming it
    tensors, meta = store.load(str(path))
    p = sorted(s.posteriors)[0]
    tensors[f"cvae/proud/{p}/pool_durations"] = np.ones(3, np.float32)
    store.save(str(path), tensors, meta)
    with pytest.raises(ModelError, match="pool_durations tensor of shape"):
        Library.load(path)


def test_style_steps_take_the_style_timing(lib):
    p = "walk_leftStance"
    _, d = synthesis.sample_steps(lib, p, "proud", 300, 5, np.random.default_rng(0))
    pool = lib.pool_durations(p, "proud")
    assert pool.min() * math.exp(-0.2) <= d.min() and d.max() <= pool.max() * math.exp(0.2)


def test_smoothing_is_calibrated_to_real_jerk(lib, tmp_path):
    from locostyle import calibration
    assert "neutral" in lib.smoothing and "proud" in lib.smoothing
    assert lib.smoothing["neutral"] in calibration.SIGMAS
    # a smoother target asks for at least as much smoothing
    lo, measured = calibration.calibrate_smoothing(lib, "neutral", 1e-3, walks=2, steps=6)
    hi, _ = calibration.calibrate_smoothing(lib, "neutral", 1e6, walks=2, steps=6)
    assert lo == max(calibration.SIGMAS) and hi == min(calibration.SIGMAS)
    js = [measured[s] for s in calibration.SIGMAS]
    assert js[0] > js[-1]                      # smoothing lowers jerk
    with pytest.raises(ValueError, match="target jerk"):
        calibration.calibrate_smoothing(lib, "neutral", float("nan"))
    # the chosen width is used by default and kept in the file
    g = synthesis.generate_motion(lib, steps=6, seed=1)
    g2 = synthesis.generate_motion(lib, steps=6, seed=1, smooth=lib.smoothing["neutral"])
    np.testing.assert_array_equal(g.positions, g2.positions)
    path = tmp_path / "s.lib"
    lib.save(path)
    assert Library.load(path).smoothing == lib.smoothing
    tensors, meta = store.load(str(path))
    meta["smoothing"] = {"neutral": "lots"}
    store.save(str(path), tensors, meta)
    with pytest.raises(ModelError, match="smoothing of 'neutral'"):
        Library.load(path)


def test_decoded_steps_carry_the_feature_space_residual(lib, tmp_path):
    name = "walk_leftStance"
    res = lib.residual(name)
    clips = lib.primitives[name].clips
    rec = np.asarray(lib.convae().reconstruct(np.ascontiguousarray(clips)))
    np.testing.assert_allclose(res, (lib.denormalise(clips) - lib.denormalise(rec)).mean(0),
                               atol=1e-4)
    # a style's residual comes from its example's instances and is kept in the file
    sres = lib.residual(name, "proud")
    assert sres.shape == res.shape and not np.allclose(sres, res)
    path = tmp_path / "r.lib"
    lib.save(path)
    np.testing.assert_array_equal(Library.load(path).residual(name, "proud"), sres)
    # sampling adds it: the same latents decode to clips that differ by exactly it
    rng_a, rng_b = np.random.default_rng(4), np.random.default_rng(4)
    lat, _ = synthesis.sample_latents(lib, name, "proud", 3, rng_a)
    with_res = synthesis._decode(lib, name, "proud", 3, 0, lat)
    synthesis.RESIDUAL = False
    try:
        without = synthesis._decode(lib, name, "proud", 3, 0, lat)
    finally:
        synthesis.RESIDUAL = True
    np.testing.assert_allclose(with_res - without, np.broadcast_to(sres, with_res.shape), atol=1e-5)
    # a damaged residual is refused, naming it
    tensors, meta = store.load(str(path))
    tensors[f"cvae/proud/{name}/residual"] = np.ones((2, 2), np.float32)
    store.save(str(path), tensors, meta)
    with pytest.raises(ModelError, match="residual tensor of shape"):
        Library.load(path)
