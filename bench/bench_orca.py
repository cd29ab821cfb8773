"""Benchmark ORCA reciprocal avoidance (locostyle.avoidance, native/src/crowd_orca.c).

    /usr/bin/python3 bench/bench_orca.py [--agents 1000] [--steps 300] [--seed 0]

Two scenes, radius 0.25 m, 1.3 m/s, dt 0.1 s, default parameters (time horizon 2 s,
neighbour distance 5 m, 10 neighbours, dense pass, 4 contact sweeps), one thread, with
RVO2's 1 mm/s symmetry-breaking noise on the preferred velocities:
- four-way crossing: 4 groups of agents/4 (jittered lattices at 0.8 m, 10 abreast) start
  12 m out on the four sides of a square and walk to the opposite side (30 m);
- random crossing: every agent from a random point of a jittered 1.25 m lattice filling a
  square to another random point of it.
For each: the time per step of the ORCA call (best/median/mean/worst) and of the whole
simulation step (preferred velocities + ORCA + integration in numpy), the same for plain
ORCA (RVO2: no passes), the closest two agents over the run and the arrivals, and the
all-pairs reference on the first 20 steps (same result); then the cost per step from 250
to 8,000 agents at a fixed density (linear in n with the grid).
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

from locostyle import avoidance as av  # noqa: E402

DT = 0.1
SPEED = 1.3
RADIUS = 0.25


def crossing_scene(n: int, rng) -> tuple:
    """Start and goal positions (n, 2) of the four-way crossing."""
    per = n // 4
    cols = 10
    rows = -(-per // cols)
    lattice = np.array([(-12.0 - 0.8 * r, 0.8 * (c - (cols - 1) / 2)) for r in range(rows) for c in range(cols)])
    lattice = lattice[:per]
    starts, goals = [], []
    for k in range(4):
        a = k * np.pi / 2
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        block = lattice + rng.uniform(-0.1, 0.1, lattice.shape)
        starts.append(block @ rot.T)
        goals.append((lattice + [30.0, 0.0]) @ rot.T)
    start, goal = np.concatenate(starts), np.concatenate(goals)
    extra = n - len(start)  # n not divisible by 4: the rest stand still in a corner
    if extra:
        corner = np.array([[40.0 + i, 40.0] for i in range(extra)])
        start, goal = np.concatenate([start, corner]), np.concatenate([goal, corner])
    return start.astype(np.float32), goal.astype(np.float32)


def random_scene(n: int, rng) -> tuple:
    """Random crossing: starts and goals on distinct points of a jittered 1.25 m lattice
    filling a square (about 0.64 agents per m^2), every agent to a random other point."""
    side = int(np.ceil(np.sqrt(n)))
    grid = np.array([(1.25 * i, 1.25 * j) for i in range(side) for j in range(side)])
    pick = rng.permutation(len(grid))[:n]
    start = grid[pick] + rng.uniform(-0.2, 0.2, (n, 2))
    goal = grid[rng.permutation(pick)]
    return start.astype(np.float32), goal.astype(np.float32)


def run(start, goal, steps: int, **orca) -> dict:
    n = len(start)
    pos, vel = start.copy(), np.zeros((n, 2), np.float32)
    call, step_t = [], []
    track = np.empty((steps + 1, n, 2), np.float32)
    track[0] = pos
    rng = np.random.default_rng(1)
    c0 = time.process_time()
    for s in range(steps):
        t0 = time.perf_counter()
        pref = av.preferred_towards(pos, goal, SPEED, DT)
        ang = rng.uniform(0, 2 * np.pi, n)  # RVO2's 1 mm/s symmetry breaking
        pref += (np.stack([np.cos(ang), np.sin(ang)], 1) * rng.uniform(0, 1e-3, (n, 1))).astype(np.float32)
        t1 = time.perf_counter()
        vel = av.orca_velocities(pos, vel, pref, RADIUS, SPEED, dt=DT, **orca)
        t2 = time.perf_counter()
        pos = pos + vel * np.float32(DT)
        track[s + 1] = pos
        call.append(t2 - t1)
        step_t.append(time.perf_counter() - t0)
    cpu = time.process_time() - c0
    return {"call": np.array(call), "step": np.array(step_t), "cpu": cpu, "track": track}


def ms(x) -> str:
    return f"{x * 1e3:.2f} ms"


def run_scene(start, goal, steps: int, quality: bool) -> None:
    for name, kw in (("ORCA + passes (default)", {}),
                     ("plain ORCA (RVO2)", dict(dense_pass=False, contact_iterations=0))):
        r = run(start, goal, steps, **kw)
        c = r["call"]
        print(f"  {name}: ORCA call per step best {ms(c.min())}, median {ms(np.median(c))}, "
              f"mean {ms(c.mean())}, worst {ms(c.max())}; whole step mean {ms(r['step'].mean())}; "
              f"{steps} steps {r['step'].sum():.2f} s wall, {r['cpu']:.2f} s CPU")
        if quality:
            tr = r["track"]
            err = np.linalg.norm(tr[-1] - goal, axis=1)
            print(f"    closest two agents over the run {av.min_distance(tr):.3f} m; at the end "
                  f"{(err < 0.05).sum()} / {len(err)} on their goals (< 5 cm), {(err < 2.0).sum()} within 2 m, "
                  f"median distance left {np.median(err):.1f} m")


def reference(start, goal) -> None:
    """The all-pairs search on the first 20 steps: the same result, O(n^2)."""
    pos, vel = start.copy(), np.zeros_like(start)
    t_grid, t_ref = [], []
    for _ in range(20):
        pref = av.preferred_towards(pos, goal, SPEED, DT)
        t0 = time.perf_counter()
        a = av.orca_velocities(pos, vel, pref, RADIUS, SPEED, dt=DT)
        t1 = time.perf_counter()
        b = av.orca_velocities(pos, vel, pref, RADIUS, SPEED, dt=DT, search="all_pairs")
        t2 = time.perf_counter()
        assert np.array_equal(a, b)
        t_grid.append(t1 - t0)
        t_ref.append(t2 - t1)
        vel, pos = a, pos + a * np.float32(DT)
    print(f"  all-pairs reference (first 20 steps): {ms(np.median(t_ref))} per step vs grid "
          f"{ms(np.median(t_grid))}, identical results")


def scaling(rng) -> None:
    print("scaling (uniform random scene, 1 agent per 2 m^2, random velocities, 20 calls each):")
    for n in (250, 500, 1000, 2000, 4000, 8000):
        side = np.sqrt(2.0 * n)
        p = rng.uniform(0, side, (n, 2)).astype(np.float32)
        v = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        row = []
        for name, kw in (("default", {}), ("plain", dict(dense_pass=False, contact_iterations=0))):
            times = []
            for _ in range(20):
                t0 = time.perf_counter()
                av.orca_velocities(p, v, v, RADIUS, SPEED, dt=DT, **kw)
                times.append(time.perf_counter() - t0)
            best = float(np.min(times))
            row.append(f"{name} best {ms(best)} ({best / n * 1e6:.2f} us/agent), median {ms(np.median(times))}")
        print(f"  {n:5d} agents: " + "; ".join(row))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-quality", action="store_true", help="skip the closest-distance scan")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    try:
        cpu = subprocess.run(["sh", "-c", "grep -m1 'model name' /proc/cpuinfo | cut -d: -f2"],
                             capture_output=True, text=True).stdout.strip()
    except OSError:
        cpu = ""
    print(f"machine: {cpu or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load {os.getloadavg()[0]:.2f}")
    for scene, make in (("four-way crossing (4 x n/4 from the sides of a square, 30 m each)", crossing_scene),
                        ("random crossing (random start and goal points in a square)", random_scene)):
        start, goal = make(args.agents, rng)
        free = np.linalg.norm(goal - start, axis=1) / SPEED
        print(f"scene: {args.agents} agents, {scene}; {args.steps} steps of {DT} s, one thread; "
              f"free walking time median {np.median(free):.1f} s, max {free.max():.1f} s")
        run_scene(start, goal, args.steps, not args.no_quality)
        reference(start, goal)
    scaling(rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
