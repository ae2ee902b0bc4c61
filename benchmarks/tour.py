"""Tours side by side: path length and time of the planner's tour against 2-opt (and OR-Tools routing).

Usage: python benchmarks/tour.py [--sizes 18,30,50,80,150] [--sets 4] [--seed 0]

Press sets are random points of the built-in bowl's and plate's 2048-point clouds, half of them
with a start position 30 cm above the dish. Per size: each method's mean and worst excess over the
shortest path any method found on the set, and its median time. OR-Tools routing (guided local
search, 5 ms per press, polished by 2-opt: the planner's tour until 2026-12-16) runs only where
`ortools` is installed; it is not a dependency of sponge any more.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from sponge.geometry.dishes import make_dish
from sponge.perception.camera import capture
from sponge.plan.tour import _distances, path_length, shortest_tour, two_opt


def ortools_tour(positions: np.ndarray, start=None) -> np.ndarray:
    """The former planner tour: OR-Tools routing, GLS for 5 ms per press (0.05-0.2 s), then 2-opt."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(positions)
    d = np.pad(_distances(positions, start), ((0, 1), (0, 1)))
    scaled = np.round(d * 1e5).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(n + 2, 1, [0], [n + 1])
    routing = pywrapcp.RoutingModel(manager)
    callback = routing.RegisterTransitCallback(
        lambda i, j: int(scaled[manager.IndexToNode(i), manager.IndexToNode(j)]))
    routing.SetArcCostEvaluatorOfAllVehicles(callback)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(int(1000 * min(0.2, max(0.05, 0.005 * n))))
    solution = routing.SolveWithParameters(params)
    order, index = [], routing.Start(0)
    while not routing.IsEnd(index):
        node = manager.IndexToNode(index)
        if 1 <= node <= n:
            order.append(node - 1)
        index = solution.Value(routing.NextVar(index))
    return two_opt(positions, start, np.array(order))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="18,30,50,80,150")
    parser.add_argument("--sets", type=int, default=4, help="press sets per size (half with a start)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    methods = {"shortest_tour": shortest_tour, "two_opt": two_opt}
    try:
        import ortools  # noqa: F401
        methods["ortools"] = ortools_tour
    except ImportError:
        print("(ortools not installed: its column is left out)")
    rng = np.random.default_rng(args.seed)
    clouds = [capture(make_dish(name), 2048).points for name in ("bowl", "plate")]
    print(f"{'presses':>7s} {'method':14s} {'excess mean':>11s} {'worst':>7s} {'time s':>7s}")
    for size in (int(s) for s in args.sizes.split(",")):
        excess, times = {m: [] for m in methods}, {m: [] for m in methods}
        for k in range(args.sets):
            points = clouds[k % 2]
            positions = points[rng.choice(len(points), size, replace=False)]
            start = None if k % 4 < 2 else np.r_[points[:, :2].mean(axis=0), points[:, 2].max() + 0.3]
            lengths = {}
            for name, tour in methods.items():
                tic = time.perf_counter()
                order = tour(positions, start)
                times[name].append(time.perf_counter() - tic)
                assert sorted(order) == list(range(size)), name
                lengths[name] = path_length(positions, order, start)
            best = min(lengths.values())
            for name in methods:
                excess[name].append(lengths[name] / best - 1)
        for name in methods:
            print(f"{size:7d} {name:14s} {np.mean(excess[name]):11.2%} {max(excess[name]):7.2%} "
                  f"{statistics.median(times[name]):7.3f}", flush=True)


if __name__ == "__main__":
    main()
