"""Hardening of the file readers seen from Python: the fuzz regression inputs, resource
caps (a BVH claiming 10^12 frames, a store claiming a 1 TB tensor), random damage to the
fuzz seed corpora (only BVHError / ModelError may come out of the binding), and style
libraries whose metadata has the wrong types."""
import copy
import random
import zlib
from pathlib import Path

import numpy as np
import pytest

import locostyle
from locostyle import bvh, model_file, nn, store
from locostyle.library import Library

ROOT = Path(__file__).resolve().parent.parent
REGRESSIONS = ROOT / "tests" / "fuzz_regressions"
SEEDS = ROOT / "fuzz" / "corpus"


def _regression_files(ext):
    return sorted(REGRESSIONS.glob(f"*.{ext}"))


@pytest.mark.parametrize("path", _regression_files("bvh"), ids=lambda p: p.name)
def test_bvh_fuzz_regressions_read_cleanly(path):
    """Each input either reads (and FK runs) or raises BVHError naming the file."""
    try:
        m = bvh.read(path)
    except locostyle.BVHError as exc:
        assert str(exc).startswith(f"{path}:")
        return
    pos = m.positions(end_sites=True)
    assert pos.shape[0] == m.n_frames and np.all(np.isfinite(pos))


@pytest.mark.parametrize("path", _regression_files("lss"), ids=lambda p: p.name)
def test_store_fuzz_regressions_raise_model_error(path):
    for load in (store.load, model_file.load, Library.load):
        with pytest.raises(locostyle.ModelError, match=path.name):
            load(path)


def test_a_name_the_reader_keeps_but_the_writer_refuses(tmp_path):
    m = bvh.read(REGRESSIONS / "bvh_name_with_formfeed.bvh")
    assert m.joint_names == ["Hips\x0c Left"]
    with pytest.raises(ValueError, match="name of joint 0 .*control characters"):
        bvh.write(tmp_path / "out.bvh", m)
    assert list(tmp_path.iterdir()) == []


def test_there_are_regression_inputs():
    assert _regression_files("bvh") or _regression_files("lss")


# ---- resource caps ----------------------------------------------------------------------


def test_bvh_claiming_a_trillion_frames_is_refused_before_allocating(tmp_path):
    p = tmp_path / "tera.bvh"
    p.write_text("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 3 Xposition Yposition Zposition\n}\n"
                 "MOTION\nFrames: 1000000000000\nFrame Time: 0.01\n0 0 0\n")
    with pytest.raises(locostyle.BVHError,
                       match=rf"^{p}:8: found Frames: 1000000000000, expected at most \d+: the motion "
                             "block is truncated or the count is wrong"):
        bvh.read(p)
    # no channels: the text is no bound, the frame cap is
    p.write_text("HIERARCHY\nROOT R\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\n"
                 "MOTION\nFrames: 1000000000000\nFrame Time: 0.01\n")
    with pytest.raises(locostyle.BVHError,
                       match=rf"^{p}:8: found Frames: 1000000000000, expected at most 200000000$"):
        bvh.read(p)


def test_bvh_joint_cap(tmp_path):
    body = "".join(f"JOINT j{i}\n{{\nOFFSET 0 0 0\n}}\n" for i in range(10000))
    p = tmp_path / "joints.bvh"
    p.write_text(f"HIERARCHY\nROOT R\n{{\nOFFSET 0 0 0\n{body}}}\nMOTION\nFrames: 0\nFrame Time: 1\n")
    with pytest.raises(locostyle.BVHError, match="found joint number 10001, expected at most 10000 joints"):
        bvh.read(p)


def _fix_crcs(b: bytearray) -> bytearray:
    """Recompute table, header and whole-file CRCs of a one-entry store (a crafted file)."""
    table_size = int.from_bytes(b[24:32], "little")
    b[60:64] = zlib.crc32(bytes(b[72:72 + table_size])).to_bytes(4, "little")
    b[68:72] = zlib.crc32(bytes(b[:68])).to_bytes(4, "little")
    b[-8:-4] = zlib.crc32(bytes(b[:-8])).to_bytes(4, "little")
    return b


def test_store_claiming_a_terabyte_tensor_is_refused_before_allocating(tmp_path):
    p = tmp_path / "tera.lss"
    store.save(p, {"w": np.arange(4, dtype=np.float32)}, {})
    b = bytearray(p.read_bytes())
    tb = 1 << 40
    b[72 + 24:72 + 32] = tb.to_bytes(8, "little")          # nbytes of entry 'w'
    b[72 + 32:72 + 40] = (tb // 4).to_bytes(8, "little")   # its shape
    p.write_bytes(bytes(_fix_crcs(b)))
    with pytest.raises(locostyle.ModelError, match=r"tera\.lss.*entry 'w'"):
        store.load(p)
    store.save(p, {"w": np.arange(4, dtype=np.float32)}, {})
    b = bytearray(p.read_bytes())
    b[48:56] = tb.to_bytes(8, "little")                      # file_size
    p.write_bytes(bytes(_fix_crcs(b)))
    with pytest.raises(locostyle.ModelError, match=r"is truncated at byte \d+ \(the header says it has 1099511627776 bytes\)"):
        store.load(p)


# ---- random damage through the binding ------------------------------------------------


def _mutate(data: bytes, rng: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(4)
        if op == 0 and b:
            b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 1 and b:
            del b[rng.randrange(len(b)):][: rng.randint(1, 16)]
        elif op == 2:
            at = rng.randrange(len(b) + 1)
            b[at:at] = bytes(rng.choice([b" ", b"\n", b"{", b"}", b"-", b"9", b"\x00", b"\xff", b"e"]))
        elif b:
            b = b[: rng.randrange(len(b))]
    return bytes(b)


def test_random_damage_to_bvh_seeds_only_raises_bvh_error(tmp_path):
    rng = random.Random(2024)
    seeds = sorted((SEEDS / "bvh").glob("*.bvh"))
    assert seeds
    counts = {"ok": 0, "error": 0}
    for i in range(400):
        data = _mutate(rng.choice(seeds).read_bytes(), rng)
        p = tmp_path / "m.bvh"
        p.write_bytes(data)
        try:
            m = bvh.read(p)
        except locostyle.BVHError as exc:
            assert str(exc).startswith(str(p)), str(exc)
            counts["error"] += 1
            continue
        counts["ok"] += 1
        assert np.all(np.isfinite(m.values))
        pos = m.positions()
        assert pos.shape == (m.n_frames, m.n_joints, 3)
        assert len(m.joint_names) == m.n_joints and all(isinstance(n, str) for n in m.joint_names)
    assert counts["error"] > 100 and counts["ok"] > 10, counts


def test_random_damage_to_store_files_only_raises_model_error(tmp_path):
    rng = random.Random(7)
    v = nn.VAE(input_dim=8, hidden=(6,), latent=2, seed=0)
    good = tmp_path / "good.lsm"
    model_file.save(good, v, mean=np.zeros(8, np.float32), std=np.ones(8, np.float32))
    seeds = [good.read_bytes()] + [p.read_bytes()[1:] for p in sorted((SEEDS / "store").glob("*.lss"))]
    for i in range(300):
        data = _mutate(rng.choice(seeds), rng)
        fix = rng.random() < 0.5 and len(data) >= 80
        if fix:  # the checksums recomputed: the structural checks must catch it
            try:
                data = bytes(_fix_crcs(bytearray(data)))
            except (ValueError, OverflowError):
                pass
        p = tmp_path / "m.lsm"
        p.write_bytes(data)
        for load in (store.load, model_file.load):
            try:
                load(p)
            except locostyle.ModelError as exc:
                assert "m.lsm" in str(exc)


# ---- style library metadata with the wrong types --------------------------------------


@pytest.fixture(scope="module")
def tiny_library(tmp_path_factory):
    import sys
    from locostyle import training
    d = tmp_path_factory.mktemp("hardening_lib")
    sys.path.insert(0, str(ROOT / "samples"))
    try:
        import generate
    finally:
        sys.path.pop(0)
    files = [str(p) for p in generate.generate(d, neutral=3, examples=0, verbose=False)]
    path = d / "tiny.lib"
    training.train_library(files, str(path),
                           settings=training.TrainSettings.tiny(epochs_ae=1, epochs_vae=1))
    return path


@pytest.mark.parametrize("field,value", [
    ("primitives", []), ("styles", []), ("graphs", []), ("skeleton", []), ("vae", []),
    ("frame_time", "x"), ("timings", 3), ("training_files", 5), ("primitives", {"walk_x": 1}),
    ("settings", [1, 2]), ("settings", "paper"), ("timings", []), ("training_files", "a.bvh"),
    ("training_files", [3]),
])
def test_library_with_wrongly_typed_metadata_raises_model_error(tiny_library, tmp_path, field, value):
    """Regression (fix in library.py): a list where a dict belongs raised AttributeError."""
    tensors, meta = store.load(tiny_library)
    meta = copy.deepcopy(meta)
    meta[field] = value
    p = tmp_path / "typed.lib"
    store.save(p, tensors, meta)
    with pytest.raises(locostyle.ModelError, match=r"typed\.lib"):
        Library.load(p)


@pytest.mark.parametrize("value", ["abc", {"a": 1}, ["x"]])
def test_library_with_a_wrongly_typed_primitive_history_raises_model_error(tiny_library, tmp_path, value):
    """Regression: a string history was read as a list of its characters."""
    tensors, meta = store.load(tiny_library)
    meta = copy.deepcopy(meta)
    name = next(iter(meta["primitives"]))
    meta["primitives"][name]["history"] = value
    p = tmp_path / "hist.lib"
    store.save(p, tensors, meta)
    with pytest.raises(locostyle.ModelError, match=r"hist\.lib.*(history|malformed)"):
        Library.load(p)


@pytest.mark.parametrize("kind,config", [
    ("vae", {"input_dim": 1 << 24, "hidden": [65536], "latent": 4}),
    ("convae", {"channels": 4096, "filters": 8192, "kernel": 255, "window": 60, "dropout": 0.0}),
])
def test_model_file_with_a_huge_config_is_refused_before_building(tmp_path, kind, config):
    """Regression (fix in model_file.py): a 1 KB model file whose config asks for ~10^12
    parameters made loading allocate them (MemoryError, or gigabytes in a Blender session)
    before noticing that the file holds 10 values."""
    meta = {"format_version": model_file.FORMAT_VERSION, "kind": kind, "config": config,
            "num_params": 10, "style": "neutral", "skeleton_fingerprint": None, "training": {}}
    p = tmp_path / "huge.lsm"
    store.save(p, {"params": np.zeros(10, np.float32)}, {model_file.META_KEY: meta})
    with pytest.raises(locostyle.ModelError,
                       match=r"huge\.lsm'.*needs at least \d+ parameters but tensor 'params' holds 10"):
        model_file.load(p)


@pytest.mark.parametrize("which", ["vae", "convae"])
def test_library_with_a_huge_model_config_is_refused_before_building(tiny_library, tmp_path, which):
    """Regression (fix in library.py): the library's models are built from its metadata's
    sizes on first use; sizes asking for ~10^12 parameters were allocated (MemoryError)
    before the parameter count was compared."""
    tensors, meta = store.load(tiny_library)
    meta = copy.deepcopy(meta)
    if which == "vae":
        meta["vae"] = {"input_dim": 1 << 24, "hidden": [65536], "latent": 4}
    else:
        meta["convae"] = dict(meta["convae"], filters=8192, kernel=255)
    p = tmp_path / "huge.lib"
    store.save(p, tensors, meta)
    with pytest.raises(locostyle.ModelError, match=r"sizes need at least \d+ parameters but it holds"):
        lib = Library.load(p)
        if which == "vae":
            lib.vae(lib.primitive_names()[0])
        else:
            lib.convae()


def _json_paths(obj, prefix=()):
    """Every key path of a JSON tree (the first two items of lists)."""
    if prefix:
        yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _json_paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj[:2]):
            yield from _json_paths(v, prefix + (i,))


def test_library_metadata_with_any_field_of_the_wrong_type_loads_or_raises_model_error(
        tiny_library, tmp_path):
    """Fields of a real library's metadata (40 drawn at random and convae.channels) replaced
    by None, a list, a string or a negative number: Library.load gives a Library or
    ModelError, never another exception.
    (Regression, fix in library.py: convae.channels of the wrong type raised TypeError.)"""
    import os
    import tempfile
    tensors, meta = store.load(tiny_library)
    # hundreds of fsynced saves: in RAM (tmpfs) where there is one
    shm = "/dev/shm" if os.access("/dev/shm", os.W_OK) else None
    folder = Path(tempfile.mkdtemp(dir=shm)) if shm else tmp_path
    p = folder / "typed.lib"
    outcomes = {"loaded": 0, "ModelError": 0}
    paths = list(_json_paths(meta))
    chosen = [("convae", "channels")] + random.Random(11).sample(paths, min(40, len(paths)))
    for k, path in enumerate(chosen):
        for value in ((None, "x") if k % 2 else ([], -1)):
            m = copy.deepcopy(meta)
            node = m
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] = value
            store.save(p, tensors, m)
            try:
                Library.load(p)
                outcomes["loaded"] += 1
            except locostyle.ModelError as exc:
                assert "typed.lib" in str(exc)
                outcomes["ModelError"] += 1
    if shm:
        p.unlink(missing_ok=True)
        folder.rmdir()
    assert outcomes["ModelError"] > 20, outcomes
