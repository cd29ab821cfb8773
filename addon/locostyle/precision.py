"""Which product path ``precision="auto"`` trains a (C)VAE with, chosen by measurement.

The paths: ``"fp32"`` (float32 products everywhere: LocoStyle's AVX-512 kernel on one
thread, else OpenBLAS) and ``"bf16"`` (the VAE's wide layers, at least 1 M weights, with
bfloat16 operands and float32 sums on AVX512-BF16; one thread only). AMX-BF16 tiles are
not implemented (no AMX CPU to test them on), so they are never a candidate.

``choose`` runs a short calibration the first time a CPU model meets a network size and
batch: 12 training steps of each valid path on synthetic data of those sizes, alternated,
five times (about 3 s for the paper's CVAE); the median rates decide, and bf16 is taken only when it is at
least ``MARGIN`` faster than fp32 (so auto is never slower than fp32 by more than the
timing noise, and fp32, the exactly reproducible reference, wins ties). The result is
cached in a small JSON file, ``$XDG_CACHE_HOME/locostyle/precision.json`` (else
``~/.cache/locostyle/``), keyed by the CPU model: later runs on that CPU read it. A
missing, unreadable or damaged cache is recalibrated and rewritten (atomically); an
unwritable cache folder only means calibrating again next time.

For a given path, seed and thread count results repeat exactly; ``auto`` only decides the
path (``nn.VAE.last_precision`` says which one a training call used).
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

#: bf16 must beat fp32 by this fraction of fp32's rate to be chosen
MARGIN = 0.02
CACHE_VERSION = 1
#: a layer this large or larger is multiplied in bf16 on the bf16 path (nn_vae.c)
WIDE_LAYER = 1 << 20


def cache_file() -> Path:
    """The calibration cache: $XDG_CACHE_HOME/locostyle/precision.json (~/.cache/...)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "locostyle" / "precision.json"


def cpu_model() -> str:
    """The CPU's model name with the flags that decide the paths (Linux /proc/cpuinfo;
    elsewhere platform.processor())."""
    name, flags = "", set()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and not name:
                    name = value.strip()
                elif key == "flags" and not flags:
                    flags = set(value.split())
                if name and flags:
                    break
    except OSError:
        pass
    name = name or platform.processor() or platform.machine() or "unknown CPU"
    wanted = [f for f in ("avx512f", "avx512_bf16", "amx_bf16", "amx_tile") if f in flags]
    return f"{name} [{' '.join(wanted) or 'no avx512'}]"


def valid_paths(threads: int) -> List[str]:
    """The product paths that can run here with this thread count."""
    from . import nn
    return ["fp32"] + (["bf16"] if threads == 1 and nn.bf16_available() else [])


def _key(input_dim: int, hidden: Sequence[int], latent: int, batch: int, style: bool,
         threads: int) -> str:
    return (f"{'cvae' if style else 'vae'} {input_dim}-{'-'.join(map(str, hidden))}-{latent} "
            f"batch {batch} threads {threads}")


def _read_cache(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict) or data.get("version") != CACHE_VERSION or \
            not isinstance(data.get("cpus"), dict):
        return {}
    return data


def _write_cache(path: Path, data: dict) -> None:
    """Atomic rewrite (temp file + rename); a cache that cannot be written is skipped."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".precision-", suffix=".json", dir=str(path.parent))
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, sort_keys=True)
        os.replace(tmp, path)
    except OSError:
        pass


class _Runner:
    """One path's timed training calls on synthetic data of the sizes (model, data and
    buffers made once and warmed up, so the timings are of steady training steps)."""

    def __init__(self, path: str, input_dim: int, hidden: Sequence[int], latent: int,
                 batch: int, style: bool, threads: int, steps: int):
        from . import nn
        rng = np.random.default_rng(0)
        self.x = rng.standard_normal((batch * steps, input_dim), dtype=np.float32) * 0.5
        self.vae = nn.VAE(input_dim, tuple(hidden), latent, seed=0)
        self.style = None
        if style:
            ch = 256 if input_dim % 256 == 0 else input_dim
            t = input_dim // ch
            self.style = nn.StyleTarget(gram=nn.gram_mean(rng.standard_normal((2, t, ch), dtype=np.float32)),
                                        time=t, alpha=1.0, batch_mean=True)
        self.path, self.batch, self.threads = path, batch, threads
        self()   # warm-up: pages, bf16 copies, caches

    def __call__(self) -> float:
        t0 = time.perf_counter()
        self.vae.train(self.x, epochs=1, batch_size=self.batch, style=self.style,
                       threads=self.threads, precision=self.path)
        return len(self.x) / (time.perf_counter() - t0)


Measure = Callable[[str], float]


def calibrate(input_dim: int, hidden: Sequence[int], latent: int, batch: int, style: bool,
              threads: int, paths: Sequence[str], rounds: int = 5, steps: int = 12,
              measure_fn: Optional[Measure] = None) -> Dict[str, float]:
    """Median samples/s of each path over ``rounds`` alternated runs of ``steps``
    training steps (``measure_fn(path) -> samples/s`` replaces the real runs in tests)."""
    if measure_fn is None:
        runners = {p: _Runner(p, input_dim, hidden, latent, batch, style, threads, steps)
                   for p in paths}
        measure_fn = lambda p: runners[p]()  # noqa: E731
    rates: Dict[str, List[float]] = {p: [] for p in paths}
    for _ in range(rounds):
        for p in paths:
            rates[p].append(float(measure_fn(p)))
    return {p: statistics.median(r) for p, r in rates.items()}


def decide(rates: Dict[str, float]) -> str:
    """The path of these rates: bf16 only when MARGIN faster than fp32."""
    if "bf16" in rates and rates["bf16"] > rates["fp32"] * (1.0 + MARGIN):
        return "bf16"
    return "fp32"


def choose(input_dim: int, hidden: Sequence[int], latent: int, batch: int, style: bool,
           threads: int, measure_fn: Optional[Measure] = None) -> dict:
    """The path ``precision="auto"`` uses for these sizes: ``{"path", "reason", "rates"}``
    (rates: the calibration's samples/s per path, None when there was nothing to
    measure), from the cache or a calibration that is then cached."""
    paths = valid_paths(threads)
    layers = [input_dim, *hidden]
    wide = any(a * b >= WIDE_LAYER for a, b in zip(layers[:-1], layers[1:]))
    if len(paths) == 1:
        return {"path": "fp32", "reason": "the only valid path here", "rates": None}
    if not wide:
        return {"path": "fp32", "reason": "no layer wide enough for bf16 products", "rates": None}
    cpu, key = cpu_model(), _key(input_dim, hidden, latent, batch, style, threads)
    path = cache_file()
    data = _read_cache(path)
    entry = data.get("cpus", {}).get(cpu, {}).get(key)
    if isinstance(entry, dict) and entry.get("path") in paths and isinstance(entry.get("rates"), dict):
        return {"path": entry["path"], "reason": f"calibrated on this CPU ({path})",
                "rates": entry["rates"]}
    rates = calibrate(input_dim, hidden, latent, batch, style, threads, paths, measure_fn=measure_fn)
    choice = decide(rates)
    data = data or {"version": CACHE_VERSION, "cpus": {}}
    data["cpus"].setdefault(cpu, {})[key] = {"path": choice, "rates": rates,
                                            "date": time.strftime("%Y-%m-%d %H:%M")}
    _write_cache(path, data)
    return {"path": choice, "reason": "calibrated now", "rates": rates}
