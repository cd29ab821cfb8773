"""Hardening of training and saving: cancelling at random moments, SIGKILL during a save,
numerical safety (NaN, huge learning rates, gradient clipping), memory stability across
many cancelled runs, and two models trained at the same time in two Python threads."""
import os
import random
import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import locostyle
from locostyle import model_file, nn, store, training
from locostyle.library import Library

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def _settings():
    return training.TrainSettings.tiny(epochs_ae=2, epochs_vae=2, epochs_style=1)


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    """Synthetic walks (samples/generate.py), their loaded motions and a saved library."""
    d = tmp_path_factory.mktemp("hardening_walks")
    sys.path.insert(0, str(ROOT / "samples"))
    try:
        import generate
    finally:
        sys.path.pop(0)
    files = [str(p) for p in generate.generate(d, neutral=3, examples=1, verbose=False)]
    neutral = [f for f in files if "_normal_" in f]
    old = [f for f in files if "_old_" in f]
    lib_path = d / "base.lib"
    training.train_library(neutral, str(lib_path), settings=_settings())
    return {"dir": d, "neutral": neutral, "old": old, "lib": lib_path}


def _motions(walks):
    return [training.load_motion(f) for f in walks["neutral"]]


def _leftovers(folder: Path):
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


class CancelAt:
    """A training progress callback that cancels at its k-th call (0-based)."""

    def __init__(self, k):
        self.k, self.calls = k, 0

    def __call__(self, stage, fraction, message):
        self.calls += 1
        return self.calls - 1 >= self.k


def _count_calls(fn):
    counter = CancelAt(10**9)
    fn(counter)
    return counter.calls


def _cancelled_or_done(run, k, total, target, original):
    """Run a training that cancels at call k: Cancelled must leave the file byte for byte
    as it was; only the very last report (after the file is written) may come too late,
    and then the call returns normally with the new, loadable file.  True when done."""
    try:
        run()
    except locostyle.Cancelled:
        assert target.read_bytes() == original, f"cancel at call {k} of {total} changed the file"
        return False
    assert k == total - 1, f"cancel at call {k} of {total} was ignored"
    Library.load(target)
    return True


# ---- cancellation --------------------------------------------------------------------


def test_cancel_train_library_at_random_moments_keeps_the_old_file(walks, tmp_path):
    motions = _motions(walks)
    target = tmp_path / "lib.lib"
    target.write_bytes(walks["lib"].read_bytes())
    original = target.read_bytes()
    total = _count_calls(lambda cb: training.train_library(
        [], str(tmp_path / "count.lib"), settings=_settings(), progress=cb, motions=motions))
    (tmp_path / "count.lib").unlink()
    assert total > 20
    rng = random.Random(1234)
    moments = sorted({0, 1, total - 3, total - 2, total - 1} | set(rng.sample(range(total), 10)))
    for k in moments:
        done = _cancelled_or_done(lambda: training.train_library(
            [], str(target), settings=_settings(), progress=CancelAt(k), motions=motions),
            k, total, target, original)
        assert _leftovers(tmp_path) == [], f"cancel at call {k} left {_leftovers(tmp_path)}"
        if done:
            target.write_bytes(original)
    lib = Library.load(target)
    assert lib.styles == ["neutral"] and lib.primitives


def test_cancel_add_style_at_random_moments_keeps_the_old_file(walks, tmp_path):
    target = tmp_path / "style.lib"
    target.write_bytes(walks["lib"].read_bytes())
    original = target.read_bytes()
    scratch = tmp_path / "count.lib"
    scratch.write_bytes(original)
    total = _count_calls(lambda cb: training.add_style(
        str(scratch), "old", walks["old"], settings=_settings(), progress=cb))
    scratch.unlink()
    assert total > 8
    rng = random.Random(99)
    moments = sorted({0, total - 2, total - 1} | set(rng.sample(range(total), 6)))
    for k in moments:
        done = _cancelled_or_done(lambda: training.add_style(
            str(target), "old", walks["old"], settings=_settings(), progress=CancelAt(k)),
            k, total, target, original)
        assert _leftovers(tmp_path) == []
        if done:
            assert Library.load(target).styles == ["neutral", "old"]
            target.write_bytes(original)
    assert Library.load(target).styles == ["neutral"]


def _rss_kib():
    """Resident set size now (KiB), from /proc/self/statm."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") // 1024


def test_many_cancelled_trainings_do_not_leak_memory():
    """A VAE with ~1.2 M parameters (params, grads and two Adam moments: ~19 MB per
    model) cancelled at its first steps 40 times: a leak of any per-call buffer
    would grow the resident size by hundreds of MB."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((64, 2048)).astype(np.float32)

    def one(k):
        v = nn.VAE(input_dim=2048, hidden=(256, 128), latent=8, seed=k)
        calls = [0]

        def stop(epoch, step, steps, losses):
            calls[0] += 1
            return calls[0] > k % 3

        with pytest.raises(locostyle.Cancelled):
            v.train(x, epochs=3, batch_size=16, learning_rate=1e-3, progress=stop)
        a = nn.ConvAE(channels=66, filters=64, kernel=9, window=16, seed=k)
        with pytest.raises(locostyle.Cancelled):
            a.train(rng.standard_normal((8, 16, 66)).astype(np.float32), epochs=2, batch_size=4,
                    progress=lambda *args: True)

    for k in range(5):  # warm up allocator pools and numpy caches
        one(k)
    rss0, max0 = _rss_kib(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for k in range(40):
        one(k)
    rss1, max1 = _rss_kib(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert rss1 - rss0 < 40 * 1024, f"resident size grew by {(rss1 - rss0) / 1024:.1f} MB"
    assert max1 - max0 < 40 * 1024, f"ru_maxrss grew by {(max1 - max0) / 1024:.1f} MB"


def test_many_cancelled_library_trainings_do_not_leak_memory(walks, tmp_path):
    motions = _motions(walks)

    def one(k):
        with pytest.raises(locostyle.Cancelled):
            training.train_library([], str(tmp_path / "x.lib"), settings=_settings(),
                                   progress=CancelAt(5 + k % 20), motions=motions)

    for k in range(3):
        one(k)
    rss0 = _rss_kib()
    for k in range(25):
        one(k)
    assert _rss_kib() - rss0 < 40 * 1024
    assert not (tmp_path / "x.lib").exists() and _leftovers(tmp_path) == []


# ---- SIGKILL during a save -------------------------------------------------------------

_SAVER = r"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from locostyle import model_file, nn, store
path, kind = sys.argv[2], sys.argv[3]
vae = nn.VAE(input_dim=512, hidden=(256,), latent=8, seed=0)
gen = 1
print("ready", flush=True)
while True:
    if kind == "store":
        # 3 entries of 2 MB: every value names the generation that wrote it
        store.save(path, {f"t{i}": np.full(500_000, gen, np.float32) for i in range(3)},
                   {"gen": gen})
    else:
        vae.params[:] = gen
        model_file.save(path, vae, training={"gen": gen})
    gen += 1
"""


def _check_generation(path, kind):
    """The file is complete and consistent: every value equals the generation in its metadata."""
    if kind == "store":
        tensors, meta = store.load(path)
        gen = meta["gen"]
        assert sorted(tensors) == ["t0", "t1", "t2"]
        for t in tensors.values():
            assert t.shape == (500_000,) and np.all(t == gen)
    else:
        loaded = model_file.load(path)
        gen = loaded.training["gen"]
        assert np.all(loaded.model.params == gen)
    return gen


@pytest.mark.parametrize("kind,rounds", [("store", 16), ("model", 10)])
def test_sigkill_during_save_leaves_the_old_or_the_new_file(tmp_path, kind, rounds):
    path = tmp_path / f"victim.{kind}"
    if kind == "store":
        store.save(path, {f"t{i}": np.zeros(500_000, np.float32) for i in range(3)}, {"gen": 0})
    else:
        v = nn.VAE(input_dim=512, hidden=(256,), latent=8, seed=0)
        v.params[:] = 0
        model_file.save(path, v, training={"gen": 0})
    rng = random.Random(7)
    generations, mid_save = [], 0
    for _ in range(rounds):
        p = subprocess.Popen([PY, "-c", _SAVER, str(ROOT / "addon"), str(path), kind],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert p.stdout.readline().strip() == "ready"
            time.sleep(rng.uniform(0.0, 0.4))
        finally:
            p.send_signal(signal.SIGKILL)
            p.wait(timeout=30)
            p.stdout.close()
            p.stderr.close()
        assert p.returncode == -signal.SIGKILL
        generations.append(_check_generation(path, kind))
        left = [q for q in tmp_path.iterdir() if ".tmp" in q.name]
        mid_save += bool(left)
        # a killed save leaves its temporary file beside the target (never in its place);
        # the next save of the same path removes it, so at most one is ever there
        assert len(left) <= 1
        for q in left:
            assert q.name.startswith(path.name + ".tmp-")
    assert mid_save >= 1, "no kill landed inside a save: the test did not exercise the crash"
    assert max(generations) >= 1
    # a save that completes leaves nothing of the killed ones behind
    if kind == "store":
        store.save(path, {"t": np.zeros(10, np.float32)}, {"gen": 99})
    else:
        model_file.save(path, v, training={"gen": 99})
    assert [q.name for q in tmp_path.iterdir()] == [path.name]


# ---- numerical safety ------------------------------------------------------------------


def test_nan_in_training_data_is_refused_before_training():
    v = nn.VAE(input_dim=12, hidden=(8,), latent=2, seed=0)
    before = v.params.copy()
    x = np.ones((16, 12), np.float32)
    x[3, 4] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite"):
        v.train(x, epochs=1)
    x[3, 4] = np.inf
    a = nn.ConvAE(channels=4, filters=4, kernel=3, window=4, seed=0)
    with pytest.raises(ValueError, match="NaN or infinite"):
        a.train(np.full((2, 4, 4), np.inf, np.float32), epochs=1)
    np.testing.assert_array_equal(v.params, before)


@pytest.mark.parametrize("lr", [1e10, 1e30, 3e38])
def test_huge_learning_rate_stops_with_a_clear_message_and_finite_weights(lr):
    rng = np.random.default_rng(0)
    x = rng.standard_normal((64, 24)).astype(np.float32)
    v = nn.VAE(input_dim=24, hidden=(16, 8), latent=3, seed=1)
    with pytest.raises(ValueError, match="loss is not finite .*the weights of the last good step are kept"):
        v.train(x, epochs=5, batch_size=8, learning_rate=lr)
    assert np.all(np.isfinite(v.params))
    mu, _ = v.encode(x[:4])  # the model is still usable
    assert mu.shape == (4, 3)
    a = nn.ConvAE(channels=5, filters=6, kernel=3, window=8, seed=1)
    with pytest.raises(ValueError, match="not finite"):
        a.train(rng.standard_normal((20, 8, 5)).astype(np.float32), epochs=5, batch_size=8,
                learning_rate=lr)
    assert np.all(np.isfinite(a.params))


@pytest.mark.parametrize("clip", [0.0, 1.0])
def test_convae_infinite_gradient_keeps_the_weights(clip):
    """Regression (fix in nn_convae.c): finite inputs of 1e20 give a finite loss but an
    infinite float gradient; training used to apply it and keep NaN weights."""
    rng = np.random.default_rng(3)
    a = nn.ConvAE(channels=5, filters=6, kernel=3, window=8, seed=1)
    before = a.params.copy()
    x = (rng.standard_normal((20, 8, 5)) * 1e20).astype(np.float32)
    with pytest.raises(ValueError, match="reconstruction (loss|gradient) is not finite"):
        a.train(x, epochs=2, batch_size=8, grad_clip=clip)
    np.testing.assert_array_equal(a.params, before)


def test_train_library_with_a_huge_learning_rate_keeps_the_old_library(walks, tmp_path):
    target = tmp_path / "keep.lib"
    target.write_bytes(walks["lib"].read_bytes())
    original = target.read_bytes()
    for bad in (dict(lr_ae=1e30), dict(lr_vae=1e30)):
        with pytest.raises(ValueError, match="not finite"):
            training.train_library([], str(target), settings=_settings().__class__.tiny(
                epochs_ae=2, epochs_vae=2, **bad), motions=_motions(walks))
        assert target.read_bytes() == original
        assert _leftovers(tmp_path) == []


def test_gradient_clipping_bounds_the_step():
    """Adam's step is lr * m / (sqrt(v) + eps): with the global gradient norm clipped far
    below eps the parameters barely move; without clipping (or with a clip above the
    norm) every parameter moves by about lr per step, and a clip above the norm changes
    nothing at all (bitwise)."""
    rng = np.random.default_rng(5)
    x = rng.standard_normal((32, 24)).astype(np.float32)
    lr, moved = 1e-2, {}
    for clip in (0.0, 1e30, 1e-12):
        v = nn.VAE(input_dim=24, hidden=(16,), latent=3, seed=4)
        p0 = v.params.copy()
        v.train(x, epochs=1, batch_size=32, learning_rate=lr, seed=1, grad_clip=clip)
        moved[clip] = v.params.copy() - p0
    assert np.max(np.abs(moved[0.0])) > 0.5 * lr
    np.testing.assert_array_equal(moved[1e30], moved[0.0])
    assert np.max(np.abs(moved[1e-12])) < 1e-3 * lr
    for clip in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="grad_clip"):
            nn.VAE(input_dim=24, hidden=(16,), latent=3).train(x, epochs=1, grad_clip=clip)
    a = nn.ConvAE(channels=5, filters=6, kernel=3, window=8, seed=1)
    p0 = a.params.copy()
    a.train(rng.standard_normal((8, 8, 5)).astype(np.float32), epochs=1, batch_size=8,
            learning_rate=lr, grad_clip=1e-12)
    assert np.max(np.abs(a.params - p0)) < 1e-3 * lr


# ---- thread safety ---------------------------------------------------------------------


def _train_pair(k, threads=1):
    """A VAE and a ConvAE trained with seeds derived from k; their parameters."""
    rng = np.random.default_rng(k)
    v = nn.VAE(input_dim=96, hidden=(64, 32), latent=4, seed=k)
    v.train(rng.standard_normal((96, 96)).astype(np.float32), epochs=3, batch_size=16,
            learning_rate=1e-3, seed=k, threads=threads)
    a = nn.ConvAE(channels=10, filters=12, kernel=5, window=12, seed=k)
    a.train(rng.standard_normal((40, 12, 10)).astype(np.float32), epochs=3, batch_size=8,
            learning_rate=1e-3, seed=k, threads=threads)
    return v.params.copy(), a.params.copy()


@pytest.mark.parametrize("threads", [(1, 1), (1, 2)])
def test_two_models_trained_at_once_equal_one_after_the_other(threads):
    sequential = [_train_pair(k, t) for k, t in zip((1, 2), threads)]
    results = [None, None]
    errors = []

    def work(i, k, t):
        try:
            for _ in range(2):
                results[i] = _train_pair(k, t)
        except Exception as exc:  # reported below
            errors.append(exc)

    ths = [threading.Thread(target=work, args=(i, k, t))
           for i, (k, t) in enumerate(zip((1, 2), threads))]
    for t in ths:
        t.start()
    for t in ths:
        t.join()
    assert not errors, errors
    for seq, par in zip(sequential, results):
        np.testing.assert_array_equal(seq[0], par[0])
        np.testing.assert_array_equal(seq[1], par[1])
    assert not np.array_equal(sequential[0][0], sequential[1][0])


def test_two_libraries_trained_at_once_equal_one_after_the_other(walks, tmp_path):
    motions = [_motions(walks), _motions(walks)]
    st = [_settings(), training.TrainSettings.tiny(epochs_ae=2, epochs_vae=2, seed=5)]
    seq = [training.train_library([], str(tmp_path / f"s{i}.lib"), settings=st[i],
                                  motions=motions[i]) for i in range(2)]
    par = [None, None]

    def work(i):
        par[i] = training.train_library([], str(tmp_path / f"p{i}.lib"), settings=st[i],
                                        motions=motions[i])

    ths = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in ths:
        t.start()
    for t in ths:
        t.join()
    for a, b in zip(seq, par):
        np.testing.assert_array_equal(a.convae_params, b.convae_params)
        assert sorted(a.primitives) == sorted(b.primitives)
        for name in a.primitives:
            np.testing.assert_array_equal(a.primitives[name].params, b.primitives[name].params)
    assert not np.array_equal(seq[0].convae_params, seq[1].convae_params)
