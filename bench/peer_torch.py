"""The peer: LocoStyle's networks in PyTorch (Debian's python3-torch 1.13), 1 thread.

Same shapes as the paper and as locostyle.nn: ConvAE 66 -> 256 filters, kernel 25, window 60,
max pooling by 2; VAE 7,680 -> 512-256-128 (tanh) -> 32-d latent -> 128-256-512 (tanh) ->
7,680 linear; CVAE = VAE + alpha * ||Gram(decoder output as 30 x 256) - target||^2, the Gram
normalised by the 30 time positions.  Synthetic data, Adam.  Used by bench/run.py; run alone:

    /usr/bin/python3 bench/peer_torch.py [--quick]
"""
from __future__ import annotations

import argparse
import json
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

WINDOW, CHANNELS, FILTERS, KERNEL = 60, 66, 256, 25
TIME, INPUT_DIM, HIDDEN, LATENT = WINDOW // 2, (WINDOW // 2) * FILTERS, (512, 256, 128), 32


def setup_threads(threads: int = 1) -> None:
    torch.set_num_threads(threads)
    try:
        torch.set_num_interop_threads(threads)
    except RuntimeError:  # already set in this process
        pass


class ConvAE(nn.Module):
    """Holden et al. 2016: dropout, conv 66->256 (k 25, same), ReLU, max-pool 2; un-pool, dropout, conv back."""

    def __init__(self, dropout: float = 0.25):
        super().__init__()
        self.drop = nn.Dropout(dropout)
        self.enc = nn.Conv1d(CHANNELS, FILTERS, KERNEL, padding=KERNEL // 2)
        self.dec = nn.Conv1d(FILTERS, CHANNELS, KERNEL, padding=KERNEL // 2)

    def encode(self, x):  # x [n, channels, window]
        return F.max_pool1d(F.relu(self.enc(self.drop(x))), 2)

    def decode(self, y):  # y [n, filters, window/2]
        return self.dec(self.drop(F.interpolate(y, scale_factor=2, mode="nearest") * 0.5))

    def forward(self, x):
        return self.decode(self.encode(x))


class VAE(nn.Module):
    def __init__(self):
        super().__init__()
        dims = (INPUT_DIM,) + HIDDEN
        self.enc = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        self.mu = nn.Linear(HIDDEN[-1], LATENT)
        self.logvar = nn.Linear(HIDDEN[-1], LATENT)
        rdims = (LATENT,) + HIDDEN[::-1]
        self.dec = nn.ModuleList(nn.Linear(a, b) for a, b in zip(rdims[:-1], rdims[1:]))
        self.out = nn.Linear(HIDDEN[0], INPUT_DIM)

    def encode(self, x):
        h = x
        for layer in self.enc:
            h = torch.tanh(layer(h))
        return self.mu(h), self.logvar(h)

    def decode(self, z):
        h = z
        for layer in self.dec:
            h = torch.tanh(layer(h))
        return self.out(h)


def gram(y):
    """Normalised Gram of feature maps y [n, time*filters] read as [n, time, filters]."""
    y = y.view(-1, TIME, FILTERS)
    return torch.bmm(y.transpose(1, 2), y) / TIME


def vae_loss(model, x, target=None, alpha=200.0):
    mu, logvar = model.encode(x)
    z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
    out = model.decode(z)
    n = x.shape[0]
    rec = 0.5 * ((out - x) ** 2).sum() / n
    kl = -0.5 * (1 + logvar - mu ** 2 - logvar.exp()).sum() / n
    loss = rec + kl
    if target is not None:
        loss = loss + alpha * ((gram(out) - target) ** 2).sum() / n
    return loss


def _time_steps(step, n_steps: int, warmup: int = 2) -> tuple:
    """(wall seconds, process CPU seconds) of n_steps calls after a warm-up."""
    for _ in range(warmup):
        step()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n_steps):
        step()
    return time.perf_counter() - t0, time.process_time() - c0


def bench_vae_train(batch: int, style: bool, n_steps: int, seed: int = 0) -> tuple:
    """Samples per second of (C)VAE training at this batch size: (by wall time, by CPU time)."""
    torch.manual_seed(seed)
    model = VAE()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    data = torch.randn(max(batch * 4, 749), INPUT_DIM) * 0.5
    target = gram(torch.randn(4, INPUT_DIM)).mean(0) if style else None
    state = {"i": 0}

    def step():
        i = state["i"]
        idx = torch.randint(0, data.shape[0], (batch,))
        state["i"] = i + 1
        opt.zero_grad(set_to_none=True)
        loss = vae_loss(model, data[idx], target)
        loss.backward()
        opt.step()

    dt, ct = _time_steps(step, n_steps)
    return batch * n_steps / dt, batch * n_steps / ct


def bench_convae_train(batch: int, n_steps: int, seed: int = 0) -> tuple:
    """Clips per second of ConvAE training at this batch size: (by wall time, by CPU time)."""
    torch.manual_seed(seed)
    model = ConvAE()
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-5)
    data = torch.randn(batch * 4, CHANNELS, WINDOW)

    def step():
        idx = torch.randint(0, data.shape[0], (batch,))
        x = data[idx]
        opt.zero_grad(set_to_none=True)
        loss = F.mse_loss(model(x), x)
        loss.backward()
        opt.step()

    dt, ct = _time_steps(step, n_steps)
    return batch * n_steps / dt, batch * n_steps / ct


def bench_sample(n_clips: int = 1000, repeats: int = 3, seed: int = 0) -> tuple:
    """Seconds to sample n clips: z ~ N(0, I) -> VAE decoder -> conv decoder, best of
    repeats after a warm-up: (wall, CPU)."""
    torch.manual_seed(seed)
    vae, ae = VAE().eval(), ConvAE().eval()
    best, best_cpu = float("inf"), float("inf")
    with torch.no_grad():
        for _ in range(repeats + 1):
            t0, c0 = time.perf_counter(), time.process_time()
            z = torch.randn(n_clips, LATENT)
            y = vae.decode(z).view(n_clips, TIME, FILTERS).transpose(1, 2)
            x = ae.decode(y)
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
    assert x.shape == (n_clips, CHANNELS, WINDOW)
    return best, best_cpu


def bench_sgemm(n: int = 1024, repeats: int = 5) -> tuple:
    """GFLOP/s of an n^3 sgemm: (by wall time, by CPU time)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(repeats):
        torch.mm(a, b)
    flop = 2.0 * n ** 3 * repeats / 1e9
    return flop / (time.perf_counter() - t0), flop / (time.process_time() - c0)


def run(quick: bool = False, threads: int = 1) -> dict:
    """All peer figures (keys with the peer_ prefix; by wall time, and by process CPU
    time under "peer_cpu_time", which is what a quiet machine would show for 1 thread)."""
    setup_threads(threads)
    k = 1 if quick else 4
    pairs = {
        "cvae_train_b32_samples_per_s": bench_vae_train(32, True, 10 * k),
        "cvae_train_b128_samples_per_s": bench_vae_train(128, True, 3 * k),
        "vae_train_b32_samples_per_s": bench_vae_train(32, False, 10 * k),
        "convae_train_b64_clips_per_s": bench_convae_train(64, 2 * k),
        "sample_1000_s": bench_sample(1000, repeats=1 if quick else 3),
        "sgemm_gflops": bench_sgemm(),
    }
    r = {"peer_" + key: wall for key, (wall, _) in pairs.items()}
    cpu = {key: c for key, (_, c) in pairs.items()}
    r["peer_paper_workload_s"] = 749 * 300 / r["peer_cvae_train_b32_samples_per_s"]
    cpu["paper_workload_s"] = 749 * 300 / cpu["cvae_train_b32_samples_per_s"]
    r["peer_cpu_time"] = cpu
    r["peer_torch_version"] = torch.__version__
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    print(json.dumps(run(args.quick, args.threads), indent=2))


if __name__ == "__main__":
    main()
