"""Tests of locostyle.store: round trips, damaged files and atomic saving."""
import json
import os
import resource
import signal
import struct
import zlib

import numpy as np
import pytest

import locostyle
from locostyle import store


def small_tensors():
    return {
        "convae/w": np.arange(12, dtype=np.float32).reshape(3, 4) * 0.5,
        "convae/b": np.array([1e-8, -3.5e6], dtype=np.float32),
        "ids": np.array([[1, -2], [2**31 - 1, -(2**31)]], dtype=np.int32),
        "mask": np.array([0, 1, 255], dtype=np.uint8),
    }


def test_round_trip_keeps_values_shapes_dtypes_and_metadata(tmp_path):
    path = tmp_path / "m.lss"
    meta = {"kind": "convae", "style": "fière", "shape": [60, 66], "nested": {"a": 1.5}}
    store.save(path, small_tensors(), meta)
    tensors, got = store.load(path)
    assert got == meta
    assert list(tensors) == list(small_tensors())
    for name, arr in small_tensors().items():
        assert tensors[name].dtype == arr.dtype
        assert tensors[name].shape == arr.shape
        np.testing.assert_array_equal(tensors[name], arr)
    tensors["convae/w"][0, 0] = 7.0  # loaded arrays are writable copies
    assert tensors["convae/w"][0, 0] == 7.0


def test_conversions_scalars_and_empty_arrays(tmp_path):
    path = tmp_path / "c.lss"
    store.save(path, {"f64": np.ones((2, 2)), "i64": np.arange(3), "b": np.array([True, False]),
                      "scalar": np.float32(2.5), "empty": np.zeros((0, 5), np.float32),
                      "strided": np.arange(20, dtype=np.float32).reshape(4, 5)[:, ::2]}, {})
    t, meta = store.load(path)
    assert meta == {}
    assert t["f64"].dtype == np.float32 and t["i64"].dtype == np.int32 and t["b"].dtype == np.uint8
    assert t["scalar"].shape == () and float(t["scalar"]) == 2.5
    assert t["empty"].shape == (0, 5)
    np.testing.assert_array_equal(t["strided"], np.arange(20).reshape(4, 5)[:, ::2])
    with pytest.raises(ValueError, match="int32"):
        store.save(path, {"big": np.array([2**40])}, {})
    with pytest.raises(ValueError, match="complex"):
        store.save(path, {"z": np.ones(2, np.complex64)}, {})


def test_many_prefixed_entries(tmp_path):
    path = tmp_path / "lib.lss"
    tensors = {f"vae/style{i // 6}/prim{i % 6}/w": np.full((2,), i, np.float32) for i in range(1200)}
    store.save(path, tensors, {"styles": 200})
    t, _ = store.load(path)
    assert len(t) == 1200
    sub = store.with_prefix(t, "vae/style17/")
    assert sorted(sub) == [f"prim{k}/w" for k in range(6)]
    assert sub["prim3/w"][0] == 17 * 6 + 3


def test_truncation_at_every_byte_gives_model_error(tmp_path):
    path = tmp_path / "src.lss"
    store.save(path, small_tensors(), {"kind": "test"})
    data = path.read_bytes()
    cut = tmp_path / "cut.lss"
    for n in range(len(data)):
        cut.write_bytes(data[:n])
        with pytest.raises(locostyle.ModelError) as info:
            store.load(cut)
        assert "cut.lss" in str(info.value)
        assert ("truncated" in str(info.value)) or ("empty" in str(info.value)), (n, str(info.value))
    assert issubclass(locostyle.ModelError, ValueError)


def test_cut_inside_an_entry_names_it(tmp_path):
    path = tmp_path / "src.lss"
    store.save(path, {"first": np.zeros(100, np.float32), "second": np.ones(100, np.float32)}, {})
    data = path.read_bytes()
    (tmp_path / "cut.lss").write_bytes(data[: len(data) - 100])
    with pytest.raises(locostyle.ModelError, match=r"entry 'second' is truncated at byte \d+"):
        store.load(tmp_path / "cut.lss")


def test_flipped_bytes_give_model_error(tmp_path):
    path = tmp_path / "src.lss"
    store.save(path, small_tensors(), {"kind": "test"})
    data = bytearray(path.read_bytes())
    bad = tmp_path / "bad.lss"
    for i in range(len(data)):
        for bit in (0x01, 0x80):
            data[i] ^= bit
            bad.write_bytes(bytes(data))
            data[i] ^= bit
            with pytest.raises(locostyle.ModelError):
                store.load(bad)
    # a flip in an entry's data names the entry
    pos = bytes(data).find(small_tensors()["convae/b"].tobytes())
    data[pos + 1] ^= 0x04
    bad.write_bytes(bytes(data))
    with pytest.raises(locostyle.ModelError, match="checksum mismatch in entry 'convae/b'"):
        store.load(bad)


def test_empty_file_directory_missing_and_foreign_file(tmp_path):
    (tmp_path / "empty.lss").write_bytes(b"")
    with pytest.raises(locostyle.ModelError, match=r"empty\.lss' is empty"):
        store.load(tmp_path / "empty.lss")
    with pytest.raises(OSError, match="is a directory"):
        store.load(tmp_path)
    with pytest.raises(OSError, match="nothere.lss"):
        store.load(tmp_path / "nothere.lss")
    (tmp_path / "walk.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    with pytest.raises(locostyle.ModelError, match="bad magic"):
        store.load(tmp_path / "walk.bvh")


def _patch_header(data: bytearray, offset: int, fmt: str, value) -> None:
    struct.pack_into(fmt, data, offset, value)
    struct.pack_into("<I", data, 68, zlib.crc32(bytes(data[:68])))


def test_wrong_version_is_named(tmp_path):
    path = tmp_path / "v.lss"
    store.save(path, small_tensors(), {})
    data = bytearray(path.read_bytes())
    # float32/int32/uint8 only: written as version 1, readable by older builds
    assert data[:8] == b"LSSTORE\0" and struct.unpack_from("<I", data, 8)[0] == 1
    _patch_header(data, 8, "<I", 9)
    path.write_bytes(bytes(data))
    with pytest.raises(locostyle.ModelError, match="unsupported format version 9"):
        store.load(path)


def test_huge_declared_size_is_rejected_without_allocating(tmp_path):
    path = tmp_path / "h.lss"
    store.save(path, small_tensors(), {})
    data = bytearray(path.read_bytes())
    _patch_header(data, 24, "<Q", 2**62)  # table size
    path.write_bytes(bytes(data))
    with pytest.raises(locostyle.ModelError, match="inconsistent header"):
        store.load(path)


def test_file_checksum_is_crc32_of_the_content(tmp_path):
    path = tmp_path / "k.lss"
    store.save(path, small_tensors(), {"a": 1})
    data = path.read_bytes()
    assert data[-4:] == b"LSND"
    assert struct.unpack("<I", data[-8:-4])[0] == zlib.crc32(data[:-8])


def test_failed_save_leaves_the_old_file(tmp_path):
    path = tmp_path / "model.lss"
    store.save(path, small_tensors(), {"version": "old"})
    before = path.read_bytes()
    old_limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    old_handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        # a file size limit makes the write fail part way, as a full disk would
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, old_limit[1]))
        with pytest.raises(OSError, match="model.lss"):
            store.save(path, {"big": np.zeros(100_000, np.float32)}, {"version": "new"})
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, old_limit)
        signal.signal(signal.SIGXFSZ, old_handler)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.lss"]  # no temporary left
    # an unserialisable metadata value fails before anything is written
    with pytest.raises(TypeError):
        store.save(path, {"a": np.zeros(1)}, {"bad": object()})
    assert path.read_bytes() == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only folders")
def test_save_into_read_only_folder_fails_cleanly(tmp_path):
    path = tmp_path / "ro.lss"
    store.save(path, small_tensors(), {"v": 1})
    before = path.read_bytes()
    tmp_path.chmod(0o555)
    try:
        with pytest.raises(OSError):
            store.save(path, small_tensors(), {"v": 2})
    finally:
        tmp_path.chmod(0o755)
    assert path.read_bytes() == before


def test_save_replaces_atomically_and_keeps_mode(tmp_path):
    path = tmp_path / "m.lss"
    store.save(path, {"a": np.zeros(3, np.float32)}, {"v": 1})
    path.chmod(0o640)
    store.save(path, {"a": np.ones(3, np.float32)}, {"v": 2})
    t, meta = store.load(path)
    assert meta == {"v": 2} and t["a"].tolist() == [1, 1, 1]
    assert (path.stat().st_mode & 0o777) == 0o640


def test_bad_names_and_non_json_metadata(tmp_path):
    with pytest.raises(ValueError, match="empty name"):
        store.save(tmp_path / "n.lss", {"": np.zeros(1)}, {})
    with pytest.raises(TypeError):
        store.save(tmp_path / "n.lss", {3: np.zeros(1)}, {})
    # metadata written by the native layer that is not JSON is reported as a ModelError
    from locostyle import _native

    _native.store_save(str(tmp_path / "j.lss"), [], "not json {")
    with pytest.raises(locostyle.ModelError, match="not valid JSON"):
        store.load(tmp_path / "j.lss")
    assert json.loads(json.dumps({"ok": 1})) == {"ok": 1}


def test_16bit_tensors_round_trip_as_version_2(tmp_path):
    path = tmp_path / "half.lss"
    rng = np.random.default_rng(3)
    w = rng.standard_normal((7, 33)).astype(np.float32)
    h = rng.standard_normal(100).astype(np.float16)
    store.save(path, {"w": store.BFloat16(w), "h": h, "f": w}, {"k": 1})
    assert struct.unpack_from("<I", path.read_bytes(), 8)[0] == 2 == store.FORMAT_VERSION
    stored = {}
    t, meta = store.load(path, stored=stored)
    assert stored == {"w": ("bfloat16", w.size * 2), "h": ("float16", 200), "f": ("float32", w.size * 4)}
    assert t["w"].dtype == np.float32 and t["w"].shape == w.shape
    # bfloat16: 8 significant bits, rounded to nearest
    np.testing.assert_allclose(t["w"], w, rtol=2.0 ** -8, atol=0)
    assert not np.array_equal(t["w"], w)
    np.testing.assert_array_equal(t["h"], h.astype(np.float32))
    np.testing.assert_array_equal(t["f"], w)
    raw, _ = store.load(path, widen=False)
    assert raw["h"].dtype == np.float16 and raw["w"].dtype == np.uint16
    np.testing.assert_array_equal(store.bf16_to_float32(raw["w"]), t["w"])


def test_bf16_rounding_is_nearest_even():
    x = np.array([1.0, 1.0 + 2.0 ** -8, 1.0 + 3 * 2.0 ** -8, -2.5, np.inf, 3e38], np.float32)
    back = store.bf16_to_float32(store.float32_to_bf16(x))
    # halfway cases go to the even neighbour: 1 + 2^-8 -> 1, 1 + 3 * 2^-8 -> 1 + 2^-6
    np.testing.assert_array_equal(back[:5], [1.0, 1.0, 1.0 + 2.0 ** -6, -2.5, np.inf])
    assert abs(back[5] - 3e38) / 3e38 < 2.0 ** -8
    assert np.isnan(store.bf16_to_float32(store.float32_to_bf16(np.array([np.nan], np.float32))))[0]


def test_loaded_tensors_are_views_of_one_buffer(tmp_path):
    path = tmp_path / "views.lss"
    store.save(path, {"a": np.arange(10, dtype=np.float32), "b": np.arange(5, dtype=np.int32)}, {})
    t, _ = store.load(path)
    def owner(arr):
        b = arr
        while isinstance(b, np.ndarray):
            b = b.base
        return b.obj if isinstance(b, memoryview) else b
    base_a, base_b = owner(t["a"]), owner(t["b"])
    assert base_a is base_b and type(base_a).__name__ == "StoreData"
    t["a"][0] = 5.0   # writable, and only this tensor changes
    assert t["a"][0] == 5.0 and t["b"][0] == 0
    del t, base_a, base_b   # the buffer lives as long as its views, then is freed


def test_large_store_loads_fast(tmp_path):
    """Checksums no longer dominate loading (slice-by-8 CRC, each byte once):
    100 MB in well under a second."""
    import time
    path = tmp_path / "big.lss"
    big = np.random.default_rng(0).standard_normal(25_000_000).astype(np.float32)
    store.save(path, {"big": big, "half": big[:1000].astype(np.float16)}, {})
    best = 1e9
    for _ in range(3):
        t0 = time.perf_counter()
        t, _ = store.load(path)
        best = min(best, time.perf_counter() - t0)
    np.testing.assert_array_equal(t["big"], big)
    assert best < 0.5, f"100 MB store loaded in {best:.2f} s"


def test_16bit_conversions_agree_with_numpy_in_scalar_and_vector_code():
    """float16 rounding in C (AVX-512 for blocks of 16, scalar for the rest) is numpy's,
    bit for bit, on edge values (overflow, subnormals, halfway cases) and random ones."""
    edge = np.array([0.0, -0.0, 65504, 65519.99, 65520, 1e5, -1e5, np.inf, -np.inf, 2 ** -24,
                     2 ** -25, 2 ** -25 * 1.0001, 3 * 2 ** -26, 6.1e-5, 5.96e-8, 1 + 2 ** -11,
                     1 + 3 * 2 ** -11, 2 ** -14 * (1 - 2 ** -12)], np.float32)
    rng = np.random.default_rng(1)
    rand = (rng.standard_normal(5000) * 10.0 ** rng.uniform(-9, 5, 5000)).astype(np.float32)
    with np.errstate(over="ignore"):
        for x in [edge, rand, np.tile(edge, 4)]:
            ref = x.astype(np.float16).view(np.uint16)
            assert np.array_equal(store.float32_to_float16(x).view(np.uint16), ref)
            for v in x[:40]:   # one value at a time: the scalar code
                one = np.array([v], np.float32)
                assert store.float32_to_float16(one).view(np.uint16)[0] == one.astype(np.float16).view(np.uint16)[0], v
    every = np.arange(65536, dtype=np.uint32).astype(np.uint16).view(np.float16)
    wide, ref = store.float16_to_float32(every), every.astype(np.float32)
    ok = np.isnan(ref) | (wide.view(np.uint32) == ref.view(np.uint32))
    assert ok.all() and np.array_equal(np.isnan(wide), np.isnan(ref))
