"""Visiting order of the presses: an open path from an optional start, 2-opt or OR-Tools routing."""

from __future__ import annotations

import numpy as np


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


def routing_tour(positions: np.ndarray, start=None, time_limit: float | None = None) -> np.ndarray:
    """Open path by OR-Tools routing (guided local search, time-limited), polished by 2-opt.

    The search runs for ``time_limit`` seconds; None: 5 ms per press, 0.05-0.2 s (on random press
    sets, 20 presses reach the path of a 0.5 s search in 0.1 s, 40-90 presses are within 0.5% of it
    at 0.2 s).
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(positions)
    if n < 3:
        return two_opt(positions, start)
    if time_limit is None:
        time_limit = min(0.2, max(0.05, 0.005 * n))
    d = _distances(positions, start)
    # Node n + 1 is the free end: reaching it costs nothing, so the route is an open path.
    d = np.pad(d, ((0, 1), (0, 1)))
    scaled = np.round(d * 1e5).astype(np.int64)  # 10 um units
    manager = pywrapcp.RoutingIndexManager(n + 2, 1, [0], [n + 1])
    routing = pywrapcp.RoutingModel(manager)
    callback = routing.RegisterTransitCallback(
        lambda i, j: int(scaled[manager.IndexToNode(i), manager.IndexToNode(j)]))
    routing.SetArcCostEvaluatorOfAllVehicles(callback)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(10, int(time_limit * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return two_opt(positions, start)
    order, index = [], routing.Start(0)
    while not routing.IsEnd(index):
        node = manager.IndexToNode(index)
        if 1 <= node <= n:
            order.append(node - 1)
        index = solution.Value(routing.NextVar(index))
    return two_opt(positions, start, np.array(order))
