"""Reciprocal collision avoidance for crowds: ORCA velocities (C core, ``ls_crowd.h``).

Agents are discs on the ground plane, positions and velocities as ``(x, z)`` in metres
(core space: Y up). :func:`orca_velocities` gives every agent the velocity closest to its
preferred one, within its max speed, that keeps it clear of its neighbours for the time
horizon, each pair sharing the avoidance (ORCA, van den Berg et al. 2011, as in RVO2):

* the neighbours of an agent are the ``max_neighbors`` nearest ones closer than
  ``neighbor_dist``, found through a hashed uniform grid (linear in the number of agents);
* agents that already overlap get a velocity that separates them within one ``dt``;
* where the constraints cannot all be met (dense crowds) the velocity that least
  violates the worst of them is taken, so a velocity is always returned;
* two passes for dense crowds (on by default; off, the result is plain RVO2): the
  neighbours of an agent whose constraints could not all be met avoid the motion it chose
  fully, and where two discs would still overlap after the step their end points are
  pushed apart (each by its share, within its max speed). 4 x 10 agents crossing at a
  right angle, radius 0.25: closest centres 0.39-0.42 m with plain ORCA, 0.475-0.49 m with
  the passes (4 x 250: 0.31 against 0.455 m);
* ``max_speed`` 0 makes an agent static (new velocity 0); its neighbours then take the
  whole avoidance instead of half. ``responsibility`` weights share it unevenly: agent i
  takes ``w_i / (w_i + w_j)`` of the conflict with j; an agent of weight 0 does not avoid
  at all (it keeps its preferred velocity, clipped) and the others avoid it fully.

ORCA plans no routes: an agent heading exactly at the centre of one that stands still
slows down and stops in front of it (perfect symmetry, as in RVO2); a random offset of
about 1 mm/s in the preferred velocities breaks such ties (:func:`simulate`'s ``perturb``).

One call computes one step for all agents; a simulation calls it once per step::

    vel = np.zeros((n, 2), np.float32)
    for _ in range(steps):
        pref = towards_goals(pos)                    # (n, 2), m/s
        vel = orca_velocities(pos, vel, pref, 0.25, 1.5)
        pos = pos + vel * 0.1                        # dt

The C call releases the GIL and allocates its own workspace; nothing is kept between calls.
"""
from __future__ import annotations

from typing import Optional, Union

import numpy as np

from . import _native

ArrayLike = Union[np.ndarray, float, "list[float]"]

#: Defaults for walking people (radius ~0.25 m, ~1.3 m/s), as ``ls_orca_default_params``.
TIME_HORIZON = 2.0
NEIGHBOR_DIST = 5.0
MAX_NEIGHBORS = 10
DT = 0.1
CONTACT_ITERATIONS = 4

SEARCH = {"grid": 0, "all_pairs": 1}


def _vectors(a, name: str, n: Optional[int]) -> np.ndarray:
    arr = np.asarray(a)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(f"{name} must be a real-valued array, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 2 or (n is not None and arr.shape[0] != n):
        want = f"({n}, 2)" if n is not None else "(N, 2)"
        raise ValueError(f"{name} must have shape {want} (x, z per agent), got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def _per_agent(a, name: str, n: int) -> np.ndarray:
    arr = np.asarray(a)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise TypeError(f"{name} must be a number or a real-valued array, got dtype {arr.dtype}")
    if arr.ndim == 0:
        arr = np.full(n, arr, dtype=np.float32)
    elif arr.shape != (n,):
        raise ValueError(f"{name} must be a number or have shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def orca_velocities(positions, velocities, preferred, radius: ArrayLike, max_speed: ArrayLike,
                    time_horizon: float = TIME_HORIZON, neighbor_dist: float = NEIGHBOR_DIST,
                    max_neighbors: int = MAX_NEIGHBORS, dt: float = DT, *,
                    responsibility: Optional[ArrayLike] = None, search: str = "grid",
                    dense_pass: bool = True, contact_iterations: int = CONTACT_ITERATIONS,
                    forward_only: bool = False, forward: Optional[ArrayLike] = None) -> np.ndarray:
    """New velocities (N, 2) float32 of N agents for one step of ``dt`` (ORCA, see the module doc).

    positions, velocities, preferred: (N, 2) arrays, ``(x, z)`` in m and m/s: where the
    agents are, how they move now (last step's result) and how they would like to move.
    radius (m, > 0) and max_speed (m/s, >= 0; 0 = static agent): a number for all agents or
    an (N,) array. time_horizon (s): conflicts sooner than this are avoided; neighbor_dist
    (m): only neighbours closer than this are seen, at most ``max_neighbors`` (the nearest);
    dt (s): the step the velocities will be applied for.

    Keyword-only: responsibility, None (all 1) or weights >= 0, a number or (N,);
    search, "grid" (default, linear in N) or "all_pairs" (O(N^2), the reference: the same
    result bit for bit); dense_pass, re-plan around agents whose constraints could not all
    be met; contact_iterations (0..1000), sweeps of the pass that removes overlaps left at
    the end of the step. ``dense_pass=False, contact_iterations=0`` is plain ORCA (RVO2);
    forward_only, never a velocity against the preferred one (v . preferred >= 0, kept
    exactly): agents slow down, stop or side-step but do not back away; forward, None,
    (N, 2) or (N, K <= 4, 2): with forward_only, more directions each agent keeps
    (v . forward >= 0 for each as well; zeros: none), such as its route's tangent.

    Raises ValueError (shapes, non-finite values, radius <= 0, max_speed < 0, bad
    parameters: the message names the agent and the field) or TypeError (non-numeric input).
    """
    pos = _vectors(positions, "positions", None)
    n = pos.shape[0]
    vel = _vectors(velocities, "velocities", n)
    pref = _vectors(preferred, "preferred", n)
    rad = _per_agent(radius, "radius", n)
    vmax = _per_agent(max_speed, "max_speed", n)
    resp = None if responsibility is None else _per_agent(responsibility, "responsibility", n)
    fwd, n_fwd = None, 0
    if forward is not None:
        fwd = np.asarray(forward)
        if fwd.ndim == 2:
            fwd = fwd[:, None]
        if fwd.ndim != 3 or not 1 <= fwd.shape[1] <= 4:
            raise ValueError(f"forward must have shape ({n}, 2) or ({n}, K <= 4, 2), got {fwd.shape}")
        n_fwd = fwd.shape[1]
        fwd = _vectors(fwd.reshape(-1, 2), "forward", n * n_fwd)
    if search not in SEARCH:
        raise ValueError(f"search must be one of {sorted(SEARCH)}, got {search!r}")
    max_neighbors = _int(max_neighbors, "max_neighbors", 1, 2**31 - 1)
    contact_iterations = _int(contact_iterations, "contact_iterations", 0, 1000)
    out = np.empty((n, 2), dtype=np.float32)
    _native.orca_velocities(pos, vel, pref, rad, vmax, resp, n, _float(time_horizon, "time_horizon"),
                            _float(neighbor_dist, "neighbor_dist"), max_neighbors, _float(dt, "dt"), out,
                            SEARCH[search], int(bool(dense_pass)), contact_iterations,
                            int(bool(forward_only)), fwd, n_fwd)
    return out


def _int(v, name: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(v).__name__}")
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be in {lo}..{hi}, got {v}")
    return int(v)


def _float(v, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a number, got {type(v).__name__}")
    return float(v)


def preferred_towards(positions, goals, speed: ArrayLike, dt: float = DT) -> np.ndarray:
    """Preferred velocities (N, 2) float32: towards each goal ((N, 2)) at ``speed`` (a number
    or (N,)), or just enough to land on the goal within one ``dt`` when it is nearer."""
    pos = np.asarray(positions, np.float64)
    d = np.asarray(goals, np.float64) - pos
    dist = np.linalg.norm(d, axis=1)
    s = np.minimum(np.broadcast_to(np.asarray(speed, np.float64), dist.shape), dist / dt)
    unit = np.divide(d, dist[:, None], out=np.zeros_like(d), where=dist[:, None] > 0)
    return (unit * s[:, None]).astype(np.float32)


def simulate(positions, goals, radius: ArrayLike, speed: ArrayLike, steps: int, dt: float = DT,
             max_speed: Optional[ArrayLike] = None, perturb: float = 0.0, seed: int = 0,
             **orca) -> np.ndarray:
    """Walk agents from ``positions`` towards ``goals`` ((N, 2) each) for ``steps`` steps of
    ``dt`` with ORCA, each preferred velocity pointing at the goal at ``speed`` (slower in
    the last step, so agents stop on their goals). max_speed defaults to ``speed``; agents
    of max_speed 0 stay where they are (posts, walls of discs). ``perturb`` > 0 adds a
    random offset of up to that many m/s to every walking agent's preferred velocity each
    step (RVO2's examples do so against the stalls of perfect symmetry; ``seed`` seeds it).
    ``orca`` holds further :func:`orca_velocities` options.

    Returns the positions over time, float32 (steps + 1, N, 2) (row 0 the start). A small
    reference loop for tests and benchmarks; the crowd planner drives ORCA itself.
    """
    pos = _vectors(positions, "positions", None).copy()
    n = pos.shape[0]
    goal = _vectors(goals, "goals", n)
    spd = _per_agent(speed, "speed", n)
    vmax = spd if max_speed is None else _per_agent(max_speed, "max_speed", n)
    rng = np.random.default_rng(seed)
    vel = np.zeros((n, 2), np.float32)
    step_dt = np.float32(dt)
    track = np.empty((steps + 1, n, 2), np.float32)
    track[0] = pos
    for s in range(steps):
        pref = preferred_towards(pos, goal, spd, dt)
        if perturb > 0:
            ang = rng.uniform(0.0, 2.0 * np.pi, n)
            mag = rng.uniform(0.0, perturb, n) * ((vmax > 0) & (np.linalg.norm(goal - pos, axis=1) > 0.1))
            pref = (pref + np.stack([np.cos(ang), np.sin(ang)], 1) * mag[:, None]).astype(np.float32)
        vel = orca_velocities(pos, vel, pref, radius, vmax, dt=dt, **orca)
        pos = pos + vel * step_dt
        track[s + 1] = pos
    return track


def min_distance(track, movers=None) -> float:
    """Smallest distance between two agents' centres over a track (T, N, 2), counting the
    straight motion between samples (not only the samples). movers: None (every pair), or a
    boolean (N,) mask: only pairs with at least one of them (leaves out static-static pairs
    such as the discs of one wall)."""
    tr = np.asarray(track, np.float64)
    n = tr.shape[1]
    i, j = np.triu_indices(n, 1)
    if movers is not None:
        m = np.asarray(movers, bool)
        keep = m[i] | m[j]
        i, j = i[keep], j[keep]
    if i.size == 0 or tr.shape[0] < 1:
        return float("inf")
    best = np.inf
    for t in range(max(tr.shape[0] - 1, 1)):
        a, b = tr[t], tr[min(t + 1, tr.shape[0] - 1)]
        p0 = a[j] - a[i]
        dv = (b[j] - b[i]) - p0
        vv = (dv * dv).sum(-1)
        s = np.clip(np.divide(-(p0 * dv).sum(-1), vv, out=np.zeros_like(vv), where=vv > 0), 0.0, 1.0)
        best = min(best, float(np.sqrt(((p0 + s[:, None] * dv) ** 2).sum(-1)).min()))
    return best
