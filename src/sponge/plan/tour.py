"""Visiting order of the presses: an open path from an optional start, by 2-opt or near optimal."""

from __future__ import annotations

import itertools

import numpy as np

from sponge.sim.frames import half_turn_yaw


def path_length(positions: np.ndarray, order, start=None) -> float:
    """Length of the open path through ``positions[order]`` (from ``start`` when given), m."""
    path = positions[np.asarray(order, dtype=int)]
    if start is not None and len(path):
        path = np.vstack([np.asarray(start, dtype=float)[None], path])
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def _distances(positions: np.ndarray, start) -> np.ndarray:
    """Distance matrix with node 0 as the start (the given pose, or a free start at distance 0)."""
    n = len(positions)
    d = np.zeros((n + 1, n + 1))
    d[1:, 1:] = np.linalg.norm(positions[:, None] - positions[None], axis=2)
    if start is not None:
        d[0, 1:] = d[1:, 0] = np.linalg.norm(positions - np.asarray(start, dtype=float), axis=1)
    return d


def two_opt(positions: np.ndarray, start=None, order=None) -> np.ndarray:
    """Open path improved by 2-opt segment reversals until none shortens it (the paper's tour)."""
    n = len(positions)
    order = np.arange(n) if order is None else np.asarray(order, dtype=int)
    if n < 3:
        return order
    d = _distances(positions, start)
    route = np.concatenate([[0], order + 1])  # node 0 is the start; the path ends anywhere
    improved = True
    while improved:
        improved = False
        for i in range(1, len(route) - 1):
            a, b = route[i - 1], route[i]
            # Reversing route[i..j]: edges (a,b) and (c,e) become (a,c) and (b,e); the last edge is free.
            c = route[i + 1:]
            e = np.append(route[i + 2:], -1)
            old = d[a, b] + np.where(e >= 0, d[c, np.maximum(e, 0)], 0.0)
            new = d[a, c] + np.where(e >= 0, d[b, np.maximum(e, 0)], 0.0)
            gain = old - new
            j = int(np.argmax(gain))
            if gain[j] > 1e-12:
                route[i:i + j + 2] = route[i:i + j + 2][::-1]
                improved = True
    return route[1:] - 1


def shortest_tour(positions: np.ndarray, start=None, time_limit: float | None = None) -> np.ndarray:
    """Open path through ``positions`` (from ``start`` when given), near optimal, polished by 2-opt.

    A travelling-salesman tour by ``fast_tsp`` (exact up to 20 nodes, local search beyond) on a
    closed tour that encodes the open path: without a start, node 0 is a free start at distance 0
    from every press; with one, a dummy end node is joined to the start at no cost and to every
    press at a cost C above the longest distance, so that every tour that does not pass from the
    dummy to the start costs more than the best one that does (a tour that visits both ends of the
    path from the start saves at most one distance and pays C once more). ``time_limit``: seconds for
    the local search; None: 20 ms plus 0.2 ms per press (on random sets of 18-150 presses on the
    built-in dishes the shortest path of every method tried, within 0.03% of LKH-3; BENCHMARKS.md).
    """
    import fast_tsp

    n = len(positions)
    if n < 3:
        return two_opt(positions, start)
    if time_limit is None:
        time_limit = 0.02 + 0.0002 * n
    d = _distances(positions, start)
    # fast_tsp takes integer distances up to 65535: the longest becomes 30000 (C at most 30001).
    scaled = np.round(d * (30000 / max(d.max(), 1e-12))).astype(np.int64)
    if start is not None:
        dummy = n + 1
        scaled = np.pad(scaled, ((0, 1), (0, 1)), constant_values=int(scaled.max()) + 1)
        scaled[0, dummy] = scaled[dummy, 0] = scaled[dummy, dummy] = 0
    tour = fast_tsp.find_tour(scaled.tolist(), duration_seconds=time_limit)
    k = tour.index(0)
    tour = tour[k:] + tour[:k]  # from node 0 (the start)
    if start is not None and tour[1] == dummy:  # walk it the other way round: the dummy comes last
        tour = [0] + tour[1:][::-1]
    path = _twins_by_index(positions, np.array([node for node in tour[1:] if node <= n]) - 1)
    if start is None and path[0] > path[_run_starts(positions[path])[-1]]:
        # Either way round is as long; fast_tsp's search picks one at random, and which way the
        # sponge slides changes what a sliding execution covers, so plans must pick the same one:
        # the path starts at the end whose press (the first of its twins) comes first.
        path = _twins_by_index(positions, path[::-1])
    return _twins_by_index(positions, two_opt(positions, start, path))


def _run_starts(values: np.ndarray) -> np.ndarray:
    """Where each run of equal consecutive entries (rows, for a 2-D array) of ``values`` begins."""
    rows = np.asarray(values).reshape(len(values), -1)
    return np.flatnonzero(np.r_[True, np.any(rows[1:] != rows[:-1], axis=1)])


def _twins_by_index(positions: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``order`` with each run of presses at one position (twins) sorted by index.

    Twins are zero apart, so the search returns them in any order; what walks the tour
    (``shorten_tour`` drops the first of two presses it finds redundant) must see the same order
    every time.
    """
    order = np.asarray(order, dtype=int).copy()
    starts = _run_starts(positions[order])
    for begin, end in zip(starts, np.r_[starts[1:], len(order)]):
        order[begin:end] = np.sort(order[begin:end])
    return order


def yaw_turn(a, b):
    """How far the tool turns from yaw ``a`` to ``b`` (radians), the short way round: the sponge is symmetric
    under a half turn, so no turn is more than a quarter."""
    return np.abs(half_turn_yaw(np.asarray(b, dtype=float) - np.asarray(a, dtype=float)))


def order_twins(indices, yaws) -> np.ndarray:
    """Visiting order that keeps the points' order and orders the presses at one point to turn the tool least.

    Presses at the same point (twins, at other yaws) are zero apart, so a tour leaves their order to
    chance (``fast_tsp``'s search); a sliding execution does not: the tool turns in place from one
    to the next and along the slides into and out of them, and slides that turn more fail more
    (``sim/slide.py``). Each run of consecutive presses at one point is ordered so that the whole
    path's turning (into every run, within it and out of it) is least, by dynamic programming over
    the runs; among equal orders the one with the yaws ascending first wins, so the order does not
    depend on how the runs came in.
    """
    indices, yaws = np.asarray(indices, dtype=int), np.asarray(yaws, dtype=float)
    if len(indices) < 2:
        return np.arange(len(indices))
    runs = np.split(np.arange(len(indices)), _run_starts(indices)[1:])
    # options[r]: the orders of run r, each with its turning inside the run; cost[r][o]: the least
    # turning of the path up to the end of run r when run r is visited in its order o.
    options, cost, back = [], [], []
    for r, run in enumerate(runs):
        run = run[np.argsort(yaws[run], kind="stable")]
        orders = [np.array(p) for p in itertools.permutations(run)]
        inside = [float(yaw_turn(yaws[o[:-1]], yaws[o[1:]]).sum()) for o in orders]
        if r == 0:
            cost.append(np.array(inside))
            back.append(np.zeros(len(orders), dtype=int))
        else:
            last = np.array([yaws[o[-1]] for o in options[-1]])
            into = np.array([[float(yaw_turn(y, yaws[o[0]])) for o in orders] for y in last])  # (previous, this)
            total = cost[-1][:, None] + into
            back.append(np.argmin(total, axis=0))  # argmin keeps the first of equal totals
            cost.append(total[back[-1], np.arange(len(orders))] + inside)
        options.append(orders)
    picked = [int(np.argmin(cost[-1]))]
    for r in range(len(runs) - 1, 0, -1):
        picked.append(int(back[r][picked[-1]]))
    return np.concatenate([options[r][o] for r, o in enumerate(picked[::-1])])
