"""The README's bad-input tables (section `errors`) are true: every row is rebuilt here as a
real damaged file and the message a user sees is compared with the documented one.

A row without a builder below fails (a new row needs its test).  In a documented message
`F` stands for the file's path, `...` for an elided part, and for the model/library table
the numbers are those of the documented example file (they are matched as any number);
the BVH table's line numbers are those of `GOOD` in tests/test_bvh_errors.py and are
matched exactly.  Backticked text after the first message of a row (other tokens, a
second message) is checked against its own file too."""
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

import locostyle
from locostyle import bvh, model_file, nn, store
from locostyle.library import Library

ROOT = Path(__file__).resolve().parent.parent


def _load_good():
    spec = importlib.util.spec_from_file_location("bvh_errors_cases", ROOT / "tests" / "test_bvh_errors.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.GOOD, mod.LAST


GOOD, LAST = _load_good()


def readme_tables():
    """{table heading: [(problem, [backticked spans of the message cell])]} of the errors section."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"<!-- section: errors -->(.*?)<!-- /section: errors -->", text, re.S)
    assert m, "README.md has no errors section"
    tables, heading = {}, None
    for line in m.group(1).splitlines():
        if line.startswith("### "):
            heading = line[4:].strip()
        elif line.startswith("|") and not line.startswith("|---") and heading:
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) < 2 or cells[0] == "problem":
                continue
            # a '|' inside backticks would split a cell: join the message cells back
            problem, message = cells[0], "|".join(cells[1:])
            spans = re.findall(r"`([^`]*)`", message)
            tables.setdefault(heading, []).append((problem, spans))
    return tables


def _pattern(span: str, path: str, any_number: bool) -> str:
    """A documented message -> regular expression for the real one."""
    exc = re.match(r"^(\w+Error): ", span)
    if exc:
        span = span[exc.end():]
    out = re.escape(span)
    out = out.replace(re.escape("..."), ".*")
    out = re.sub(r"\bLINE\b", r"\\d+", out)
    out = re.sub(r"(?<![\w'])N(?![\w'])", r"\\d+", out)
    if any_number:
        out = re.sub(r"\d+", r"\\d+", out)
    out = re.sub(r"(?<![\w\\])F(?![\w])", lambda _: re.escape(path), out)
    return out


# ---------------------------------------------------------------------------------------
# malformed BVH files: edits of GOOD (tests/test_bvh_errors.py)

def _edit(old, new):
    return lambda: GOOD.replace(old, new, 1) if old in GOOD else pytest.fail(f"{old!r} not in GOOD")


def _many_joints():
    body = "".join(f"JOINT j{i}\n{{\nOFFSET 0 0 0\n}}\n" for i in range(10000))
    return f"HIERARCHY\nROOT R\n{{\nOFFSET 0 0 0\n{body}}}\nMOTION\nFrames: 0\nFrame Time: 1\n"


BVH_ROWS = {
    "empty file": [lambda: ""],
    "not a BVH": [_edit("HIERARCHY", "HIERARCHIE")],
    "motion block cut inside a frame": [_edit(LAST, "1.500000 -2.250000 30.0")],
    "motion block cut between frames": [_edit(LAST, "")],
    "too many values on a line": [_edit(LAST, LAST[:-1] + " 10\n")],
    "too few values on a line": [_edit(LAST, "1.5 -2.25 30.0 0.4 5.0 0.5 7.0 8.0\n")],
    "empty line inside the motion block": [_edit("Frame Time: 0.5\n", "Frame Time: 0.5\n\n")],
    "not a number": [_edit(LAST, LAST.replace("30.0", t)) for t in ("thirty", "4,5", "0x10", "3e")],
    "NaN or infinity": [_edit(LAST, LAST.replace("30.0", "NaN"))],
    "beyond float range": [_edit(LAST, LAST.replace("30.0", "3e40"))],
    "unknown channel name": [_edit("Zrotation Xrotation Yrotation\n    End",
                                   "Zrotation Xrotation Qrotation\n    End")],
    "fewer channel names than the count": [_edit("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation")],
    "a channel twice": [_edit("Zrotation Xrotation Yrotation\n    End",
                              "Zrotation Xrotation Zrotation\n    End")],
    "channel count above 6": [_edit("CHANNELS 3", "CHANNELS 9")],
    "missing `}`": [_edit("  }\n}\nMOTION", "  }\nMOTION")],
    "extra `}`": [_edit("}\nMOTION", "}\n}\nMOTION")],
    "missing `{`": [_edit("JOINT Chest\n  {\n", "JOINT Chest\n")],
    "OFFSET with two numbers": [_edit("OFFSET 0 10 0", "OFFSET 0 10")],
    "joint without OFFSET": [_edit("    OFFSET 0 10 0\n", "")],
    "`End Sight`": [_edit("End Site", "End Sight")],
    "more frames of data than `Frames:`": [_edit("Frames: 2", "Frames: 1")],
    "`Frames:` larger than the data can hold": [_edit("Frames: 2", "Frames: 9")],
    "absurd size (`Frames: 1000000000000`)": [_edit("Frames: 2", "Frames: 1000000000000")],
    "negative or missing frame count": [_edit("Frames: 2", "Frames: -5")],
    "bad frame time": [_edit("Frame Time: 0.5", "Frame Time: fast")],
    # the memory cap needs more than 4 GB of motion text to be reached (the text bound comes
    # first): its message is checked against the source instead (None)
    "beyond the caps": [_many_joints, None],
}


def _bvh_rows():
    for heading, rows in readme_tables().items():
        if "BVH" in heading:
            yield from rows


@pytest.mark.parametrize("problem,spans", list(_bvh_rows()), ids=lambda v: v if isinstance(v, str) else "")
def test_readme_bvh_row_is_the_real_message(tmp_path, problem, spans):
    assert problem in BVH_ROWS, f"README row {problem!r} has no test in {__file__}"
    builders = BVH_ROWS[problem]
    assert len(spans) >= 1
    if len(builders) < len(spans):  # later spans of the row are tokens of the same message
        builders = builders + [None] * (len(spans) - len(builders))
    for i, (span, build) in enumerate(zip(spans, builders)):
        if build is None:
            src = (ROOT / "native" / "src" / "bvh_read.c").read_text()
            assert "expected at most %lld MiB" in src and "8192" in span
            continue
        path = tmp_path / f"case{i}.bvh"
        path.write_text(build())
        with pytest.raises(locostyle.BVHError) as info:
            bvh.read(path)
        msg = str(info.value)
        if i == 0 or span.startswith("F:"):
            assert re.fullmatch(_pattern(span, str(path), False), msg), (span, msg)
        else:
            assert re.search(_pattern(span, str(path), False), msg), (span, msg)


def test_readme_has_at_least_20_bvh_rows():
    assert len(list(_bvh_rows())) >= 20


# ---------------------------------------------------------------------------------------
# damaged model and library files

def _model(path, **kw):
    v = nn.VAE(input_dim=8, hidden=(6,), latent=2, seed=0)
    model_file.save(path, v, **kw)
    return path


def _bytes(path):
    return bytearray(Path(path).read_bytes())


def _header_crc(b):
    import zlib
    b[68:72] = (zlib.crc32(bytes(b[:68])) & 0xFFFFFFFF).to_bytes(4, "little")
    return b


def _u64(b, at):
    return int.from_bytes(b[at:at + 8], "little")


def _rewrite(path, data):
    Path(path).write_bytes(bytes(data))
    return path


def _cut(path, n):
    return _rewrite(path, _bytes(path)[:n])


def _flip(path, at):
    b = _bytes(path)
    b[at] ^= 0xFF
    return _rewrite(path, b)


def _store_meta(path, meta, params):
    store.save(path, {"params": params}, {model_file.META_KEY: meta})
    return path


def _meta_of(path):
    _, meta = store.load(path)
    return meta[model_file.META_KEY]


def m_empty(p):
    p.write_bytes(b"")
    return store.load, p


def m_folder(p):
    p.mkdir()
    return store.load, p


def m_missing(p):
    return store.load, p


def m_not_store(p):
    p.write_text(GOOD)
    return store.load, p


def m_newer(p):
    b = _bytes(_model(p))
    b[8:12] = (3).to_bytes(4, "little")
    return store.load, _rewrite(p, _header_crc(b))


def m_cut_header(p):
    return store.load, _cut(_model(p), 40)


def m_cut_table(p):
    _model(p)
    table_end = 72 + _u64(_bytes(p), 24)
    return store.load, _cut(p, table_end - 20)


def m_cut_tensor(p):
    _model(p)
    b = _bytes(p)
    entry = 72
    offset, nbytes = _u64(b, entry + 16), _u64(b, entry + 24)
    return store.load, _cut(p, offset + nbytes // 2)


def m_cut_end(p):
    return store.load, _cut(_model(p), len(_bytes(_model(p))) - 4)


def m_appended(p):
    return store.load, _rewrite(_model(p), _bytes(_model(p)) + b"\0\0")


def m_flip_header(p):
    return store.load, _flip(_model(p), 20)


def m_flip_table(p):
    _model(p)
    return store.load, _flip(p, 72 + 40)  # inside the name of the first entry


def m_flip_tensor(p):
    _model(p)
    b = _bytes(p)
    return store.load, _flip(p, _u64(b, 72 + 16) + 3)


def m_flip_meta(p):
    _model(p)
    b = _bytes(p)
    return store.load, _flip(p, _u64(b, 32) + 5)


def m_impossible(p):
    b = _bytes(_model(p))
    b[24:32] = (2**62).to_bytes(8, "little")  # table_size
    return store.load, _rewrite(p, _header_crc(b))


def m_no_model(p):
    store.save(p, {"x": np.zeros(3, np.float32)}, {"something": "else"})
    return model_file.load, p


def m_newer_model(p):
    meta = _meta_of(_model(p))
    meta["format_version"] = 2
    v = nn.VAE(input_dim=8, hidden=(6,), latent=2, seed=0)
    return model_file.load, _store_meta(p, meta, v.params.copy())


def m_other_kind(p):
    _model(p)
    return (lambda q: model_file.load(q, expect_kind="convae")), p


def m_skeleton(p):
    _model(p, skeleton_fingerprint="3f2a")
    return (lambda q: model_file.load(q, expect_fingerprint="9c41")), p


def m_params_count(p):
    meta = _meta_of(_model(p))
    return model_file.load, _store_meta(p, meta, np.zeros(meta["num_params"] - 1, np.float32))


def m_params_config(p):
    meta = _meta_of(_model(p))
    meta["num_params"] -= 1
    return model_file.load, _store_meta(p, meta, np.zeros(meta["num_params"], np.float32))


def m_nan(p):
    meta = _meta_of(_model(p))
    params = np.zeros(meta["num_params"], np.float32)
    params[3] = np.nan
    return model_file.load, _store_meta(p, meta, params)


def m_huge_config(p):
    meta = _meta_of(_model(p))
    meta["config"] = {"input_dim": 1 << 24, "hidden": [1], "latent": 2}
    meta["num_params"] = 10
    return model_file.load, _store_meta(p, meta, np.zeros(10, np.float32))


_LIBRARY = {}


def _library(p):
    """A copy of a tiny trained style library (trained once per session) at p."""
    if "bytes" not in _LIBRARY:
        import sys
        import tempfile
        from locostyle import training
        sys.path.insert(0, str(ROOT / "samples"))
        try:
            import generate
        finally:
            sys.path.pop(0)
        d = Path(tempfile.mkdtemp())
        files = [str(f) for f in generate.generate(d, neutral=3, examples=0, verbose=False)]
        training.train_library(files, str(d / "t.lib"),
                               settings=training.TrainSettings.tiny(epochs_ae=1, epochs_vae=1))
        _LIBRARY["bytes"] = (d / "t.lib").read_bytes()
        import shutil
        shutil.rmtree(d, ignore_errors=True)
    p.write_bytes(_LIBRARY["bytes"])
    return p


def _library_edit(p, edit):
    tensors, meta = store.load(_library(p))
    edit(tensors, meta)
    store.save(p, tensors, meta)
    return Library.load, p


def m_model_as_library(p):
    return Library.load, _model(p)


def m_newer_library(p):
    from locostyle import library
    return _library_edit(p, lambda t, m: m.update(version=library.FORMAT_VERSION + 1))


def m_library_missing_tensor(p):
    return _library_edit(p, lambda t, m: t.pop("norm/std"))


def m_library_bad_metadata(p):
    return _library_edit(p, lambda t, m: m.update(primitives=[]))


def m_half_in_v1(p):
    store.save(p, {"params": store.BFloat16(np.ones(8, np.float32))}, {})
    b = _bytes(p)
    b[8:12] = (1).to_bytes(4, "little")
    return store.load, _rewrite(p, _header_crc(b))


def m_library_weights(p):
    return _library_edit(p, lambda t, m: m.update(weights="fp8"))


MODEL_ROWS = {
    "a 16-bit tensor in a file of format version 1 (a crafted file)": [m_half_in_v1],
    "a style library that stores its weights in an unknown way": [m_library_weights],
    "empty file": [m_empty],
    "a folder": [m_folder],
    "missing or unreadable": [m_missing],
    "not a store at all (a BVH, a text file...)": [m_not_store],
    "written by a newer LocoStyle": [m_newer],
    "cut inside the header": [m_cut_header],
    "cut inside the entry table": [m_cut_table],
    "cut inside a tensor": [m_cut_tensor],
    "cut at the very end": [m_cut_end],
    "bytes appended": [m_appended],
    "flipped byte in the header": [m_flip_header],
    "... in the entry table": [m_flip_table],
    "... in a tensor": [m_flip_tensor],
    "... in the metadata": [m_flip_meta],
    "header declaring impossible sizes": [m_impossible],
    "a store that holds no model": [m_no_model],
    "model layout from a newer LocoStyle": [m_newer_model],
    "another kind of model than expected": [m_other_kind],
    "trained for another skeleton": [m_skeleton],
    "parameters do not fit the sizes": [m_params_count, m_params_config],
    "NaN in the parameters": [m_nan],
    "a config asking for more parameters than the file holds (a crafted file)": [m_huge_config],
    "a model file (or another store) opened as a style library": [m_model_as_library],
    "a style library from a newer LocoStyle": [m_newer_library],
    "a style library without one of its tensors": [m_library_missing_tensor],
    "a style library whose metadata has the wrong shape": [m_library_bad_metadata],
}


def _model_rows():
    for heading, rows in readme_tables().items():
        if "model" in heading.lower() and "BVH" not in heading:
            yield from rows


@pytest.mark.parametrize("problem,spans", list(_model_rows()), ids=lambda v: v if isinstance(v, str) else "")
def test_readme_model_row_is_the_real_message(tmp_path, problem, spans):
    assert problem in MODEL_ROWS, f"README row {problem!r} has no test in {__file__}"
    builders = MODEL_ROWS[problem]
    for i, span in enumerate(spans[:len(builders)]):
        load, path = builders[i](tmp_path / f"case{i}.lsm")
        exc_name = re.match(r"^(\w+Error): ", span)
        expected = OSError if exc_name and exc_name.group(1) == "OSError" else locostyle.ModelError
        with pytest.raises(expected) as info:
            load(path)
        if expected is OSError:
            assert not isinstance(info.value, locostyle.ModelError)
        msg = str(info.value)
        assert re.fullmatch(_pattern(span, str(path), True), msg), (span, msg)


def test_readme_has_at_least_10_damaged_file_rows():
    assert len(list(_model_rows())) >= 10
