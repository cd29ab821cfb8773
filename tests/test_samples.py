"""The bundled sample motion (samples/bvh) and its generator (samples/generate.py).

Determinism: regenerating into a temp folder gives byte-identical files.
Plausibility, measured on the files as read back with locostyle's BVH reader: bone
lengths constant, feet planted (no sliding) while on the ground, the walk starts and
ends standing, speeds in a human range, the primitives segment cleanly, and the three
styles differ from neutral the way their names say.
"""
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT

from locostyle import bvh, dataset, segmentation
from locostyle import skeleton as sk

SAMPLES = ROOT / "samples" / "bvh"
FPS = 30


def load_generator():
    spec = importlib.util.spec_from_file_location("locostyle_samples_generate",
                                                  ROOT / "samples" / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod          # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


GEN = load_generator()


def bundled():
    files = sorted(SAMPLES.glob("*.bvh"))
    assert files, f"no sample BVH in {SAMPLES}: run /usr/bin/python3 samples/generate.py"
    return files


def style_of(path: Path) -> str:
    return dataset.parse_name(path)["style"]


_CACHE = {}


def canonical(path: Path):
    if path not in _CACHE:
        _CACHE[path] = dataset.load_canonical(path)
    return _CACHE[path]


def runs(mask: np.ndarray):
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def ground_speed(pos: np.ndarray, ft: float) -> np.ndarray:
    return np.linalg.norm(np.diff(pos[:, sk.HIPS, :][:, [0, 2]], axis=0), axis=1) / ft


def gait_stats(path: Path) -> dict:
    """Steady speed (m/s), mean step length (m), cadence (steps/s), arm swing (m),
    trunk lean (deg), head height above the shoulders (m) of one file."""
    pos, ft = canonical(path)
    v = ground_speed(pos, ft)
    steady = v > 0.8 * np.percentile(v, 95)
    # facing per frame from the hips' across vector (the walks may curve)
    across = pos[:, sk.UPPER_LEG_L, [0, 2]] - pos[:, sk.UPPER_LEG_R, [0, 2]]
    facing = np.stack([-across[:, 1], across[:, 0]], 1)
    facing /= np.linalg.norm(facing, axis=1, keepdims=True)
    # touchdowns: starts of the runs where the toe sits at its rest height
    strikes = []
    for toe in (sk.TOES_L, sk.TOES_R):
        rest = np.percentile(pos[:, toe, 1], 5)
        for a, _ in runs(np.abs(pos[:, toe, 1] - rest) < 0.003):
            if a > 0:
                strikes.append((a, pos[a, toe, [0, 2]]))
    strikes.sort(key=lambda s: s[0])
    prints = np.array([s[1] for s in strikes])
    steps = np.linalg.norm(np.diff(prints, axis=0), axis=1)   # toe to toe on the ground
    frames = np.diff([s[0] for s in strikes])
    mid = slice(2, len(steps) - 2)

    def forward(joint):
        return np.einsum("fi,fi->f", pos[:, joint, [0, 2]] - pos[:, 0, [0, 2]], facing)

    hand_l = forward(sk.JOINT_INDEX["Hand_L"])
    hand = 0.5 * (hand_l + forward(sk.JOINT_INDEX["Hand_R"]))
    neck = pos[:, sk.JOINT_INDEX["Neck"]] - pos[:, sk.HIPS]
    lean = np.degrees(np.arctan2(np.einsum("fi,fi->f", neck[:, [0, 2]], facing), neck[:, 1]))
    head = pos[:, sk.JOINT_INDEX["Head"], 1] - pos[:, sk.JOINT_INDEX["Neck"], 1]
    sv = steady[:len(hand_l)]
    return {
        "speed": float(np.median(v[steady])),
        "step": float(np.median(steps[mid])),
        "cadence": float(FPS / np.median(frames[mid])),
        "arm_swing": float(np.ptp(hand_l[:-1][sv])),
        "lean": float(np.median(lean[:-1][steady])),
        "head": float(np.median(head[:-1][steady])),
        "hand_mean": float(np.median(hand[:-1][steady])),
    }


# ---------------------------------------------------------------------------------------
def test_regeneration_is_byte_identical(tmp_path):
    GEN.main(["--out", str(tmp_path), "-q"])
    fresh = sorted(p.name for p in tmp_path.glob("*.bvh"))
    assert fresh == [p.name for p in bundled()]
    for name in fresh:
        assert (tmp_path / name).read_bytes() == (SAMPLES / name).read_bytes(), \
            f"{name} differs from the bundled file: rerun samples/generate.py and commit"


def test_other_seed_gives_other_walks(tmp_path):
    GEN.main(["--out", str(tmp_path), "-q", "--seed", "7", "--neutral", "2", "--examples", "1"])
    names = sorted(p.name for p in tmp_path.glob("*.bvh"))
    assert len(names) == 2 + len(GEN.STYLES)
    assert (tmp_path / names[0]).read_bytes() != (SAMPLES / names[0]).read_bytes()


def test_bundled_set_is_small_and_complete():
    files = bundled()
    styles = [style_of(f) for f in files]
    assert styles.count("normal") >= 20
    for style in ("old", "proud", "tired"):
        assert styles.count(style) >= 2, style
    assert sum(f.stat().st_size for f in files) < 6e6
    for f in files:
        seconds = (bvh.read(str(f)).n_frames - 1) / FPS
        assert 6.0 <= seconds <= 13.0, (f.name, seconds)


def test_skeleton_is_the_canonical_adult():
    m = bvh.read(str(bundled()[0]))
    assert list(m.joint_names) == list(sk.CANONICAL_JOINTS)
    assert list(m.parents) == list(sk.CANONICAL_PARENTS)
    assert m.frame_time == pytest.approx(1 / FPS)
    pos = m.positions(end_sites=True)[0] / 100.0          # centimetres -> metres
    height = pos[:, 1].max() - pos[:, 1].min()
    assert 1.65 < height < 1.85, height


@pytest.mark.parametrize("path", bundled(), ids=lambda p: p.stem.split("_", 1)[1])
def test_walk_is_physically_plausible(path):
    pos, ft = canonical(path)
    # rigid bones: constant lengths (to the file's 3 decimals)
    lengths = sk.bone_lengths(pos)
    assert np.ptp(lengths, axis=0).max() < 2e-4
    # starts and ends standing, walks in between at a human speed
    v = ground_speed(pos, ft)
    assert v[:int(0.4 * FPS)].max() < 0.01 and v[-int(0.4 * FPS):].max() < 0.01
    assert 0.5 < np.percentile(v, 90) < 2.0
    # feet: while a toe sits on the floor (within 3 mm of its rest height) it does not
    # slide; every foot touches down several times; nothing goes through the floor
    for foot, toe in ((sk.FOOT_L, sk.TOES_L), (sk.FOOT_R, sk.TOES_R)):
        rest = np.percentile(pos[:, toe, 1], 5)
        planted = runs(np.abs(pos[:, toe, 1] - rest) < 0.003)
        assert len(planted) >= 4
        for a, b in planted:
            drift = np.ptp(pos[a:b, toe][:, [0, 2]], axis=0).max()
            assert drift < 0.01, (toe, a, b, drift)
        assert pos[:, toe, 1].min() > rest - 0.002
        assert pos[:, foot, 1].min() > np.percentile(pos[:, foot, 1], 5) - 0.002
    # the segmentation finds one begin step, steady steps and one end step
    prims = segmentation.segment(pos, ft)
    names = [p.name for p in prims]
    assert names[0].startswith("walk_begin") and names[-1].startswith("walk_end"), names
    steady = names[1:-1]
    assert len(steady) >= 4 and all("Stance" in n and "begin" not in n and "end" not in n
                                    for n in steady), names
    assert all(a != b for a, b in zip(steady, steady[1:])), names   # left/right alternate


def test_neutral_walks_vary_naturally():
    stats = [gait_stats(f) for f in bundled() if style_of(f) == "normal"]
    speed = np.array([s["speed"] for s in stats])
    step = np.array([s["step"] for s in stats])
    cadence = np.array([s["cadence"] for s in stats])
    swing = np.array([s["arm_swing"] for s in stats])
    assert 1.0 < speed.mean() < 1.5 and speed.std() > 0.05
    assert 0.55 < step.mean() < 0.8 and step.std() > 0.02
    assert 1.6 < cadence.mean() < 2.2                 # steps per second (~100-130 / min)
    assert swing.std() > 0.02
    # most walks curve gently, some go straight
    from locostyle import features
    turns = []
    for f in bundled():
        if style_of(f) == "normal":
            pos, ft = canonical(f)
            heading = features.root_trajectory(pos, ft)[1]
            turns.append(abs(np.degrees(heading[-1] - heading[0])))
    turns = np.array(turns)
    assert (turns > 15).sum() >= 6 and (turns < 3).sum() >= 3 and turns.max() < 90


def test_styles_differ_as_named():
    by = {}
    for f in bundled():
        by.setdefault(style_of(f), []).append(gait_stats(f))

    def mean(style, key):
        return float(np.mean([s[key] for s in by[style]]))

    # old: slower, shorter steps, smaller arm swing, stooped
    assert mean("old", "speed") < 0.8 * mean("normal", "speed")
    assert mean("old", "step") < 0.75 * mean("normal", "step")
    assert mean("old", "arm_swing") < 0.6 * mean("normal", "arm_swing")
    assert mean("old", "lean") > mean("normal", "lean") + 8
    # proud: longer steps, bigger arm swing, more upright than neutral
    assert mean("proud", "step") > mean("normal", "step") + 0.03
    assert mean("proud", "arm_swing") > 1.3 * mean("normal", "arm_swing")
    assert mean("proud", "lean") < mean("normal", "lean") - 3
    # tired: slow, head hanging (head joint lower above the neck), short steps
    assert mean("tired", "speed") < 0.7 * mean("normal", "speed")
    assert mean("tired", "head") < mean("normal", "head") - 0.005
    assert mean("tired", "step") < mean("proud", "step") - 0.2


def test_prepare_capture_restores_a_cmu_style_file(tmp_path):
    """A sample disguised as a CMU conversion (CMU joint names, 0.45-inch units) comes
    back from samples/prepare_capture.py with canonical names, centimetres and a
    mocap-style file name that the training filters understand."""
    spec = importlib.util.spec_from_file_location("locostyle_prepare_capture",
                                                  ROOT / "samples" / "prepare_capture.py")
    prep = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = prep
    spec.loader.exec_module(prep)
    src = bundled()[0]
    m = bvh.read(str(src))
    to_cmu = dict(prep.MAPS["cmu"])
    unit = prep.UNITS["cmu"] * 100.0                  # centimetres per CMU unit
    values = np.array(m.values, copy=True)
    values[:, :3] /= unit                             # Hips position channels
    cmu = bvh.Motion.from_arrays([to_cmu[n] for n in m.joint_names], m.parents,
                                 np.asarray(m.offsets) / unit, m.channels, m.frame_time, values,
                                 m.end_site_parents, np.asarray(m.end_site_offsets) / unit)
    disguised = tmp_path / "16_15.bvh"
    bvh.write(str(disguised), cmu, precision=6)
    prep.main([str(disguised), "--source", "cmu", "--style", "normal", "--out",
               str(tmp_path / "out")])
    out = sorted((tmp_path / "out").glob("*.bvh"))
    assert [p.name for p in out] == ["dataset-cmu_walk_normal_001.bvh"]
    assert dataset.parse_name(out[0]) == {"content": "walk", "style": "normal", "id": "001"}
    back = bvh.read(str(out[0]))
    assert list(back.joint_names) == list(sk.CANONICAL_JOINTS)
    assert np.abs(back.positions() - m.positions()).max() < 0.05     # centimetres
