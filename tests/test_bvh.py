"""locostyle.bvh: reading, forward kinematics against an independent numpy
reference, writing and round trips, real capture, a >1M-frame file."""
import threading

import numpy as np
import pytest

import locostyle
from locostyle import bvh

SMALL = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Chest
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 5 0
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 2 -1 0
\t\tCHANNELS 4 Xrotation Yposition Zrotation Xposition
\t}
}
MOTION
Frames: 3
Frame Time: 0.04
1 2 3 10 20 30 0 0 90 45 7 -10 8
0 0 0 0 0 0 0 0 0 0 0 0 0
-1.5e1 2.5E0 .5 -90 0 0 180 -45 5 1e1 -3 30 -2
"""


# ---- an independent reference: explicit rotation matrices in numpy ----------
def _axis_matrices(axis: str, degrees: np.ndarray) -> np.ndarray:
    a = np.radians(degrees.astype(np.float64))
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        rows = [[one, zero, zero], [zero, c, -s], [zero, s, c]]
    elif axis == "Y":
        rows = [[c, zero, s], [zero, one, zero], [-s, zero, c]]
    else:
        rows = [[c, -s, zero], [s, c, zero], [zero, zero, one]]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)  # (F, 3, 3)


def reference_positions(m: bvh.Motion, end_sites: bool = False) -> np.ndarray:
    """World positions by the textbook definition: position channels replace the
    OFFSET, rotations compose intrinsically in the order written."""
    F = m.n_frames
    values = m.values.astype(np.float64)
    rot, pos = [], []
    col = 0
    for j in range(m.n_joints):
        t = np.tile(m.offsets[j].astype(np.float64), (F, 1))
        R = np.tile(np.eye(3), (F, 1, 1))
        for name in m.channels[j]:
            x = values[:, col]
            col += 1
            if name.endswith("position"):
                t[:, "XYZ".index(name[0])] = x
            else:
                R = R @ _axis_matrices(name[0], x)
        p = int(m.parents[j])
        if p < 0:
            rot.append(R)
            pos.append(t)
        else:
            rot.append(rot[p] @ R)
            pos.append(pos[p] + np.einsum("fij,fj->fi", rot[p], t))
    out = list(pos)
    if end_sites:
        for e, p in enumerate(m.end_site_parents):
            out.append(pos[p] + np.einsum("fij,j->fi", rot[p], m.end_site_offsets[e]))
    return np.stack(out, axis=1)


@pytest.fixture
def small_file(tmp_path):
    path = tmp_path / "small.bvh"
    path.write_text(SMALL)
    return path


def test_read_small_file(small_file):
    m = bvh.read(small_file)
    assert m.path == str(small_file)
    assert m.joint_names == ["Hips", "Chest", "Leg"]
    assert m.parents.dtype == np.int32 and m.parents.tolist() == [-1, 0, 0]
    assert m.offsets.dtype == np.float32 and m.offsets.shape == (3, 3)
    assert m.offsets[2].tolist() == [2.0, -1.0, 0.0]
    assert m.channels[1] == ("Yrotation", "Xrotation", "Zrotation")
    assert m.channels[2] == ("Xrotation", "Yposition", "Zrotation", "Xposition")
    assert m.end_site_parents.tolist() == [1]
    assert m.end_site_offsets.tolist() == [[0.0, 5.0, 0.0]]
    assert m.frame_time == pytest.approx(0.04)
    assert (m.n_frames, m.n_joints, m.n_channels, m.n_end_sites) == (3, 3, 13, 1)
    assert m.values.dtype == np.float32 and m.values.shape == (3, 13)
    assert m.values[2, :3].tolist() == [-15.0, 2.5, 0.5]
    assert m.values[0, 12] == 8.0
    assert m.channel_index("Leg", "Xposition") == 12
    assert m.channel_index(1, "zrotation") == 8


def test_values_are_a_view_of_the_parsed_buffer(small_file):
    m = bvh.read(small_file)
    assert not m.values.flags.owndata  # no copy: numpy views the buffer C filled
    base = m.values
    while isinstance(base, np.ndarray):
        base = base.base
    if isinstance(base, memoryview):
        base = base.obj
    assert isinstance(base, bytearray) and len(base) == 3 * 13 * 4
    m.values[0, 0] = 5.0  # writable
    assert m.positions()[0, 0, 0] == 5.0


def test_fk_matches_numpy_reference_on_small_file(small_file):
    m = bvh.read(small_file)
    got = m.positions()
    assert got.dtype == np.float32 and got.shape == (3, 3, 3)
    np.testing.assert_allclose(got, reference_positions(m), atol=1e-4)
    got_e = m.positions(end_sites=True)
    assert got_e.shape == (3, 4, 3)
    np.testing.assert_allclose(got_e, reference_positions(m, True), atol=1e-4)
    # frame 1 is the rest pose: Chest straight above, End Site 5 higher,
    # Leg's position channels (0, 0) replace its OFFSET x and y (2, -1)
    np.testing.assert_allclose(got_e[1], [[0, 0, 0], [0, 10, 0], [0, 0, 0], [0, 15, 0]],
                               atol=1e-6)


def test_fk_matches_reference_on_random_skeletons():
    rng = np.random.default_rng(7)
    names_all = bvh.CHANNEL_NAMES
    for trial in range(5):
        J = int(rng.integers(2, 12))
        parents = [-1] + [int(rng.integers(0, j)) for j in range(1, J)]
        # make the order depth-first so the motion could also be written
        channels = []
        for j in range(J):
            k = int(rng.integers(0, 7))
            channels.append(tuple(rng.permutation(names_all)[:k].tolist()))
        C = sum(len(c) for c in channels)
        F = 17
        values = rng.uniform(-180, 180, size=(F, C)).astype(np.float32)
        offsets = rng.uniform(-20, 20, size=(J, 3)).astype(np.float32)
        E = int(rng.integers(0, 4))
        m = bvh.Motion.from_arrays([f"j{j}" for j in range(J)], parents, offsets, channels,
                                   1 / 60, values, rng.integers(0, J, E),
                                   rng.uniform(-5, 5, (E, 3)))
        np.testing.assert_allclose(m.positions(end_sites=True), reference_positions(m, True),
                                   atol=2e-3, err_msg=f"trial {trial}")


def test_round_trip_small(small_file, tmp_path):
    m = bvh.read(small_file)
    out = tmp_path / "out.bvh"
    bvh.write(out, m)
    r = bvh.read(out)
    assert r.joint_names == m.joint_names
    assert r.parents.tolist() == m.parents.tolist()
    assert r.channels == m.channels
    assert np.array_equal(r.offsets, m.offsets)
    assert np.array_equal(r.end_site_parents, m.end_site_parents)
    assert np.array_equal(r.end_site_offsets, m.end_site_offsets)
    assert r.frame_time == m.frame_time
    assert np.array_equal(r.values, m.values)


def test_write_precision(tmp_path):
    vals = np.array([[1.23456789, -0.000123, 1000.5]], np.float32)
    m = bvh.Motion.from_arrays(["R"], [-1], [[0, 0, 0]],
                               [("Xposition", "Yposition", "Zposition")], 1 / 30, vals)
    for prec, tol in [(0, 0.5), (2, 0.005), (6, 5e-7), (9, 1e-6)]:
        p = tmp_path / f"p{prec}.bvh"
        bvh.write(p, m, precision=prec)
        r = bvh.read(p)
        np.testing.assert_allclose(r.values, vals, rtol=0, atol=tol + 1e-7)
    text = (tmp_path / "p2.bvh").read_text()
    assert "1.23 -0.00 1000.50" in text or "1.23 0.00 1000.50" in text
    with pytest.raises(ValueError, match="precision 12"):
        bvh.write(tmp_path / "bad.bvh", m, precision=12)


def test_write_is_atomic(tmp_path):
    path = tmp_path / "keep.bvh"
    path.write_text("old")
    vals = np.array([[1.0, np.nan, 3.0]], np.float32)
    m = bvh.Motion.from_arrays(["R"], [-1], [[0, 0, 0]],
                               [("Xposition", "Yposition", "Zposition")], 0.1, vals)
    with pytest.raises(ValueError, match="frame 0, channel 1 is not finite"):
        bvh.write(path, m)
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.bvh"]  # no temporary left
    m.values[0, 1] = 2.0
    with pytest.raises(OSError, match="cannot create a temporary file"):
        bvh.write(tmp_path / "missing" / "x.bvh", m)


def test_unicode_names_round_trip(tmp_path):
    m = bvh.Motion.from_arrays(["Hüfte", "Brust Mitte"], [-1, 0], np.zeros((2, 3)),
                               [("Yrotation",), ()], 0.5, np.array([[12.5]], np.float32),
                               [1], [[0, 3, 0]])
    bvh.write(tmp_path / "u.bvh", m)
    r = bvh.read(tmp_path / "u.bvh")
    assert r.joint_names == ["Hüfte", "Brust Mitte"]
    assert r.channels == [("Yrotation",), ()]
    assert r.end_site_offsets.tolist() == [[0.0, 3.0, 0.0]]


def test_from_arrays_validates():
    ok = dict(joint_names=["A", "B"], parents=[-1, 0], offsets=np.zeros((2, 3)),
              channels=[("Xposition",), ("Zrotation",)], frame_time=0.1,
              values=np.zeros((4, 2), np.float32))
    m = bvh.Motion.from_arrays(**ok)
    assert m.path is None and m.n_frames == 4 and m.positions().shape == (4, 2, 3)
    with pytest.raises(ValueError, match="parents"):
        bvh.Motion.from_arrays(**{**ok, "parents": [-1, 1]})
    with pytest.raises(ValueError, match="unknown channel 'Wrotation'"):
        bvh.Motion.from_arrays(**{**ok, "channels": [("Xposition",), ("Wrotation",)]})
    with pytest.raises(ValueError, match="twice"):
        bvh.Motion.from_arrays(**{**ok, "channels": [("Xposition",), ("Zrotation", "Zrotation")],
                                  "values": np.zeros((4, 3))})
    with pytest.raises(ValueError, match="values: shape"):
        bvh.Motion.from_arrays(**{**ok, "values": np.zeros((4, 3))})
    with pytest.raises(ValueError, match="frame_time"):
        bvh.Motion.from_arrays(**{**ok, "frame_time": 0})
    with pytest.raises(ValueError, match="end_site_parents"):
        bvh.Motion.from_arrays(**ok, end_site_parents=[5], end_site_offsets=[[0, 0, 0]])


def test_write_refuses_non_depth_first_order(tmp_path):
    m = bvh.Motion.from_arrays(["A", "B", "C", "D"], [-1, 0, 0, 1], np.zeros((4, 3)),
                               [(), (), (), ()], 0.1, np.zeros((1, 0), np.float32))
    with pytest.raises(ValueError, match="depth-first"):
        bvh.write(tmp_path / "x.bvh", m)


def test_over_a_million_frames(tmp_path):
    F = 1_100_000
    i = np.arange(F, dtype=np.float32)
    vals = np.stack([i % 1000 * 0.25, -(i % 7), np.full(F, 90.0, np.float32)], 1).astype(np.float32)
    m = bvh.Motion.from_arrays(["R", "C"], [-1, 0], [[0, 0, 0], [1, 0, 0]],
                               [("Xposition", "Yposition", "Zrotation"), ()], 1 / 120, vals)
    path = tmp_path / "long.bvh"
    bvh.write(path, m, precision=2)
    r = bvh.read(path)
    assert r.n_frames == F
    assert np.array_equal(r.values, vals)
    p = r.positions()
    assert p.shape == (F, 2, 3)
    # the child sits at (x, y, 0) + Rz(90) (1, 0, 0) = (x, y + 1, 0)
    np.testing.assert_allclose(p[-1, 1], [vals[-1, 0], vals[-1, 1] + 1, 0], atol=1e-5)


def test_concurrent_reads_agree(tmp_path):
    """Two threads read at once and both get the same, correct results (the GIL is
    released around the C work, and the reader keeps no shared state)."""
    path = tmp_path / "a.bvh"
    path.write_text(SMALL)
    results, errors = [], []

    def work():
        try:
            for _ in range(200):
                results.append(bvh.read(path).positions(end_sites=True)[2, 3].tolist())
        except Exception as exc:  # surfaced below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(results) == 400 and all(r == results[0] for r in results)


def test_zero_frames_and_zero_channels(tmp_path):
    p = tmp_path / "static.bvh"
    p.write_text("HIERARCHY\nROOT A\n{\n OFFSET 1 2 3\n JOINT B\n {\n  OFFSET 0 1 0\n }\n}\n"
                 "MOTION\nFrames: 0\nFrame Time: 0.1\n")
    m = bvh.read(p)
    assert m.values.shape == (0, 0) and m.channels == [(), ()]
    assert m.positions().shape == (0, 2, 3)
    m2 = bvh.Motion.from_arrays(m.joint_names, m.parents, m.offsets, m.channels, 0.1,
                                np.zeros((4, 0), np.float32))
    bvh.write(p, m2)
    r = bvh.read(p)
    assert r.n_frames == 4 and r.values.shape == (4, 0)
    np.testing.assert_allclose(r.positions()[3], [[1, 2, 3], [1, 3, 3]])


def test_zero_channels_cannot_declare_more_frames_than_lines(tmp_path):
    """A 100-byte file without channels must not make positions() allocate gigabytes."""
    p = tmp_path / "huge_static.bvh"
    p.write_text("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n JOINT B\n {\n  OFFSET 0 1 0\n }\n}\n"
                 "MOTION\nFrames: 200000000\nFrame Time: 0.1\n\n\n")
    with pytest.raises(bvh.BVHError, match=r"huge_static\.bvh:11: found Frames: 200000000, "
                       r"expected at most 3: a skeleton without channels still needs one"):
        bvh.read(p)


def test_limits_raise_bvh_error(tmp_path):
    p = tmp_path / "fan.bvh"
    joints = "".join(f"JOINT j{j}\n{{\nOFFSET 0 0 0\n}}\n" for j in range(10000))
    p.write_text("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\n" + joints + "}\nMOTION\nFrames: 0\n"
                 "Frame Time: 1\n")
    with pytest.raises(locostyle.BVHError, match=r"fan\.bvh:40001: found joint number 10001, "
                                                 r"expected at most 10000 joints"):
        bvh.read(p)


# ---- the real capture in ../shared/mocap --------------------------------------
def _some_files(mocap_dir, pattern, n):
    files = sorted(mocap_dir.glob(pattern))
    assert files, f"no {pattern} in {mocap_dir}"
    step = max(1, len(files) // n)
    return files[::step][:n]


def test_real_capture_reads(mocap_dir):
    for f in _some_files(mocap_dir, "*.bvh", 6):
        m = bvh.read(f)
        assert m.n_joints == 22 and m.n_channels == 132 and m.n_end_sites == 5
        assert m.joint_names[:2] == ["joint_Root", "Hips"]
        assert all(c == ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation",
                         "Yrotation") for c in m.channels)
        assert m.frame_time == pytest.approx(1 / 30, rel=1e-4)
        assert m.n_frames > 30 and np.isfinite(m.values).all()


def test_real_capture_fk_hips_above_ground(mocap_dir):
    for f in _some_files(mocap_dir, "*walk_normal*.bvh", 3):
        m = bvh.read(f)
        p = m.positions(end_sites=True)
        hips = p[:, m.joint_index("Hips")]
        toes = p[:, [m.joint_index("Toes_L"), m.joint_index("Toes_R")]]
        # the hips ride about 90 cm above the floor (y = 0); adding channels to
        # offsets instead of replacing them would put them near 185 cm
        assert 85.0 < hips[:, 1].mean() < 96.0, f.name
        assert 2.0 < toes[..., 1].min() < 8.0, f.name
        # the walker travels: several metres over the clip
        assert np.linalg.norm(hips[-1, [0, 2]] - hips[0, [0, 2]]) > 200.0
        np.testing.assert_allclose(p, reference_positions(m, True), atol=2e-3)


def test_real_capture_round_trip(mocap_dir, tmp_path):
    for f in _some_files(mocap_dir, "*.bvh", 3):
        m = bvh.read(f)
        out = tmp_path / f.name
        bvh.write(out, m, precision=6)
        r = bvh.read(out)
        assert r.joint_names == m.joint_names and r.channels == m.channels
        assert np.array_equal(r.parents, m.parents)
        # the capture has 6 decimals: values come back bit for bit
        assert np.array_equal(r.values, m.values), f.name
        np.testing.assert_allclose(r.offsets, m.offsets, atol=5e-7)
        assert r.frame_time == m.frame_time


def test_bvh_error_is_exported():
    assert issubclass(locostyle.BVHError, ValueError)
    assert bvh.BVHError is locostyle.BVHError
