"""Benchmark of the neural core, side by side with the PyTorch peer, both on 1 thread.

    /usr/bin/python3 bench/run.py [--quick] [--json FILE] [--no-peer] [--markdown] [--paper]

Ours runs in this process through locostyle.nn; the peer (bench/peer_torch.py) runs in a
child process with the same shapes (the paper's) and synthetic data.  The peer gets glibc
malloc settings that stop it returning memory to the OS every step (without them it is
2-4x slower on this VM, see docs/field-notes); ours allocates its buffers once per call
anyway.  A plain sgemm (numpy on the same OpenBLAS) gives the machine's ceiling.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy loads OpenBLAS

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

from locostyle import nn, precision  # noqa: E402

WINDOW, CHANNELS, FILTERS, KERNEL = 60, 66, 256, 25
TIME, INPUT_DIM, HIDDEN, LATENT = 30, 30 * 256, (512, 256, 128), 32
PAPER_CLIPS, PAPER_EPOCHS = 749, 300
PEER_ENV = {"MALLOC_MMAP_THRESHOLD_": str(1 << 32), "MALLOC_TRIM_THRESHOLD_": str(1 << 36),
            "MALLOC_TOP_PAD_": str(1 << 28)}


def vae_flop_per_sample(style: bool) -> float:
    """Nominal FLOP of one training sample as the peer computes it: forward (2 per MAC) +
    backward (input and weight grads, no input grad for the first layer), plus for the
    CVAE the Gram forward and backward as three 30 x 256 x 256 products (53.2 MFLOP)."""
    enc = [INPUT_DIM, *HIDDEN]
    dec = [LATENT, *HIDDEN[::-1], INPUT_DIM]
    macs = sum(a * b for a, b in zip(enc[:-1], enc[1:])) + 2 * HIDDEN[-1] * LATENT
    macs += sum(a * b for a, b in zip(dec[:-1], dec[1:]))
    flop = 2 * macs * 3 - 2 * INPUT_DIM * HIDDEN[0]
    if style:
        flop += 3 * 2 * TIME * FILTERS * FILTERS
    return float(flop)


def convae_flop_per_clip() -> float:
    """Nominal FLOP of one ConvAE training clip as the peer computes it (253 MFLOP)."""
    conv = 2.0 * WINDOW * CHANNELS * FILTERS * KERNEL  # one conv layer's forward
    return 5 * conv  # enc fwd + weight grad, dec fwd + weight grad + input grad


# The work our implementation actually does (docs in native/src/nn_vae.c, nn_convae.c):
# the style loss through y*T and the 30 x 30 y*y^T (4.6 MFLOP instead of 11.8), and a
# polyphase conv decoder with no encoder input gradient.
OUR_CVAE_FLOP_PER_SAMPLE = 46.0e6
OUR_CONVAE_FLOP_PER_CLIP = 180.5e6


def sample_flop_per_clip() -> float:
    dec = [LATENT, *HIDDEN[::-1], INPUT_DIM]
    return 2.0 * sum(a * b for a, b in zip(dec[:-1], dec[1:])) + 2.0 * WINDOW * CHANNELS * FILTERS * KERNEL


class Clock:
    """Wall and process-CPU seconds of a block (1 thread: CPU time ~ a quiet machine's wall time)."""

    def __enter__(self):
        self.t0, self.c0 = time.perf_counter(), time.process_time()
        return self

    def __exit__(self, *exc):
        self.wall = time.perf_counter() - self.t0
        self.cpu = time.process_time() - self.c0
        return False


#: product -> the path it ran on (printed with the tables)
PATHS: dict = {}


def bench_cvae(batch: int, n: int, epochs: int, style: bool = True, precision: str = "auto",
               label: str = "") -> tuple:
    """(C)VAE training samples per second: (by wall time, by CPU time); the path used goes
    to PATHS[label]."""
    rng = np.random.default_rng(0)
    x = (rng.standard_normal((n, INPUT_DIM), dtype=np.float32) * 0.5)
    v = nn.VAE(INPUT_DIM, HIDDEN, LATENT, seed=0)
    target = nn.gram_mean(rng.standard_normal((4, TIME, FILTERS), dtype=np.float32)) if style else None
    st = nn.StyleTarget(gram=target, alpha=200.0) if style else None
    v.train(x[: batch * 2], epochs=1, batch_size=batch, learning_rate=1e-4, style=st, precision=precision)  # warm-up
    with Clock() as c:
        v.train(x, epochs=epochs, batch_size=batch, learning_rate=1e-4, style=st, threads=1, precision=precision)
    if label:
        choice = getattr(v, "last_choice", None) if precision == "auto" else None
        PATHS[label] = v.last_precision + (f" (auto: {choice['reason']})" if choice else "")
    return n * epochs / c.wall, n * epochs / c.cpu


def bench_convae(batch: int, n: int, epochs: int) -> tuple:
    """ConvAE training clips per second: (by wall time, by CPU time)."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((n, WINDOW, CHANNELS), dtype=np.float32)
    m = nn.ConvAE(CHANNELS, FILTERS, KERNEL, WINDOW, 0.25, seed=0)
    m.train(x[: batch * 2], epochs=1, batch_size=batch, learning_rate=1e-5)  # warm-up
    with Clock() as c:
        m.train(x, epochs=epochs, batch_size=batch, learning_rate=1e-5, threads=1)
    return n * epochs / c.wall, n * epochs / c.cpu


def bench_sample(n: int, repeats: int) -> tuple:
    """Seconds to sample n clips (VAE prior -> VAE decoder -> conv decoder), best of repeats."""
    v = nn.VAE(INPUT_DIM, HIDDEN, LATENT, seed=0)
    m = nn.ConvAE(CHANNELS, FILTERS, KERNEL, WINDOW, 0.25, seed=0)
    out = np.empty((n, WINDOW, CHANNELS), np.float32)

    def run():  # the same result as m.decode(v.sample(n)), in one native call
        nn.sample_motion(v, m, n, seed=1, out=out)

    run()
    best = (float("inf"), float("inf"))
    for _ in range(repeats):
        with Clock() as c:
            run()
        best = (min(best[0], c.wall), min(best[1], c.cpu))
    return best


def bench_sgemm(n: int = 1024, repeats: int = 5) -> tuple:
    """GFLOP/s of an n^3 sgemm through numpy (the same OpenBLAS, 1 thread)."""
    a = np.random.default_rng(0).standard_normal((n, n), dtype=np.float32)
    b = a.T.copy()
    a @ b
    best = (float("inf"), float("inf"))
    for _ in range(repeats):
        with Clock() as c:
            a @ b
        best = (min(best[0], c.wall), min(best[1], c.cpu))
    return 2.0 * n ** 3 / best[0] / 1e9, 2.0 * n ** 3 / best[1] / 1e9


def guarded(name: str, fn, notes: list):
    try:
        return fn()
    except ValueError as exc:  # a native function still missing
        notes.append(f"{name}: {exc}")
        return None


def derived(r: dict) -> dict:
    """GFLOP/s and the paper's workload from the measured rates."""
    c, a = r.get("cvae_train_b32_samples_per_s"), r.get("convae_train_b64_clips_per_s")
    return {"cvae_gflops": c * OUR_CVAE_FLOP_PER_SAMPLE / 1e9 if c else None,
            "convae_gflops": a * OUR_CONVAE_FLOP_PER_CLIP / 1e9 if a else None,
            "cvae_nominal_gflops": c * vae_flop_per_sample(True) / 1e9 if c else None,
            "convae_nominal_gflops": a * convae_flop_per_clip() / 1e9 if a else None,
            "paper_workload_s": PAPER_CLIPS * PAPER_EPOCHS / c if c else None,
            "paper_workload_fp32_s": (PAPER_CLIPS * PAPER_EPOCHS / r["cvae_train_b32_fp32_samples_per_s"]
                                      if r.get("cvae_train_b32_fp32_samples_per_s") else None),
            "paper_workload_bf16_s": (PAPER_CLIPS * PAPER_EPOCHS / r["cvae_train_b32_bf16_samples_per_s"]
                                      if r.get("cvae_train_b32_bf16_samples_per_s") else None),
            # auto against the fastest path measured in the same run (1.0: auto is the fastest)
            "auto_vs_fastest": (c / max(v for v in (r.get("cvae_train_b32_fp32_samples_per_s"),
                                                     r.get("cvae_train_b32_bf16_samples_per_s"), c) if v)
                                if c else None)}


def run_ours(quick: bool) -> tuple:
    """Our figures by wall time, the same by CPU time, and notes on missing functions."""
    notes: list = []
    k = 1 if quick else 3
    n32 = 256 if quick else 749
    pairs = {
        "cvae_train_b32_samples_per_s": guarded("cvae b32", lambda: bench_cvae(32, n32, k, label="CVAE b32"), notes),
        # the same on each path precision="auto" chooses from
        "cvae_train_b32_fp32_samples_per_s": guarded(
            "cvae b32 fp32", lambda: bench_cvae(32, n32, k, precision="fp32", label="CVAE b32 fp32"), notes),
        "cvae_train_b32_bf16_samples_per_s": (guarded(
            "cvae b32 bf16", lambda: bench_cvae(32, n32, k, precision="bf16", label="CVAE b32 bf16"), notes)
            if nn.bf16_available() else None),
        "cvae_train_b128_samples_per_s": guarded("cvae b128", lambda: bench_cvae(
            128, 512 if quick else 1024, k, label="CVAE b128"), notes),
        "vae_train_b32_samples_per_s": guarded("vae b32", lambda: bench_cvae(32, n32, k, False, label="VAE b32"), notes),
        "convae_train_b64_clips_per_s": guarded("convae b64", lambda: bench_convae(64, 128 if quick else 512, k), notes),
        "sample_1000_s": guarded("sample", lambda: bench_sample(1000, 1 if quick else 3), notes),
        "sgemm_gflops": bench_sgemm(),
    }
    bf16 = 1.0 if nn.bf16_available() else 0.0
    pairs["bf16_available"] = (bf16, bf16)  # 1: this CPU can train the VAE with bf16 products
    wall = {key: (v[0] if v else None) for key, v in pairs.items()}
    cpu = {key: (v[1] if v else None) for key, v in pairs.items()}
    wall.update(derived(wall))
    cpu.update(derived(cpu))
    return wall, cpu, notes


def best(a: dict, b: dict) -> dict:
    """Per key the better of two runs (higher rates, lower times)."""
    out = dict(a)
    for key, v in b.items():
        if isinstance(v, dict):
            out[key] = best(a.get(key, {}), v)
        elif isinstance(v, (int, float)) and isinstance(a.get(key), (int, float)) and not isinstance(v, bool):
            lower = key.endswith("_s") and not key.endswith("_per_s")  # seconds: lower is better
            out[key] = min(a[key], v) if lower else max(a[key], v)
        elif a.get(key) is None:
            out[key] = v
    return out


def auto_check(rounds: int, n: int = PAPER_CLIPS, epochs: int = 1) -> dict:
    """CVAE b32 on auto and on every valid path, alternated (the order rotated each round,
    so drift on a shared machine falls on all of them alike): the medians (samples/s, by
    wall and by CPU time) and auto against the fastest path."""
    paths = ["auto"] + precision.valid_paths(1)
    rates: dict = {p: [] for p in paths}
    for k in range(rounds):
        order = paths[k % len(paths):] + paths[:k % len(paths)]
        for p in order:
            rates[p].append(bench_cvae(32, n, epochs, precision=p, label=f"CVAE b32 {p} (check)"))
    out: dict = {"rounds": rounds, "paths": {}}
    for i, kind in enumerate(("wall", "cpu")):
        med = {p: float(np.median([r[i] for r in v])) for p, v in rates.items()}
        out["paths"][kind] = med
        out[f"auto_vs_fastest_{kind}"] = med["auto"] / max(v for p, v in med.items() if p != "auto")
    out["auto_path"] = PATHS.get("CVAE b32 auto (check)")
    return out


def median_of(runs: list) -> dict:
    """Per key the median of several runs (numbers; nested dicts key by key)."""
    out = dict(runs[-1])
    for key, v in runs[-1].items():
        vals = [r.get(key) for r in runs]
        if isinstance(v, dict):
            out[key] = median_of([x for x in vals if isinstance(x, dict)])
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            nums = [x for x in vals if isinstance(x, (int, float))]
            out[key] = float(np.median(nums)) if nums else None
    return out


def run_peer(quick: bool) -> dict:
    cmd = [sys.executable, str(ROOT / "bench" / "peer_torch.py")] + (["--quick"] if quick else [])
    env = dict(os.environ, **PEER_ENV)
    try:
        out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env).stdout
        return json.loads(out)
    except (OSError, subprocess.CalledProcessError, json.JSONDecodeError) as exc:
        print(f"peer failed: {exc}", file=sys.stderr)
        return {}


def fmt(v, unit=""):
    if v is None:
        return "-"
    return f"{v:,.3f}{unit}" if v < 10 else f"{v:,.0f}{unit}"


def table(r: dict) -> str:
    rows = [
        ("CVAE train b32 (samples/s)", "cvae_train_b32_samples_per_s", True, ">= 2.5x"),
        ("CVAE train b32, precision fp32", "cvae_train_b32_fp32_samples_per_s", True, ""),
        ("CVAE train b32, precision bf16", "cvae_train_b32_bf16_samples_per_s", True, ""),
        ("CVAE train b128 (samples/s)", "cvae_train_b128_samples_per_s", True, ""),
        ("VAE train b32 (samples/s)", "vae_train_b32_samples_per_s", True, ""),
        ("ConvAE train b64 (clips/s)", "convae_train_b64_clips_per_s", True, ">= 1.0x"),
        ("sample 1000 clips (s)", "sample_1000_s", False, ">= 1.3x"),
        ("paper workload 749x300 b32 (s)", "paper_workload_s", False, "< 120 s"),
        ("paper workload, precision fp32 (s)", "paper_workload_fp32_s", False, ""),
        ("paper workload, precision bf16 (s)", "paper_workload_bf16_s", False, ""),
        ("paper workload, measured (--paper) (s)", "paper_workload_measured_s", False, "< 120 s"),
        ("sgemm 1024^3 (GFLOP/s)", "sgemm_gflops", True, ""),
    ]
    lines = [f"{'work':40s} {'ours':>10s} {'peer':>10s} {'ratio':>7s}  goal", "-" * 78]
    for label, key, higher, goal in rows:
        ours, peer = r.get(key), r.get("peer_" + key)
        ratio = None
        if ours and peer:
            ratio = ours / peer if higher else peer / ours
        lines.append(f"{label:40s} {fmt(ours):>10s} {fmt(peer):>10s} {fmt(ratio, 'x'):>7s}  {goal}")
    lines.append(f"{'CVAE GFLOP/s (ours; nominal)':40s} {fmt(r.get('cvae_gflops')):>10s} "
                 f"{fmt(r.get('cvae_nominal_gflops')):>10s}")
    lines.append(f"{'ConvAE GFLOP/s (ours; nominal)':40s} {fmt(r.get('convae_gflops')):>10s} "
                 f"{fmt(r.get('convae_nominal_gflops')):>10s}")
    return "\n".join(lines)


def markdown(r: dict) -> str:
    """The comparison as a markdown table (wall clock and CPU time), for bench/RESULTS.md."""
    rows = [
        ("CVAE training, batch 32 (samples/s)", "cvae_train_b32_samples_per_s", True, ">= 2.5x"),
        ("CVAE training, batch 32, precision fp32 (samples/s)", "cvae_train_b32_fp32_samples_per_s", True, ""),
        ("CVAE training, batch 32, precision bf16 (samples/s)", "cvae_train_b32_bf16_samples_per_s", True, ""),
        ("CVAE training, batch 128 (samples/s)", "cvae_train_b128_samples_per_s", True, ""),
        ("VAE training, batch 32 (samples/s)", "vae_train_b32_samples_per_s", True, ""),
        ("ConvAE training, batch 64 (clips/s)", "convae_train_b64_clips_per_s", True, ">= 1x"),
        ("sampling 1,000 clips (s)", "sample_1000_s", False, ">= 1.3x"),
        ("paper workload, 749 clips x 300 epochs, b32 (s)", "paper_workload_s", False, "< 120 s"),
        ("paper workload, precision fp32 (s)", "paper_workload_fp32_s", False, ""),
        ("paper workload, precision bf16 (s)", "paper_workload_bf16_s", False, ""),
        ("paper workload, measured with --paper (s)", "paper_workload_measured_s", False, "< 120 s"),
        ("sgemm 1024^3 (GFLOP/s)", "sgemm_gflops", True, ""),
    ]
    cpu = r.get("cpu_time", {})
    out = ["| work | ours | peer | ratio | ours (CPU time) | peer (CPU time) | ratio (CPU time) | goal |",
           "|---|---|---|---|---|---|---|---|"]
    for label, key, higher, goal in rows:
        cells = []
        for src in (r, cpu):
            o, p = src.get(key), src.get("peer_" + key)
            ratio = (o / p if higher else p / o) if o and p else None
            cells += [fmt(o), fmt(p), fmt(ratio, "x")]
        out.append(f"| {label} | " + " | ".join(cells) + f" | {goal} |")
    extra = [("CVAE GFLOP/s (our 46.0 MFLOP per sample)", "cvae_gflops"),
             ("CVAE GFLOP/s (nominal 53.2 MFLOP, the peer's count)", "cvae_nominal_gflops"),
             ("ConvAE GFLOP/s (our 180.5 MFLOP per clip)", "convae_gflops"),
             ("ConvAE GFLOP/s (nominal 253 MFLOP, the peer's count)", "convae_nominal_gflops")]
    for label, key in extra:
        out.append(f"| {label} | {fmt(r.get(key))} | | | {fmt(cpu.get(key))} | | | |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description="LocoStyle neural core vs the PyTorch peer (1 thread)")
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run, noisier)")
    ap.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    ap.add_argument("--no-peer", action="store_true", help="skip the PyTorch peer")
    ap.add_argument("--markdown", action="store_true", help="also print a markdown table")
    ap.add_argument("--paper", action="store_true",
                    help="also run the paper's workload for real (749 clips x 300 epochs, ~2 min)")
    ap.add_argument("--repeat", type=int, default=None,
                    help="alternate ours and the peer this many times and keep the best of each "
                         "(default 1 with --quick, else 2)")
    ap.add_argument("--stat", choices=["best", "median"], default="best",
                    help="how the repeats are merged: the best of each figure (default) or the "
                         "median (steadier on a shared machine)")
    ap.add_argument("--auto-check", type=int, metavar="ROUNDS", default=0,
                    help="only compare precision auto with each valid path (CVAE b32, 749 "
                         "samples per call, the paths alternated for ROUNDS rounds; medians)")
    args = ap.parse_args()
    if args.auto_check:
        res = auto_check(args.auto_check)
        print(f"CVAE training, batch 32, {res['rounds']} alternated rounds (median samples/s):")
        for kind in ("wall", "cpu"):
            print(f"  by {kind:4s} time: " + ", ".join(f"{p} {v:,.0f}" for p, v in res["paths"][kind].items())
                  + f"; auto = {100 * res[f'auto_vs_fastest_{kind}']:.1f} % of the fastest path")
        print(f"  auto ran on: {res['auto_path']}")
        print(f"  cpu: {precision.cpu_model()}, load {os.getloadavg()[0]:.2f}")
        if args.json:
            Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
        return
    repeat = args.repeat or (1 if args.quick else 2)
    t0 = time.time()
    r: dict = {}
    notes: list = []
    runs: list = []
    for _ in range(repeat):
        wall, cpu, notes = run_ours(args.quick)
        run = {**wall, "cpu_time": cpu}
        if not args.no_peer:
            peer = run_peer(args.quick)
            run.update(peer)
            run["cpu_time"].update({"peer_" + k: v for k, v in peer.pop("peer_cpu_time", {}).items()})
            run.pop("peer_cpu_time", None)
        runs.append(run)
        r = best(r, run) if r else run
    if args.stat == "median":
        r = median_of(runs)
    # derived figures from the merged best rates (not merged on their own)
    for src in (r, r["cpu_time"]):
        src.update(derived(src))
        peer_b32 = src.get("peer_cvae_train_b32_samples_per_s")
        if peer_b32:
            src["peer_paper_workload_s"] = PAPER_CLIPS * PAPER_EPOCHS / peer_b32
            # the peer runs float32 either way: its figures face our fp32 rows too
            src["peer_cvae_train_b32_fp32_samples_per_s"] = peer_b32
            src["peer_paper_workload_fp32_s"] = src["peer_paper_workload_s"]
            src["peer_cvae_train_b32_bf16_samples_per_s"] = peer_b32
            src["peer_paper_workload_bf16_s"] = src["peer_paper_workload_s"]
    if args.paper:  # the paper's workload for real: one 300-epoch call over 749 clips
        rates = bench_cvae(32, PAPER_CLIPS, PAPER_EPOCHS)
        r["paper_workload_measured_s"] = PAPER_CLIPS * PAPER_EPOCHS / rates[0]
        r["cpu_time"]["paper_workload_measured_s"] = PAPER_CLIPS * PAPER_EPOCHS / rates[1]
    PATHS["ConvAE b64"] = ("fp32, LocoStyle's AVX-512 kernel (nn_gemm.c)" if "avx512f" in precision.cpu_model()
                           else "fp32, OpenBLAS")
    PATHS["sampling"] = "fp32, OpenBLAS (VAE output layer composed with the conv decoder)"
    r["paths"] = dict(PATHS)
    r["cpu"] = precision.cpu_model()
    r["machine"] = f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}"
    r["quick"] = args.quick
    r["repeat"] = repeat
    r["elapsed_s"] = time.time() - t0
    if notes:
        r["notes"] = notes
    r["stat"] = args.stat
    print(f"By wall-clock time ({args.stat} of {repeat} runs):")
    print(table(r))
    print()
    print("By process CPU time (1 thread: close to a quiet machine's wall time):")
    print(table(r["cpu_time"]))
    if args.markdown:
        print()
        print(markdown(r))
    print()
    print("Paths (precision='auto' chooses per CPU by a cached calibration, locostyle.precision):")
    for label, path in r["paths"].items():
        print(f"  {label:22s} {path}")
    a = r.get("auto_vs_fastest")
    if a:
        print(f"  auto against the fastest path of this run: {100 * a:.1f} % (goal >= 97 %)")
    for n in notes:
        print("note:", n)
    print(f"machine: {r['machine']} (1-minute load average at the end), {r['elapsed_s']:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")


if __name__ == "__main__":
    main()
