"""precision="auto": the product path chosen per CPU by a cached calibration."""
import json

import numpy as np
import pytest

from locostyle import nn, precision

WIDE = dict(input_dim=2048, hidden=(512,), latent=8)   # one 2048 x 512 layer: bf16-sized


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    return tmp_path / "xdg" / "locostyle" / "precision.json"


def fake(rates, calls):
    def measure(path):
        calls.append(path)
        return rates[path]
    return measure


def test_bf16_only_when_clearly_faster():
    assert precision.decide({"fp32": 1000.0, "bf16": 1500.0}) == "bf16"
    assert precision.decide({"fp32": 1000.0, "bf16": 1010.0}) == "fp32"   # within the margin
    assert precision.decide({"fp32": 1000.0, "bf16": 800.0}) == "fp32"    # never slower than fp32
    assert precision.decide({"fp32": 1000.0}) == "fp32"


@pytest.mark.skipif(not nn.bf16_available(), reason="this CPU has no AVX512-BF16: fp32 is the only path")
@pytest.mark.parametrize("faster", ["fp32", "bf16"])
def test_calibration_is_cached_per_cpu_and_decides(cache, faster):
    rates = {"fp32": 1000.0, "bf16": 2000.0} if faster == "bf16" else {"fp32": 1000.0, "bf16": 900.0}
    calls = []
    got = precision.choose(2048, (512,), 8, 32, True, 1, measure_fn=fake(rates, calls))
    assert got["path"] == faster and got["reason"] == "calibrated now"
    assert sorted(set(calls)) == ["bf16", "fp32"] and len(calls) == 10   # 5 alternated rounds
    data = json.loads(cache.read_text())
    entry = data["cpus"][precision.cpu_model()]["cvae 2048-512-8 batch 32 threads 1"]
    assert entry["path"] == faster and entry["rates"] == rates
    # the next call (another process would do the same) reads the cache: no measuring
    again = precision.choose(2048, (512,), 8, 32, True, 1,
                             measure_fn=lambda p: pytest.fail("measured again"))
    assert again["path"] == faster and "calibrated on this CPU" in again["reason"]
    # another batch size is another entry
    calls.clear()
    precision.choose(2048, (512,), 8, 128, True, 1, measure_fn=fake(rates, calls))
    assert calls


@pytest.mark.skipif(not nn.bf16_available(), reason="this CPU has no AVX512-BF16")
def test_a_damaged_cache_is_recalibrated_and_rewritten(cache):
    cache.parent.mkdir(parents=True)
    cache.write_text("{not json")
    calls = []
    got = precision.choose(2048, (512,), 8, 32, False, 1, measure_fn=fake({"fp32": 1.0, "bf16": 3.0}, calls))
    assert got["path"] == "bf16" and calls
    assert json.loads(cache.read_text())["version"] == precision.CACHE_VERSION


def test_no_calibration_where_there_is_no_choice(cache, monkeypatch):
    never = lambda p: pytest.fail("measured")  # noqa: E731
    # a small network: no layer takes bf16 products
    assert precision.choose(480, (32, 16), 4, 16, True, 1, measure_fn=never)["path"] == "fp32"
    # two threads: bf16 runs on one only
    assert precision.choose(2048, (512,), 8, 32, True, 2, measure_fn=never)["path"] == "fp32"
    monkeypatch.setattr(nn, "bf16_available", lambda: False)
    got = precision.choose(2048, (512,), 8, 32, True, 1, measure_fn=never)
    assert got == {"path": "fp32", "reason": "the only valid path here", "rates": None}
    assert not cache.exists()


@pytest.mark.parametrize("path", ["fp32", "bf16"])
def test_auto_trains_exactly_as_its_path(cache, path):
    """auto only picks the path: the same seed and threads give the same bits as asking for
    that path, and repeat exactly."""
    if path == "bf16" and not nn.bf16_available():
        pytest.skip("this CPU has no AVX512-BF16")
    rates = {"fp32": 1.0, "bf16": 5.0} if path == "bf16" else {"fp32": 5.0, "bf16": 1.0}
    if nn.bf16_available():
        precision.choose(WIDE["input_dim"], WIDE["hidden"], WIDE["latent"], 16, False, 1,
                         measure_fn=fake(rates, []))
    x = np.random.default_rng(0).standard_normal((48, WIDE["input_dim"])).astype(np.float32)
    runs = []
    for prec in ("auto", "auto", path):
        v = nn.VAE(**WIDE, seed=3)
        v.train(x, epochs=2, batch_size=16, seed=1, precision=prec)
        assert v.last_precision == path
        runs.append(np.array(v.params))
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])
    if nn.bf16_available():   # and the two paths do differ (the check can fail)
        other = nn.VAE(**WIDE, seed=3)
        other.train(x, epochs=2, batch_size=16, seed=1, precision="fp32" if path == "bf16" else "bf16")
        assert not np.array_equal(np.array(other.params), runs[0])
