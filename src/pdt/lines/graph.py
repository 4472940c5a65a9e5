"""The graph steps of `pdt.lines.polylines.extract_polylines` (see its module docstring): spur
pruning, closing loops and bridging gaps, cutting the graph into paths and cycles, and smoothing.

The graph is an adjacency list `adj` (one set of neighbours per point) over the points `p` (N, 3),
with `alive` marking the points not yet removed.
"""

from __future__ import annotations

import heapq

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["prune_spurs", "close_loops", "decompose", "smooth_path"]


def _dist(p: np.ndarray, a: int, b: int) -> float:
    return float(np.linalg.norm(p[a] - p[b]))


def _remove(adj: list[set[int]], alive: np.ndarray, node: int) -> None:
    for nb in adj[node]:
        adj[nb].discard(node)
    adj[node].clear()
    alive[node] = False


def prune_spurs(adj: list[set[int]], alive: np.ndarray, p: np.ndarray, spur_length: float) -> None:
    """Remove leaf branches shorter than spur_length, keeping >= 2 branches at every junction."""
    while True:
        branches: dict[int, list[tuple[float, list[int]]]] = {}
        for leaf in np.flatnonzero(alive).tolist():
            if len(adj[leaf]) != 1:
                continue
            nodes, prev, cur = [leaf], leaf, next(iter(adj[leaf]))
            length = _dist(p, leaf, cur)
            while len(adj[cur]) == 2:
                a, b = adj[cur]
                nxt = b if a == prev else a
                nodes.append(cur)
                length += _dist(p, cur, nxt)
                prev, cur = cur, nxt
            if len(adj[cur]) >= 3:  # a junction; otherwise a lone path, never pruned
                branches.setdefault(cur, []).append((length, nodes))
        removed = False
        for junction, found in branches.items():
            found.sort(key=lambda item: item[0])
            degree = len(adj[junction])
            for length, nodes in found:
                if length >= spur_length or degree <= 2:
                    break
                for node in nodes:
                    _remove(adj, alive, node)
                degree -= 1
                removed = True
        if not removed:
            return


def _within_geodesic(adj: list[set[int]], p: np.ndarray, source: int, limit: float) -> set[int]:
    """Nodes whose graph distance from `source` is below `limit` (bounded Dijkstra)."""
    best = {source: 0.0}
    heap = [(0.0, source)]
    done: set[int] = set()
    while heap:
        d, u = heapq.heappop(heap)
        if u in done:
            continue
        done.add(u)
        for v in adj[u]:
            dv = d + _dist(p, u, v)
            if dv < limit and dv < best.get(v, np.inf):
                best[v] = dv
                heapq.heappush(heap, (dv, v))
    return done


def close_loops(adj, alive, p, tree: cKDTree, close_tol: float, min_geodesic: float) -> bool:
    """Join each leaf to its nearest live point within close_tol that is far along the graph."""
    added = False
    for leaf in np.flatnonzero(alive).tolist():
        if len(adj[leaf]) != 1:
            continue
        near = [v for v in tree.query_ball_point(p[leaf], close_tol) if alive[v] and v != leaf and v not in adj[leaf]]
        if not near:
            continue
        close = _within_geodesic(adj, p, leaf, min_geodesic)
        far = [v for v in near if v not in close]
        if far:
            v = min(far, key=lambda v: (_dist(p, leaf, v), v))
            adj[leaf].add(v)
            adj[v].add(leaf)
            added = True
    return added


def decompose(adj: list[set[int]], alive: np.ndarray) -> list[tuple[list[int], bool, bool]]:
    """Cut the graph into (path, closed, anchored) between endpoints/junctions, plus pure cycles.

    anchored: a closed path that starts at a junction (its first point must stay fixed)."""
    degree = np.array([len(a) for a in adj])
    used: set[tuple[int, int]] = set()
    out = []

    def walk(start: int, first: int) -> list[int]:
        path, prev, cur = [start], start, first
        used.add((min(start, first), max(start, first)))
        while degree[cur] == 2 and cur != start:
            a, b = adj[cur]
            nxt = b if a == prev else a
            path.append(cur)
            used.add((min(cur, nxt), max(cur, nxt)))
            prev, cur = cur, nxt
        path.append(cur)
        return path

    live = np.flatnonzero(alive).tolist()
    for s in live:
        if degree[s] == 2:
            continue
        if degree[s] == 0:
            out.append(([s], False, False))
            continue
        for nb in sorted(adj[s]):
            if (min(s, nb), max(s, nb)) in used:
                continue
            path = walk(s, nb)
            if path[-1] == s:
                out.append((path[:-1], True, True))
            else:
                out.append((path, False, False))
    for s in live:  # what is left are components where every node has degree 2: pure cycles
        if degree[s] != 2 or any((min(s, v), max(s, v)) in used for v in adj[s]):
            continue
        path = walk(s, min(adj[s]))
        out.append((path[:-1], True, False))
    return out


def smooth_path(q: np.ndarray, closed: bool, anchored: bool, passes: int) -> np.ndarray:
    q = q.copy()
    if len(q) < 3:
        return q
    for _ in range(passes):
        if closed:
            new = 0.25 * np.roll(q, 1, axis=0) + 0.5 * q + 0.25 * np.roll(q, -1, axis=0)
            if anchored:
                new[0] = q[0]
            q = new
        else:
            q[1:-1] = 0.25 * q[:-2] + 0.5 * q[1:-1] + 0.25 * q[2:]
    return q
