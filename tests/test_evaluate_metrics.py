"""The physical figures of locostyle.evaluate follow ../shared/eval/metrics.py.

Unit tests on synthetic clips with known answers (a planted foot sliding at a known speed,
a known cubic, resampling, pooling), and a comparison with the independent evaluator on
real files of ../shared/mocap and on a jittered, drifting 60 fps copy of one (skipped where
../shared/eval or ../shared/mocap is absent). The product never imports ../shared: only
this test does, to check that both give the same numbers."""
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from locostyle import bvh, evaluate
from locostyle import skeleton as sk

ROOT = Path(__file__).resolve().parent.parent
EVAL_DIR = ROOT.parent / "shared" / "eval"


# ---------------------------------------------------------------------------------------
# synthetic clips

def standing(frames: int) -> np.ndarray:
    """A rigid standing pose (F, 21, 3) in metres: the canonical rest pose, feet on y = 0."""
    pose = np.array([
        [0, 0.95, 0], [0, 1.05, 0], [0, 1.25, 0], [0, 1.45, 0], [0, 1.60, 0],
        [0.05, 1.40, 0], [0.18, 1.40, 0], [0.45, 1.40, 0], [0.70, 1.40, 0],
        [-0.05, 1.40, 0], [-0.18, 1.40, 0], [-0.45, 1.40, 0], [-0.70, 1.40, 0],
        [0.10, 0.92, 0], [0.10, 0.50, 0], [0.10, 0.08, 0], [0.10, 0.02, 0.12],
        [-0.10, 0.92, 0], [-0.10, 0.50, 0], [-0.10, 0.08, 0], [-0.10, 0.02, 0.12]])
    return np.repeat(pose[None], frames, axis=0).astype(np.float64)


def test_planted_foot_sliding_at_a_known_speed():
    """Left foot and toe planted but sliding along x at 0.2 m/s, the right foot still: the
    four joints are all in contact, the left two at 20 cm/s, the right two at 0."""
    ft = 1 / 30
    pos = standing(90)
    t = np.arange(90) * ft
    for j in (sk.FOOT_L, sk.TOES_L):
        pos[:, j, 0] += 0.2 * t
    s = evaluate.physical_stats([(pos, ft)])
    assert s["contact_frac"] == pytest.approx(1.0)
    assert s["skate_speed_cm_s"] == pytest.approx(10.0, rel=1e-9)    # (20 + 20 + 0 + 0) / 4
    assert s["skate_frac"] == pytest.approx(0.5)                     # the left joints > 10 cm/s
    assert s["anchor_speed_cm_s"] == pytest.approx(0.0, abs=1e-9)    # the right foot is still
    # both feet sliding at 0.3 m/s: 30 cm/s, every contact frame sliding, anchor 30
    pos[:, [sk.FOOT_R, sk.TOES_R], 0] += 0.3 * t[:, None]
    pos[:, [sk.FOOT_L, sk.TOES_L], 0] += 0.1 * t[:, None]
    s = evaluate.physical_stats([(pos, ft)])
    assert s["skate_speed_cm_s"] == pytest.approx(30.0, rel=1e-9)
    assert s["skate_frac"] == 1.0 and s["anchor_speed_cm_s"] == pytest.approx(30.0)


def test_contact_thresholds_speed_and_height():
    """Above 50 cm/s, or 3 cm or more above the joint's own 2nd percentile height, a joint is
    not in contact."""
    ft = 1 / 30
    pos = standing(100)
    t = np.arange(100) * ft
    pos[:, sk.FOOT_L, 0] += 0.6 * t                         # 60 cm/s: never in contact
    pos[50:, sk.TOES_L, 1] += 0.05                          # lifted 5 cm for half the clip
    pos[:, sk.FOOT_R, 1] += 0.029 * (np.arange(100) % 2)    # 2.9 cm bobbing: stays in contact
    c, v = evaluate.foot_joint_contacts(evaluate.eval_space(pos, ft))
    assert not c[:, 0].any()
    assert c[:50, 1].all() and not c[50:, 1].any()
    assert c[:, 2].all() and c[:, 3].all()
    assert v[:, 0] == pytest.approx(60.0)
    s = evaluate.physical_stats([(pos, ft)])
    assert s["contact_frac"] == pytest.approx((0 + 50 + 100 + 100) / 400)


def test_known_cubic_gives_known_jerk():
    """Every joint moving as x(t) = a t^3 has jerk 6a; the third difference of a cubic is exact."""
    ft = 1 / 30
    t = np.arange(60) * ft
    pos = standing(60)
    pos[..., 0] += (0.5 * t ** 3)[:, None]                  # a = 0.5 m/s^3 -> jerk 3 m/s^3
    s = evaluate.physical_stats([(pos, ft)])
    assert s["jerk_m_s3"] == pytest.approx(3.0, rel=1e-6)
    assert evaluate.physical_stats([(standing(60), ft)])["jerk_m_s3"] == pytest.approx(0, abs=1e-9)
    # the same motion sampled at 120 fps is resampled to 30 fps first: (nearly) the same jerk
    t4 = np.arange(237) / 120
    pos4 = standing(237)
    pos4[..., 0] += (0.5 * t4 ** 3)[:, None]
    assert evaluate.physical_stats([(pos4, 1 / 120)])["jerk_m_s3"] == pytest.approx(3.0, rel=1e-6)


def test_bone_cv_and_pooling_over_files():
    ft = 1 / 30
    rigid = standing(40)
    stretched = standing(40)
    # the left shin (LowerLeg_L to Foot_L, 0.42 m) alternates between 0.40 and 0.44 m
    stretched[::2, sk.FOOT_L, 1] -= 0.02
    stretched[1::2, sk.FOOT_L, 1] += 0.02
    cv = evaluate.bone_cv_pct(stretched)
    k = sk.FOOT_L - 1                                       # bones are indexed by child - 1
    assert cv[k] == pytest.approx(100 * 0.02 / 0.42)
    s = evaluate.physical_stats([(rigid, ft), (stretched, ft)])
    assert s["bone_cv_worst_pct"] == pytest.approx(cv.max())
    assert s["bone_cv_max_pct"] == pytest.approx(cv.max() / 2)   # mean over files of the max
    # jerk pools weighted by frames: a 40-frame still clip and a 120-frame cubic
    t = np.arange(120) * ft
    cubic = standing(120)
    cubic[..., 2] += (t ** 3)[:, None]                      # jerk 6 m/s^3
    s = evaluate.physical_stats([(rigid, ft), (cubic, ft)])
    assert s["jerk_m_s3"] == pytest.approx(6.0 * 120 / 160, rel=1e-6)


def test_resample_and_frame_rate_snapping():
    assert evaluate.snap_fps(0.0333333) == 30.0
    assert evaluate.snap_fps(1 / 24.5) == pytest.approx(24.5)
    x = np.arange(61, dtype=float)[:, None] / 60             # 1 s at 60 fps, value = time
    y = evaluate.resample(x, 60.0)
    assert len(y) == 31 and y[:, 0] == pytest.approx(np.arange(31) / 30)
    assert evaluate.resample(x, 30.00001) is x
    with pytest.raises(ValueError):
        evaluate.snap_fps(0)


def _position_columns(m):
    pos_cols, rot_cols, k = [], [], 0
    for chans in m.channels:
        for c in chans:
            (pos_cols if c.endswith("position") else rot_cols).append(k)
            k += 1
    return pos_cols, rot_cols


def test_measure_bvh_reads_units_as_a_user_gets_them(tmp_path):
    """A centimetre file and its metre copy give the same figures (our canonical space is
    metres, the thresholds are in cm), and so does the figure from the positions."""
    from test_library import synthetic_walks
    src = synthetic_walks(tmp_path / "data", neutral=1, examples=0)[0]
    m = bvh.read(src).copy()
    pos_cols, _ = _position_columns(m)
    m.offsets = m.offsets * np.float32(0.01)
    m.end_site_offsets = m.end_site_offsets * np.float32(0.01)
    m.values[:, pos_cols] *= np.float32(0.01)
    bvh.write(tmp_path / "metres.bvh", m, precision=8)
    a, b = evaluate.measure_bvh(src), evaluate.measure_bvh(tmp_path / "metres.bvh")
    for k in evaluate.PHYSICAL_KEYS:
        assert a[k] == pytest.approx(b[k], rel=1e-3, abs=1e-3), k
    assert 0.2 < a["contact_frac"] < 0.8 and 0 < a["jerk_m_s3"] < 1000
    pos, ft = evaluate.load_clip(src)
    assert pos.dtype == np.float64 and ft == pytest.approx(bvh.read(src).frame_time)
    assert 0.5 < pos[:, sk.HIPS, 1].mean() < 1.5              # metres, Y up


# ---------------------------------------------------------------------------------------
# against the independent evaluator on real files

def _shared_metrics():
    from conftest import MOCAP_DIR
    if not (EVAL_DIR / "metrics.py").is_file():
        pytest.skip(f"the independent evaluator is absent ({EVAL_DIR}/metrics.py)")
    if not MOCAP_DIR.is_dir():
        pytest.skip(f"real capture not found at {MOCAP_DIR} (../shared/mocap is absent)")
    sys.path.insert(0, str(EVAL_DIR))       # metrics.py imports its own bvh.py by that name
    saved = sys.modules.pop("bvh", None)
    try:
        spec = importlib.util.spec_from_file_location("shared_eval_metrics", EVAL_DIR / "metrics.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(EVAL_DIR))
        sys.modules.pop("bvh", None)
        if saved is not None:
            sys.modules["bvh"] = saved
    return mod, MOCAP_DIR


def _theirs(M, paths):
    return M.pool_stats([M.file_stats(M.load_clip(str(p))[0]) for p in paths])


def _agree(ours, theirs, rel=0.02):
    for k in evaluate.PHYSICAL_KEYS:
        if k.startswith("bone_cv") and theirs[k] < 1e-3:
            # rigid capture: 1e-13 % in their float64 FK, ~1e-4 % in our float32 FK
            assert ours[k] < 1e-3, (k, ours[k], theirs[k])
        else:
            assert ours[k] == pytest.approx(theirs[k], rel=rel, abs=1e-6), (k, ours[k], theirs[k])


REAL = ("dataset-2_walk_normal_001.bvh", "dataset-2_walk_elderly_002.bvh",
        "dataset-2_run_active_001.bvh")


def test_real_files_match_the_evaluator():
    M, mocap = _shared_metrics()
    paths = [mocap / n for n in REAL if (mocap / n).is_file()]
    assert len(paths) == 3, f"expected {REAL} in {mocap}"
    for p in paths:                               # file by file
        ours = evaluate.measure_bvh(p)
        theirs = _theirs(M, [p])
        _agree(ours, theirs)
    # and pooled as a set
    _agree(evaluate.physical_stats([evaluate.load_clip(p) for p in paths]), _theirs(M, paths))


def test_jittered_sliding_60fps_copy_matches_the_evaluator(tmp_path):
    """A real walk re-written at 60 fps (channels interpolated, so both tools resample to
    30), with 0.2 cm of noise on every position channel (bones stretch), 0.2 degrees on every
    rotation and the whole body drifting at 10 cm/s: skating, jerk and bone CV all rise, and
    both tools agree."""
    M, mocap = _shared_metrics()
    src = mocap / "dataset-2_walk_normal_001.bvh"
    m = bvh.read(src).copy()
    pos_cols, rot_cols = _position_columns(m)
    v = m.values.astype(np.float64)
    v[:, rot_cols] = np.unwrap(v[:, rot_cols], period=360, axis=0)
    t = np.arange(2 * len(v) - 1) / 2
    v = np.stack([np.interp(t, np.arange(len(v)), v[:, c]) for c in range(v.shape[1])], 1)
    m.frame_time = m.frame_time / 2
    rng = np.random.default_rng(3)
    v[:, pos_cols] += rng.normal(0, 0.2, (len(v), len(pos_cols)))
    v[:, rot_cols] += rng.normal(0, 0.2, (len(v), len(rot_cols)))
    v[:, m.channel_index("Hips", "Xposition")] += 10.0 * np.arange(len(v)) * m.frame_time
    m.values = v.astype(np.float32)
    out = tmp_path / "jittered.bvh"
    bvh.write(out, m)

    ours, theirs = evaluate.measure_bvh(out), _theirs(M, [out])
    _agree(ours, theirs)
    clean = evaluate.measure_bvh(src)
    assert ours["contact_frac"] > 0.2                      # still a walk with contacts
    assert ours["skate_speed_cm_s"] > clean["skate_speed_cm_s"] + 5
    assert ours["anchor_speed_cm_s"] > clean["anchor_speed_cm_s"] + 5
    assert ours["jerk_m_s3"] > 3 * clean["jerk_m_s3"]
    assert ours["bone_cv_max_pct"] > 0.5
