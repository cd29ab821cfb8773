#!/usr/bin/env python3
"""Crowd benchmark and acceptance scenarios (issue 13), judged on the synthesised motion.

Scenarios (``--scenario``):

- ``route``: single agents along a 21 m route with two 90-degree corners (1 m radius) and
  an S-bend: the hips' distance from the route (mean, max) and the distance of the stop
  from the goal;
- ``corridor``: 2 x 25 agents crossing head-on in a 6 m wide corridor (20 m long);
- ``crossing``: 4 x 10 agents crossing at a right angle (two streams each way);
- ``scale``: N agents (``--agents``, default 1,000) over about 300 frames: planning,
  avoidance and synthesis timed on one thread, peak memory.

For each: the closest two agents' hips over time (on the ground plane), every agent's
arrival (distance of its stop from its goal) and time against its free walking time, and
with ``../shared/eval`` present the evaluator's foot figures of the exported walks.

    /usr/bin/python3 bench/crowd.py --library LIB [--scenario corridor] [--style elderly]
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

from locostyle import agents as ag  # noqa: E402
from locostyle import export, synthesis  # noqa: E402
from locostyle.library import Library  # noqa: E402

EVALUATOR = ROOT.parent / "shared" / "eval" / "evaluate.py"


def route_with_corners() -> np.ndarray:
    """About 21 m: north 5 m, right turn (1 m radius), east 5 m, left turn, north 2 m, then
    an S-bend 1.2 m aside over 6 m."""
    def arc(cx, cz, a0, a1):
        a = np.linspace(a0, a1, 12)
        return np.stack([cx + np.cos(a), cz + np.sin(a)], 1)
    s = np.linspace(0.0, 1.0, 30)
    parts = [np.array([[0.0, 0.0], [0.0, 5.0]]), arc(1.0, 5.0, math.pi, math.pi / 2),
             np.array([[1.0, 6.0], [6.0, 6.0]]), arc(6.0, 7.0, -math.pi / 2, 0.0),
             np.array([[7.0, 7.0], [7.0, 9.0]]),
             np.stack([7.0 + 1.2 * s * s * (3 - 2 * s), 9.0 + 6.0 * s], 1)]
    p = np.concatenate(parts)
    return p[np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-6])]


def corridor(n_per_side: int = 25, width: float = 6.0, length: float = 20.0, seed: int = 0):
    """Two groups crossing head-on: n agents each side in rows of five across the width."""
    rng = np.random.default_rng(seed)
    out = []
    cols = 5
    rows = int(math.ceil(n_per_side / cols))
    for side in (0, 1):
        for i in range(n_per_side):
            x = -width / 2 + (i % cols + 0.5) * width / cols + rng.uniform(-0.1, 0.1)
            row = i // cols
            z0 = -row * 0.9 - 0.5                  # rows one behind the other ...
            z1 = length + 0.5 + (rows - 1 - row) * 0.9   # ... and the same formation at the far end
            a = (x, z0) if side == 0 else (x, length - z0)
            b = (x, z1) if side == 0 else (x, length - z1)
            out.append(ag.Agent(route=np.array([a, b]), group=side))
    return out


def crossing(n_per_stream: int = 10, length: float = 16.0, seed: int = 0):
    """Four streams: north, south, east, west, crossing in the middle at right angles."""
    rng = np.random.default_rng(seed)
    out = []
    half = length / 2
    rows = int(math.ceil(n_per_stream / 2))
    for d in range(4):
        ang = d * math.pi / 2
        fwd = np.array([math.sin(ang), math.cos(ang)])
        side = np.array([fwd[1], -fwd[0]])
        for i in range(n_per_stream):
            # two lanes per stream, on the right of its direction (streams pass each other)
            lane = 0.8 + (i % 2) * 1.0 + rng.uniform(-0.1, 0.1)
            row = i // 2
            a = -fwd * (half + row * 1.0) + side * lane
            b = fwd * (half + (rows - 1 - row) * 1.0) + side * lane   # the formation kept
            out.append(ag.Agent(route=np.array([a, b]), group=d))
    return out


def scale_pairs(n: int, seed: int = 0, size: float = 60.0):
    """n (start, goal) ground points (x, z): starts on a grid over `size` metres, each goal
    9 m away in a random direction (also bench/crowd_blender.py's --scale scene)."""
    rng = np.random.default_rng(seed)
    side = int(math.ceil(math.sqrt(n)))
    spacing = size / side
    out = []
    for i in range(n):
        a = np.array([(i % side) * spacing, (i // side) * spacing])
        ang = rng.uniform(0, 2 * math.pi)
        out.append((a, a + 9.0 * np.array([math.sin(ang), math.cos(ang)])))
    return out


def scale_scene(n: int, seed: int = 0, size: float = 60.0):
    """n agents on a grid walking to random goals about 10 m away (about 300 frames)."""
    return [ag.Agent(route=np.array([a, b])) for a, b in scale_pairs(n, seed, size)]


def end_speed_m_s(positions: np.ndarray, frame_time: float, seconds: float = 0.1) -> float:
    """The fastest any of the hips and the foot joints moves over the walk's last
    ``seconds`` (m/s): about 0 when the agent arrives standing."""
    from locostyle import skeleton as sk
    k = max(2, int(round(seconds / frame_time)) + 1)
    p = np.asarray(positions)[-k:][:, [0, sk.FOOT_L, sk.TOES_L, sk.FOOT_R, sk.TOES_R]]
    return float((np.linalg.norm(np.diff(p, axis=0), axis=2) / frame_time).max())


def judge(lib, agents, motions, plans) -> dict:
    """The closest approach, arrivals and timing of synthesised motions."""
    trip = [(g.positions, g.frame_time, a.delay) for a, g in zip(agents, motions)]
    closest, per_frame = ag.closest_approach(trip)
    routes = [a.route if p.route is None else p.route for a, p in zip(agents, plans)]
    stop = np.array([np.linalg.norm(g.positions[-1, 0, [0, 2]] - r[-1])
                     for r, g in zip(routes, motions)])
    free = np.array([synthesis.Polyline(r).length / p.speed for r, p in zip(routes, plans)])
    took = np.array([g.n_frames * g.frame_time for g in motions])
    end_speed = np.array([end_speed_m_s(g.positions, g.frame_time) for g in motions])
    near = []     # when the hips first come within 2 m of the goal (s from the agent's start)
    for r, g in zip(routes, motions):
        d = np.linalg.norm(g.positions[:, 0, [0, 2]] - r[-1], axis=1)
        near.append(np.argmax(d < 2.0) * g.frame_time if (d < 2.0).any() else np.inf)
    return {"end_speed_max_m_s": float(end_speed.max()),
            "within_2_m_time_ratio_max": float((np.array(near) / free).max()),"agents": len(agents), "closest_m": closest,
            "share_of_frames_closer_than_0.45_m": float((per_frame < 0.45).mean()), "stop_from_goal_max_m": float(stop.max()),
            "stop_from_goal_mean_m": float(stop.mean()), "time_ratio_max": float((took / free).max()),
            "time_ratio_mean": float((took / free).mean())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", required=True)
    ap.add_argument("--scenario", default="corridor", choices=["route", "corridor", "crossing", "scale"])
    ap.add_argument("--style", default="neutral")
    ap.add_argument("--agents", type=int, default=1000)
    ap.add_argument("--no-avoid", action="store_true")
    ap.add_argument("--own-goals", action="store_true",
                    help="every agent keeps its own goal (no groups sharing their goals)")
    ap.add_argument("--seed", type=int, default=0, help="the scene's seed (corridor, crossing)")
    ap.add_argument("--replans", type=int, default=ag.REPLANS,
                    help="re-plans where walks still come too close (agents.walk_crowd)")
    ap.add_argument("--out", default=None, help="write the walks as BVH here")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    lib = Library.load(args.library)
    res = {"scenario": args.scenario, "style": args.style, "date": time.strftime("%Y-%m-%d %H:%M")}
    if args.scenario == "route":
        route = route_with_corners()
        poly = synthesis.Polyline(route)
        rows = []
        for k in range(8):
            g = synthesis.generate_motion(lib, style=args.style, seed=500 + k, path=route,
                                          arrive="stand")
            d, _ = poly.distance(g.positions[:, 0, [0, 2]].astype(np.float64))
            rows.append((d.mean(), d.max(), float(np.linalg.norm(g.positions[-1, 0, [0, 2]] - route[-1])),
                         end_speed_m_s(g.positions, g.frame_time)))
            if args.out:
                Path(args.out).mkdir(parents=True, exist_ok=True)
                export.write_bvh(Path(args.out) / f"route_{k:02d}.bvh", g.positions, lib.skeleton,
                                 g.frame_time)
        r = np.array(rows)
        res.update(mean_m=float(r[:, 0].mean()), max_m=float(r[:, 1].max()), stop_max_m=float(r[:, 2].max()),
                   end_speed_max_m_s=float(r[:, 3].max()))
    else:
        make = {"corridor": lambda: corridor(seed=args.seed), "crossing": lambda: crossing(seed=args.seed),
                "scale": lambda: scale_scene(args.agents)}[args.scenario]
        agents = make()
        for a in agents:
            a.style = args.style
            if args.own_goals:
                a.group = None
        stats = {}
        plans, motions = ag.walk_crowd(lib, agents, avoid=not args.no_avoid, stats=stats,
                                       replans=args.replans)
        res.update(judge(lib, agents, motions, plans))
        res.update(stats, peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
        if args.out:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            for k, g in enumerate(motions):
                export.write_bvh(out / f"agent_{k:04d}.bvh", g.positions, lib.skeleton, g.frame_time)
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
