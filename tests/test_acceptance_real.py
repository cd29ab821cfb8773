"""A small version of the acceptance run on real capture (the full one: bench/acceptance.py):
a tiny neutral library from a few real walks, one style from ONE example file, samples
measured against real motion."""
import numpy as np
import pytest

from locostyle import dataset, evaluate, export, synthesis, training
from locostyle.library import Library


@pytest.fixture(scope="module")
def real_library(tmp_path_factory, request):
    from conftest import MOCAP_DIR
    if not MOCAP_DIR.is_dir():
        pytest.skip(f"real capture not found at {MOCAP_DIR} (../shared/mocap is absent)")
    files = sorted(MOCAP_DIR.glob("dataset-2_walk_normal_00*.bvh"))[:4]
    example = MOCAP_DIR / "dataset-2_walk_elderly_001.bvh"
    path = tmp_path_factory.mktemp("real") / "real.lib"
    st = training.TrainSettings.tiny(filters=32, epochs_ae=10, epochs_vae=400, epochs_style=30,
                                     alpha=50.0, prior_samples=16)
    training.train_library(files, path, settings=st)
    training.add_style(str(path), "elderly", [example])
    return Library.load(path), files, example


def test_real_style_pull_and_quality(real_library):
    lib, files, example = real_library
    assert lib.styles == ["neutral", "elderly"]
    neutral = [(synthesis.generate_motion(lib, "neutral", steps=9, seed=s).positions, lib.frame_time)
               for s in range(4)]
    styled = [(synthesis.generate_motion(lib, "elderly", steps=9, seed=s).positions, lib.frame_time)
              for s in range(4)]
    ex = [dataset.load_canonical(example)]
    g_ex = evaluate.gram_features(ex, lib)
    d_sty = evaluate.gram_distance(evaluate.gram_features(styled, lib), g_ex)
    d_neu = evaluate.gram_distance(evaluate.gram_features(neutral, lib), g_ex)
    assert d_sty < d_neu
    stats = evaluate.motion_stats(neutral)
    assert np.isfinite(stats["foot_sliding_cm_s"]) and stats["bone_length_std_cm"] < 10
    # the BVH export follows the generated joints within a few centimetres on average
    rep = export.fit_report(neutral[0][0], lib.skeleton)
    assert rep["mean_m"] < 0.06


def test_real_reference_measures(real_library):
    lib, files, _ = real_library
    real = [dataset.load_canonical(f) for f in files]
    stats = evaluate.motion_stats(real)
    assert stats["bone_length_std_cm"] < 0.01        # real capture is rigid
    assert 0 < stats["foot_sliding_cm_s"] < 15
    assert stats["diversity_cm"] > 0
