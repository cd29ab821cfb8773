"""The motion graph of one action: primitives as nodes, transitions seen in the data as edges.

Built from the primitive sequences that segmentation finds in the training files
(``MotionGraph.from_sequences``): an edge a -> b counts how often primitive b directly
followed primitive a; the begin nodes (first primitive of a sequence, a start from
standing) and end nodes (last primitive, a stop to standing) are counted too.

``walk(steps, rng)`` draws a random walk of exactly ``steps`` primitives that starts at a
begin node and ends at an end node, choosing each transition with its observed
probability among the transitions that can still finish in the remaining steps.
Where the data held no begin (or end) primitive at all, walks may begin (end) at any
node instead (``stands`` tells). The graph serialises to a JSON-friendly dict (``to_dict``/``from_dict``) kept in the
style library's metadata.
"""
from __future__ import annotations

from collections import Counter
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np


class MotionGraph:
    """Directed graph of motion primitives with transition counts."""

    def __init__(self, action: str, nodes: Sequence[str],
                 edges: Mapping[Tuple[str, str], int],
                 begin: Mapping[str, int], end: Mapping[str, int]):
        self.action = action
        self.nodes: List[str] = list(nodes)
        self.edges: Dict[Tuple[str, str], int] = {k: int(v) for k, v in edges.items() if v > 0}
        self.begin: Dict[str, int] = {k: int(v) for k, v in begin.items() if v > 0}
        self.end: Dict[str, int] = {k: int(v) for k, v in end.items() if v > 0}
        known = set(self.nodes)
        for (a, b) in self.edges:
            if a not in known or b not in known:
                raise ValueError(f"motion graph '{action}': edge {a} -> {b} names an unknown node")
        for name in list(self.begin) + list(self.end):
            if name not in known:
                raise ValueError(f"motion graph '{action}': begin/end node {name} is unknown")

    # -- construction ------------------------------------------------------------------
    @classmethod
    def from_sequences(cls, action: str, sequences: Iterable[Sequence[str]],
                       begin_prefix: str = "begin", end_prefix: str = "end") -> "MotionGraph":
        """Count transitions in primitive-name sequences (one per file or clean run).
        A sequence starts from standing when its first primitive's short name starts with
        begin_prefix and stops to standing when its last one starts with end_prefix;
        sequences that do not still contribute their transitions."""
        edges: Counter = Counter()
        begin: Counter = Counter()
        end: Counter = Counter()
        nodes: List[str] = []
        for seq in sequences:
            seq = list(seq)
            for name in seq:
                if name not in nodes:
                    nodes.append(name)
            for a, b in zip(seq[:-1], seq[1:]):
                edges[(a, b)] += 1
            if seq and short_name(seq[0]).startswith(begin_prefix):
                begin[seq[0]] += 1
            if seq and short_name(seq[-1]).startswith(end_prefix):
                end[seq[-1]] += 1
        nodes.sort()
        return cls(action, nodes, edges, begin, end)

    # -- queries -----------------------------------------------------------------------
    def successors(self, node: str) -> Dict[str, float]:
        """Transition probabilities out of node (empty for a dead end)."""
        out = {b: c for (a, b), c in self.edges.items() if a == node}
        total = float(sum(out.values()))
        return {b: c / total for b, c in out.items()} if total else {}

    def begin_nodes(self) -> Dict[str, int]:
        """Begin nodes with counts; when the data showed none (every clip started mid-walk),
        every node that has successors, weighted by its out-count."""
        if self.begin:
            return self.begin
        out: Counter = Counter()
        for (a, _), c in self.edges.items():
            out[a] += c
        return dict(out)

    def end_nodes(self) -> Dict[str, int]:
        """End nodes with counts; when the data showed none, every node with predecessors."""
        if self.end:
            return self.end
        inc: Counter = Counter()
        for (_, b), c in self.edges.items():
            inc[b] += c
        return dict(inc)

    @property
    def stands(self) -> bool:
        """True when walks really begin and end with begin/end (standing) primitives."""
        return bool(self.begin) and bool(self.end)

    def _can_finish(self, max_steps: int) -> np.ndarray:
        """ok[k, i]: from node i a walk of exactly k more primitives (k >= 1 counting i)
        can end at an end node."""
        n = len(self.nodes)
        idx = {name: i for i, name in enumerate(self.nodes)}
        ok = np.zeros((max_steps + 1, n), dtype=bool)
        for name in self.end_nodes():
            ok[1, idx[name]] = True
        succ = [[idx[b] for (a, b) in self.edges if a == name] for name in self.nodes]
        for k in range(2, max_steps + 1):
            for i in range(n):
                ok[k, i] = any(ok[k - 1, j] for j in succ[i])
        return ok

    def possible_lengths(self, max_steps: int = 64) -> List[int]:
        """Walk lengths (1..max_steps) that can go from a begin node to an end node."""
        ok = self._can_finish(max_steps)
        idx = {name: i for i, name in enumerate(self.nodes)}
        return [k for k in range(1, max_steps + 1)
                if any(ok[k, idx[b]] for b in self.begin_nodes())]

    def nearest_length(self, steps: int) -> int:
        """The feasible walk length closest to steps (ties: the longer one)."""
        lengths = self.possible_lengths(max(8, int(steps) + 4))
        if not lengths:
            raise ValueError(f"motion graph '{self.action}' admits no walk from standing to standing")
        return min(lengths, key=lambda n: (abs(n - steps), -n))

    def walk(self, steps: int, rng: Optional[np.random.Generator] = None,
             exact: bool = True) -> List[str]:
        """A random walk of exactly `steps` primitives from a begin node to an end node
        (exact=False: of the feasible length nearest to steps when steps is not feasible,
        e.g. an even count when the data only showed begin and end steps on one foot)."""
        if not exact and isinstance(steps, (int, np.integer)) and steps >= 1:
            steps = self.nearest_length(int(steps))
        if not isinstance(steps, (int, np.integer)) or steps < 1:
            raise ValueError(f"steps must be a positive integer, got {steps!r}")
        if not self.nodes or not self.edges and not (self.begin and self.end):
            raise ValueError(f"motion graph '{self.action}' is empty: no transition was seen")
        rng = rng if rng is not None else np.random.default_rng()
        ok = self._can_finish(int(steps))
        idx = {name: i for i, name in enumerate(self.nodes)}
        starts = [(b, c) for b, c in self.begin_nodes().items() if ok[steps, idx[b]]]
        if not starts:
            lengths = self.possible_lengths(max(8, int(steps) + 4))
            raise ValueError(f"motion graph '{self.action}': no walk of exactly {steps} primitives "
                             f"goes from standing to standing; possible lengths include {lengths[:8]}")
        path = [self._choose(starts, rng)]
        for remaining in range(steps - 1, 0, -1):
            options = [(b, p) for b, p in self.successors(path[-1]).items() if ok[remaining, idx[b]]]
            path.append(self._choose(options, rng))
        return path

    def resized(self, walk: Sequence[str], steps: int) -> Optional[List[str]]:
        """`walk` made `steps` primitives long, keeping all its primitives but the last two
        (or fewer, to shrink) and ending it the most likely way; None when the graph admits
        no such walk."""
        steps = int(steps)
        keep = min(len(walk) - 2, steps - 1)
        if keep < 1:
            return None
        ok = self._can_finish(steps)
        idx = {name: i for i, name in enumerate(self.nodes)}
        path = list(walk[:keep])
        for remaining in range(steps - keep, 0, -1):
            options = sorted(((p, b) for b, p in self.successors(path[-1]).items()
                              if ok[remaining, idx[b]]), key=lambda o: (-o[0], o[1]))
            if not options:
                return None
            path.append(options[0][1])
        return path

    @staticmethod
    def _choose(options: Sequence[Tuple[str, float]], rng: np.random.Generator) -> str:
        w = np.array([max(float(p), 0.0) for _, p in options], dtype=np.float64)
        w = w / w.sum() if w.sum() > 0 else np.full(len(options), 1.0 / len(options))
        return options[int(rng.choice(len(options), p=w))][0]

    # -- serialisation -----------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-friendly form (kept in the library metadata)."""
        return {"action": self.action, "nodes": list(self.nodes),
                "edges": [[a, b, c] for (a, b), c in sorted(self.edges.items())],
                "begin": dict(sorted(self.begin.items())), "end": dict(sorted(self.end.items()))}

    @classmethod
    def from_dict(cls, data: Mapping) -> "MotionGraph":
        """Inverse of to_dict; raises ValueError naming what is missing."""
        try:
            return cls(str(data["action"]), list(data["nodes"]),
                       {(str(a), str(b)): int(c) for a, b, c in data["edges"]},
                       dict(data["begin"]), dict(data["end"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"motion graph: malformed description ({exc})") from None

    def __repr__(self) -> str:
        return (f"MotionGraph({self.action!r}, {len(self.nodes)} nodes, {len(self.edges)} edges, "
                f"begin={sorted(self.begin)}, end={sorted(self.end)})")


def short_name(name: str) -> str:
    """'walk_leftStance' -> 'leftStance'."""
    return name.split("_", 1)[1] if "_" in name else name
