"""Set cover over a boolean coverage matrix: greedy, integer program, and the paper's random covers.

A cover is a list of candidate rows whose maps together reach ``needed`` of the N points.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from scipy import optimize, sparse

from sponge.exceptions import InputError


@dataclasses.dataclass(frozen=True)
class Cover:
    """Chosen candidate rows, the points they cover and what the solver proved.

    Attributes:
        rows: Chosen rows of the coverage matrix (or of the paper planner's own presses).
        covered: (N,) bool points covered by the chosen rows.
        lower_bound: No cover of the same target has fewer presses (None when not computed).
        optimal: The solver proved ``rows`` minimal.
        solve_time: s.
    """

    rows: np.ndarray
    covered: np.ndarray
    lower_bound: int | None
    optimal: bool
    solve_time: float


def needed_points(target: float | None, n_points: int) -> int:
    """How many points a cover must reach for a coverage ``target`` in (0, 1] (None: all of them)."""
    if target is None:
        return n_points
    if not (0 < target <= 1):
        raise InputError(f"--target must be a coverage fraction in (0, 1], got {target}")
    return min(n_points, math.ceil(target * n_points - 1e-9))


def check_reachable(matrix: np.ndarray, target: float | None) -> int:
    """``needed_points``, or an error naming the best coverage the candidates can reach.

    A ``target`` of None asks for every point some candidate reaches.
    """
    n_points = matrix.shape[1]
    reachable = int(matrix.any(axis=0).sum())
    needed = reachable if target is None else needed_points(target, n_points)
    if reachable < needed:
        raise InputError(
            f"no set of candidate presses reaches coverage {target:g}: the best reachable is "
            f"{reachable / n_points:.4f} ({n_points - reachable} points no candidate covers); "
            f"use --target {math.floor(reachable / n_points * 1000) / 1000:g}, --target max (every reachable "
            "point) or more candidates (--centres)")
    return needed


def greedy_cover(matrix: np.ndarray, target: float = 1.0) -> Cover:
    """Largest marginal coverage first, until ``target`` of the points are covered."""
    began = time.perf_counter()
    needed = check_reachable(matrix, target)
    covered = np.zeros(matrix.shape[1], dtype=bool)
    gains = matrix.sum(axis=1).astype(int)
    rows = []
    while covered.sum() < needed:
        row = int(np.argmax(gains))
        rows.append(row)
        covered |= matrix[row]
        gains = (matrix & ~covered).sum(axis=1)
    return Cover(np.array(rows, dtype=int), covered, None, False, time.perf_counter() - began)


def ilp_cover(matrix: np.ndarray, target: float = 1.0, time_limit: float = 0.5) -> Cover:
    """Minimum set cover as an integer program (HiGHS), time-limited, never worse than greedy.

    Full cover: min sum x  s.t.  A^T x >= 1 on every point.  Partial (``target`` < 1): a variable
    y per point in [0, 1] with A^T x >= y and sum y >= needed (y need not be declared integral: for
    0/1 x the best y is 0/1 anyway). The LP relaxation is solved first for the lower bound (rounded
    up), which the branch-and-bound's dual bound may raise; the branch-and-bound gets what is left
    of ``time_limit``.
    """
    began = time.perf_counter()
    needed = check_reachable(matrix, target)
    greedy = greedy_cover(matrix, target)
    m = matrix.shape[0]
    # Points covered by exactly the same candidates share one constraint (their y is weighted by
    # their number). Few merge on a camera cloud, but it costs nothing.
    coverable = matrix[:, matrix.any(axis=0)]
    patterns, weights = np.unique(coverable.T, axis=0, return_counts=True)
    a = sparse.csr_matrix(patterns.astype(float))  # patterns x candidates
    k = len(patterns)
    if needed >= coverable.shape[1]:  # every reachable point: no y variables
        cost = np.ones(m)
        constraints = [optimize.LinearConstraint(a, lb=1, ub=np.inf)]
        integrality = np.ones(m)
    else:
        cost = np.concatenate([np.ones(m), np.zeros(k)])
        link = sparse.hstack([a, -sparse.identity(k)])
        total = sparse.csr_matrix(np.concatenate([np.zeros(m), weights])[None].astype(float))
        constraints = [optimize.LinearConstraint(link, lb=0, ub=np.inf),
                       optimize.LinearConstraint(total, lb=needed, ub=np.inf)]
        integrality = np.concatenate([np.ones(m), np.zeros(k)])
    bounds = optimize.Bounds(0, 1)
    relaxed = optimize.milp(cost, constraints=constraints, integrality=np.zeros_like(integrality), bounds=bounds)
    bound = math.ceil(relaxed.fun - 1e-6) if relaxed.success else math.ceil(needed / matrix.sum(axis=1).max())
    remaining = max(0.05, time_limit - (time.perf_counter() - began))
    result = optimize.milp(cost, constraints=constraints, integrality=integrality, bounds=bounds,
                           options={"time_limit": remaining, "disp": False})
    dual = getattr(result, "mip_dual_bound", None)
    if dual is not None and np.isfinite(dual):
        bound = max(bound, math.ceil(dual - 1e-6))
    rows = greedy.rows
    if result.x is not None:
        chosen = np.flatnonzero(result.x[:m] > 0.5)
        if matrix[chosen].any(axis=0).sum() >= needed and len(chosen) <= len(rows):
            rows = chosen
    covered = matrix[rows].any(axis=0)
    return Cover(np.asarray(rows, dtype=int), covered, bound, len(rows) <= bound, time.perf_counter() - began)


def random_covers(predict, fits, n_points: int, target: float, n_sets: int = 50, seed: int = 0,
                  max_presses: int = 500) -> tuple[list[tuple[int, float]], np.ndarray, int]:
    """The SPONGE paper's planner: ``n_sets`` random bottom-up covers; the one with fewest presses wins.

    Each cover repeats: pick a random uncovered point and a random yaw in [-90, 90) degrees, predict
    its map, remove what it covers, until ``target`` of the points are covered. The covers are
    independent, so they advance in lockstep and share one batched prediction per step. A point whose
    press does not fit (``fits``) after a few yaws, or whose own map does not cover it, is not drawn
    again, so a cover ends even where some points cannot be reached.

    Args:
        predict: (indices, yaws) -> (K, N) bool maps.
        fits: (index, yaw) -> bool.

    Returns:
        The winning cover as (index, yaw) presses, their (W, N) maps, and how many maps were predicted
        in all.
    """
    needed = needed_points(target, n_points)
    rng = np.random.default_rng(seed)
    covered = np.zeros((n_sets, n_points), dtype=bool)
    hopeless = np.zeros((n_sets, n_points), dtype=bool)
    presses: list[list[tuple[int, float]]] = [[] for _ in range(n_sets)]
    maps_of: list[list[np.ndarray]] = [[] for _ in range(n_sets)]
    predicted = 0
    for _ in range(max_presses):
        active = [s for s in range(n_sets) if covered[s].sum() < needed and (~covered[s] & ~hopeless[s]).any()]
        if not active:
            break
        picks = []
        for s in active:
            while True:
                open_points = np.flatnonzero(~covered[s] & ~hopeless[s])
                if len(open_points) == 0:
                    break
                index = int(rng.choice(open_points))
                yaw = next((y for y in rng.uniform(-np.pi / 2, np.pi / 2, 4) if fits(index, y)), None)
                if yaw is not None:
                    picks.append((s, index, float(yaw)))
                    break
                hopeless[s, index] = True
        if not picks:
            break
        maps = predict(np.array([p[1] for p in picks]), np.array([p[2] for p in picks]))
        predicted += len(picks)
        for (s, index, yaw), contact in zip(picks, maps):
            presses[s].append((index, yaw))
            maps_of[s].append(contact)
            covered[s] |= contact
            if not contact[index]:
                hopeless[s, index] = True
    reached = covered.sum(axis=1)
    # Fewest presses among the covers that reached the target (or the best coverage if none did).
    done = reached >= needed
    pool = np.flatnonzero(done) if done.any() else np.flatnonzero(reached == reached.max())
    best = int(min(pool, key=lambda s: (len(presses[s]), -reached[s])))
    maps = np.array(maps_of[best], dtype=bool).reshape(len(presses[best]), n_points)
    return presses[best], maps, predicted
