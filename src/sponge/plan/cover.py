"""Set cover over a coverage matrix: greedy, integer program, and the paper's random covers.

A cover is a list of candidate rows that together cover ``needed`` of the N points. The matrix is
boolean (row i covers point j) or, more generally, a *strength* per (candidate, point) with a point
covered once the strengths of the chosen rows add up to ``need``: with strength -ln(1 - p_ij) and
need -ln(1 - c), a point counts as covered when the chosen presses together touch it with
probability at least c (presses treated as independent), so uncertain points get pressed twice.
A boolean matrix is the case of strengths 0/1 and need 1.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from scipy import optimize, sparse

from sponge.exceptions import InputError

_EPS = 1e-9  # strengths are sums of floats: a point whose presses add up to ``need`` is covered


def reaches(total: np.ndarray, need: float) -> np.ndarray:
    """Where summed strengths ``total`` reach ``need`` (bool, same shape)."""
    return total >= need - _EPS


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


def covered_by(matrix: np.ndarray, rows, need: float = 1.0) -> np.ndarray:
    """(N,) bool points the ``rows`` of a coverage matrix cover together."""
    return reaches(np.asarray(matrix, dtype=float)[np.asarray(rows, dtype=int)].sum(axis=0), need)


def reachable(matrix: np.ndarray, need: float = 1.0) -> np.ndarray:
    """(N,) bool points all rows of a coverage matrix cover together: ``covered_by`` every row, to
    the bit, without copying the matrix (1 GB for a sink-sized basin's)."""
    return reaches(np.asarray(matrix).sum(axis=0, dtype=float), need)


OUT_OF_REACH = ("stop", "max", "scale")


def check_reachable(matrix: np.ndarray, target: float | None, need: float = 1.0, out_of_reach: str = "stop") -> int:
    """``needed_points``, or what to do when no set of candidates reaches ``target``.

    A ``target`` of None asks for every point some candidates reach. Out of reach, ``out_of_reach``
    "stop" raises an error naming the best reachable coverage, "max" asks for every reachable point,
    "scale" for the target's fraction of the reachable points (0.98 of them, not the last few that
    only many overlapping presses reach).
    """
    if out_of_reach not in OUT_OF_REACH:
        raise InputError(f"unknown --out-of-reach {out_of_reach!r}; use one of {', '.join(OUT_OF_REACH)}")
    n_points = matrix.shape[1]
    in_reach = int(reachable(matrix, need).sum())
    needed = in_reach if target is None else needed_points(target, n_points)
    if in_reach < needed and out_of_reach == "max":
        return in_reach
    if in_reach < needed and out_of_reach == "scale":
        return math.ceil(target * in_reach - 1e-9)
    if in_reach < needed:
        raise InputError(
            f"no set of candidate presses reaches coverage {target:g}: the best reachable is "
            f"{in_reach / n_points:.4f} ({n_points - in_reach} points no candidates cover); "
            f"use --target {math.floor(in_reach / n_points * 1000) / 1000:g}, --target max (every reachable "
            f"point), --out-of-reach scale ({target * 100:g}% of the reachable points) or more candidates (--centres)")
    return needed


def greedy_cover(matrix: np.ndarray, target: float | None = 1.0, need: float = 1.0) -> Cover:
    """Largest marginal coverage first (strength toward the points' need), until ``target`` is met."""
    began = time.perf_counter()
    needed = check_reachable(matrix, target, need)
    strength = np.asarray(matrix, dtype=float)
    rows = np.array(_completed(strength, [], needed, need), dtype=int)
    return Cover(rows, covered_by(strength, rows, need), None, False, time.perf_counter() - began)


def ilp_cover(matrix: np.ndarray, target: float | None = 1.0, time_limit: float = 0.3, need: float = 1.0,
              lower_bound: bool = True, program: dict | None = None) -> Cover:
    """Minimum set cover as an integer program (HiGHS), time-limited, never worse than greedy.

    Full cover: min sum x  s.t.  S^T x >= need on every point, S clipped at ``need`` (the same 0/1
    solutions, a tighter relaxation).  Partial (``target`` < 1): a variable y per point in [0, 1]
    with S^T x >= need y and sum y >= needed (y need not be declared integral: for 0/1 x the best y
    is 0/1 anyway). With ``lower_bound`` the LP relaxation is solved first, for
    the bound and for a cover rounded from its solution (``rounded_cover``), and the branch and bound
    gets what is left of ``time_limit``; without it the branch and bound gets all of it and the bound
    is only its dual bound (None if it proved nothing), so that a caller can solve the relaxation
    beside it. The fewest presses of greedy, the rounding and the branch and bound win. A
    ``time_limit`` of 0 runs no branch and bound.
    ``program``: ``cover_program`` of the same arguments, when the caller has it.
    """
    began = time.perf_counter()
    needed = check_reachable(matrix, target, need)
    strength = np.asarray(matrix, dtype=float)
    covers = [greedy_cover(matrix, target, need).rows]
    program = program or _program(strength, needed, need)
    bound = None
    if lower_bound:
        relaxation = lp_relaxation(matrix, target, need, program)
        bound = relaxation.bound
        covers.append(rounded_cover(matrix, relaxation, target, need).rows)
    if time_limit > 0:
        remaining = max(0.05, time_limit - (time.perf_counter() - began))
        result = optimize.milp(**program, options={"time_limit": remaining, "disp": False})
        dual = getattr(result, "mip_dual_bound", None)
        if dual is not None and np.isfinite(dual) and dual > 1e-6:
            bound = max(bound or 0, math.ceil(dual - 1e-6))
        if result.x is not None:
            chosen = np.flatnonzero(result.x[:strength.shape[0]] > 0.5)
            if covered_by(strength, chosen, need).sum() >= needed:
                covers.append(chosen)
    rows = fewest(covers)
    return Cover(rows, covered_by(strength, rows, need), bound, bound is not None and len(rows) <= bound,
                 time.perf_counter() - began)


def fewest(covers) -> np.ndarray:
    """The cover with the fewest rows (the first of them on a tie)."""
    return min((np.asarray(rows, dtype=int) for rows in covers), key=len)


@dataclasses.dataclass(frozen=True)
class Relaxation:
    """The set cover's LP relaxation: its optimum rounded up (a lower bound) and its solution.

    Attributes:
        bound: No cover of the target from these rows has fewer presses.
        x: (M,) the relaxed choice of each row, in [0, 1] (zeros if the LP failed).
    """

    bound: int
    x: np.ndarray


def lp_relaxation(matrix: np.ndarray, target: float | None = 1.0, need: float = 1.0,
                  program: dict | None = None) -> Relaxation:
    """The LP relaxation of ``ilp_cover``'s program.

    HiGHS releases the GIL, so this can run in a thread beside the cover and the tour.
    ``program``: ``cover_program`` of the same arguments, when the caller has it.
    """
    program = program or cover_program(matrix, target, need)
    # HiGHS's presolve finds little to remove from a set cover and costs more than it saves on
    # 2048-point clouds: without it the LP takes 0.7-0.9x the time there (the same optimum; where the
    # LP is degenerate, another optimal vertex; NOTES.md). On a 22834-point basin it makes no
    # difference (20 s with it, 22 s without).
    relaxed = optimize.milp(**{**program, "integrality": np.zeros_like(program["integrality"])},
                            options={"presolve": False})
    m = np.asarray(matrix).shape[0]
    if not relaxed.success:
        return Relaxation(1, np.zeros(m))
    return Relaxation(math.ceil(relaxed.fun - 1e-6), np.clip(relaxed.x[:m], 0.0, 1.0))


# Each level seeds a cover with the rows the LP sets at least that high. Which level wins differs by
# dish (0.5 on the built-in bowl, 0.2 on the plate); the sweep costs 0.1-0.2 s on a 512 x 2048 matrix.
ROUNDING_LEVELS = (0.99, 0.9, 0.75, 0.5, 0.3, 0.2, 0.1, 0.05, 1e-6)


def rounded_cover(matrix: np.ndarray, relaxation: Relaxation, target: float | None = 1.0,
                  need: float = 1.0) -> Cover:
    """A cover rounded from the LP solution, the smallest of several.

    Per level of ``ROUNDING_LEVELS``: the rows the LP sets at least that high, completed greedily to
    the target, then rid of the rows the others make redundant (lowest LP value first); and one
    greedy that weighs each row's gain by its LP value. Where the branch and bound finds nothing in
    its time (the built-in bowl and plate at 0.3 s), this is what beats greedy.
    """
    began = time.perf_counter()
    needed = check_reachable(matrix, target, need)
    strength = np.asarray(matrix, dtype=float)
    x = relaxation.x

    def order(rows):  # lowest LP value first
        return np.argsort(x[rows], kind="stable")

    columns = _Columns(strength)
    covers = []
    for level in ROUNDING_LEVELS:
        rows = _completed(strength, list(np.flatnonzero(x >= level)), needed, need, columns=columns)
        covers.append(_without_redundant(strength, rows, needed, need, order(rows)))
    # And one greedy that weighs each row's gain by its LP value (28 presses on the YCB bowl, where
    # the levels give 29).
    rows = _completed(strength, list(np.flatnonzero(x >= 0.999)), needed, need, weight=x + 1e-3, columns=columns)
    covers.append(_without_redundant(strength, rows, needed, need, order(rows)))
    rows = fewest(covers)
    return Cover(rows, covered_by(strength, rows, need), relaxation.bound, len(rows) <= relaxation.bound,
                 time.perf_counter() - began)


def searched_cover(matrix: np.ndarray, rows, target: float | None = 1.0, need: float = 1.0, steps: int = 100,
                   seed: int = 0, weight=None, lower_bound: int = 1) -> np.ndarray:
    """A cover no larger than ``rows`` (a cover of ``target``), found by ruin and recreate.

    Each step drops 2-4 of the cover's rows, those sharing the most points with one of its rows drawn
    at random (itself included), completes the rest greedily (by gain, or on a coin toss by gain times
    ``weight``: the LP's values) and removes the rows the others make redundant, in random order. The
    result replaces the cover when it is no larger, so the search walks among covers of one size
    until it finds a smaller one; ``rows`` themselves come back where it finds none. It stops early at
    ``lower_bound`` presses (the LP's bound: nothing smaller exists). Seeded: the same matrix, rows
    and seed give the same cover.
    """
    needed = check_reachable(matrix, target, need)
    strength = np.asarray(matrix, dtype=float)
    columns = _Columns(strength)
    rng = np.random.default_rng(seed)
    current = np.asarray(rows, dtype=int)
    for _ in range(steps):
        if len(current) <= max(1, lower_bound):  # nothing smaller exists
            break
        # The points one row touches, counted in each row of the cover (sparse slices cost a third of
        # a step on a 512 x 2048 matrix; this, a gather of a few thousand entries).
        points = np.flatnonzero(strength[current[rng.integers(len(current))]] > 0)
        shared = (strength[np.ix_(current, points)] > 0).sum(axis=1)
        kept = np.delete(current, np.argsort(-shared, kind="stable")[:rng.integers(2, 5)])
        scale = weight if weight is not None and rng.random() < 0.5 else None
        tried = _completed(strength, kept.tolist(), needed, need, weight=scale, columns=columns)
        tried = _without_redundant(strength, tried, needed, need, rng.permutation(len(tried)))
        if len(tried) <= len(current):
            current = tried
    # A cover of the same size is no better, and the one given may already be the tour-friendlier.
    return current if len(current) < len(rows) else np.asarray(rows, dtype=int)


def _completed(strength: np.ndarray, rows: list[int], needed: int, need: float, weight=None,
               columns: "_Columns | None" = None) -> list[int]:
    """``rows``, then the largest marginal coverage (times ``weight``, per row) first until ``needed``
    points are covered. ``columns``: ``_Columns(strength)``, when the caller has it."""
    columns = _Columns(strength) if columns is None else columns
    have = strength[rows].sum(axis=0)
    deficit = np.maximum(need - have, 0.0)
    gains = columns.row_sums(np.minimum(columns.values, deficit[columns.column]))
    while reaches(have, need).sum() < needed:
        gains[rows] = -1.0  # a press repeated adds nothing real
        row = _first_best(gains if weight is None else gains * weight)
        rows.append(row)
        have += strength[row]
        # Only the columns the new row touches, and of those the ones still short of their need, change
        # their deficit: update the gains of the rows that touch them there, and only there.
        touched = np.flatnonzero(strength[row] > 0)
        touched = touched[deficit[touched] > 0]
        after = np.maximum(need - have[touched], 0.0)
        entries, lengths = columns.entries(touched)
        values = columns.values[entries]
        lost = np.minimum(values, np.repeat(deficit[touched], lengths)) - np.minimum(values, np.repeat(after, lengths))
        gains -= columns.row_sums(lost, entries)
        deficit[touched] = after
    return rows


def _first_best(scores: np.ndarray) -> int:
    """The first row of the highest score, rows within rounding of it counted as tied.

    Rows often tie exactly (the yaws of one centre over the same dirty points), and the gains are
    sums updated step by step: without a tolerance, which of the tied rows wins would be decided by
    the last bits of those sums, and so by the order they were added in.
    """
    top = scores.max()
    return int(np.argmax(scores >= top - 1e-9 * max(1.0, abs(top))))


class _Columns:
    """The nonzero strengths of a coverage matrix column by column (compressed sparse columns).

    Few candidates touch a point (a sink-sized basin's matrix is 0.8% nonzero), so a greedy step
    that changes a few hundred points' deficits updates the gains of the rows that touch them, not
    every row's: on that basin's 5331 x 22834 matrix the ten LP roundings take 1.6 s instead of 38,
    and the LP's distinct columns 1.2 s instead of 15 (``np.unique`` sorts the dense columns).
    """

    def __init__(self, strength: np.ndarray):
        matrix = sparse.csc_matrix(strength)
        matrix.sort_indices()
        self.shape = matrix.shape
        self.starts = matrix.indptr
        self.row = matrix.indices  # per entry: its row
        self.values = matrix.data
        self.column = np.repeat(np.arange(self.shape[1]), np.diff(self.starts))  # per entry: its column

    def entries(self, columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions of the entries of ``columns`` (column by column), and how many each column has."""
        begin = self.starts[columns]
        lengths = self.starts[columns + 1] - begin
        offsets = np.repeat(begin - (np.cumsum(lengths) - lengths), lengths)
        return offsets + np.arange(lengths.sum()), lengths

    def row_sums(self, per_entry: np.ndarray, entries: np.ndarray | None = None) -> np.ndarray:
        """(M,) sums over rows of ``per_entry`` (one value per entry, or per entry of ``entries``)."""
        rows = self.row if entries is None else self.row[entries]
        return np.bincount(rows, weights=per_entry, minlength=self.shape[0])

    def distinct(self, columns: np.ndarray) -> tuple[sparse.csr_matrix, np.ndarray]:
        """The distinct ones of ``columns`` as the rows of a sparse matrix, and how many of each.

        In the order ``np.unique(dense[:, columns].T, axis=0)`` gives them, to keep the LP as it was
        built from the dense matrix: dense columns compare at the first row where they differ, so
        with rows as (-row, value) pairs a column whose pairs run out first is the smaller.
        """
        keys = [tuple(zip((-self.row[a:b]).tolist(), self.values[a:b].tolist()))
                for a, b in zip(self.starts[columns], self.starts[columns + 1])]
        order = np.array(sorted(range(len(columns)), key=keys.__getitem__), dtype=int)
        firsts = np.flatnonzero([i == 0 or keys[order[i]] != keys[order[i - 1]] for i in range(len(order))])
        weights = np.diff(np.r_[firsts, len(order)])
        chosen = columns[order[firsts]]
        entries, lengths = self.entries(chosen)
        rows = sparse.csr_matrix((self.values[entries], self.row[entries], np.r_[0, np.cumsum(lengths)]),
                                 shape=(len(chosen), self.shape[0]))
        return rows, weights


def _without_redundant(strength: np.ndarray, rows, needed: int, need: float, order) -> np.ndarray:
    """``rows`` less each row (taken in ``order``) without which the others still cover ``needed`` points."""
    rows = np.asarray(rows, dtype=int)
    keep = np.ones(len(rows), dtype=bool)
    have = strength[rows].sum(axis=0)
    # Coverage only falls as rows go, so a row the others cannot do without now stays needed: only
    # the rest are tried, in order (one product instead of a pass per row).
    spare = reaches(have - strength[rows], need).sum(axis=1) >= needed
    for k in order:
        if not spare[k]:
            continue
        without = have - strength[rows[k]]
        if keep.sum() > 1 and reaches(without, need).sum() >= needed:
            keep[k], have = False, without
    return rows[keep]


def cover_program(matrix: np.ndarray, target: float | None = 1.0, need: float = 1.0) -> dict:
    """The integer program of ``ilp_cover`` (``scipy.optimize.milp`` arguments), to build once for
    both ``lp_relaxation`` and ``ilp_cover`` (~0.07 s on a 512 x 2048 matrix)."""
    return _program(np.asarray(matrix, dtype=float), check_reachable(matrix, target, need), need)


def _program(strength: np.ndarray, needed: int, need: float) -> dict:
    """``scipy.optimize.milp`` arguments of the set cover of ``needed`` points (see ``ilp_cover``)."""
    m = strength.shape[0]
    in_reach = np.flatnonzero(reachable(strength, need))
    # A press stronger than a point's need counts, for 0/1 choices, as the need itself: clipped there
    # the LP is tighter and every integer cover the same (at confidence 0.9 the built-in bowl's bound
    # rises 9 -> 14, the wok's 10 -> 20; 0/1 strengths against a need of 1 do not change).
    columns = _Columns(strength)
    columns.values = np.minimum(columns.values, need)
    # Points covered by exactly the same candidates share one constraint (their y is weighted by
    # their number). Few merge on a camera cloud, but it costs nothing.
    a, weights = columns.distinct(in_reach)  # patterns x candidates
    k = a.shape[0]
    if needed >= len(in_reach):  # every reachable point: no y variables
        return dict(c=np.ones(m), constraints=[optimize.LinearConstraint(a, lb=need, ub=np.inf)],
                    integrality=np.ones(m), bounds=optimize.Bounds(0, 1))
    link = sparse.hstack([a, -need * sparse.identity(k)])
    total = sparse.csr_matrix(np.concatenate([np.zeros(m), weights])[None].astype(float))
    return dict(c=np.concatenate([np.ones(m), np.zeros(k)]),
                constraints=[optimize.LinearConstraint(link, lb=0, ub=np.inf),
                             optimize.LinearConstraint(total, lb=needed, ub=np.inf)],
                integrality=np.concatenate([np.ones(m), np.zeros(k)]), bounds=optimize.Bounds(0, 1))


def random_covers(predict, fits, n_points: int, target: float, n_sets: int = 50, seed: int = 0,
                  max_presses: int = 500, clean=None) -> tuple[list[tuple[int, float]], np.ndarray, int]:
    """The SPONGE paper's planner: ``n_sets`` random bottom-up covers; the one with fewest presses wins.

    Each cover repeats: pick a random uncovered point and a random yaw in [-90, 90) degrees, predict
    its map, remove what it covers, until ``target`` of the points are covered. The covers are
    independent, so they advance in lockstep and share one batched prediction per step. A point whose
    press does not fit (``fits``) after a few yaws, or whose own map does not cover it, is not drawn
    again, so a cover ends even where some points cannot be reached.

    Args:
        predict: (indices, yaws) -> (K, N) bool maps.
        fits: (index, yaw) -> bool.
        clean: (N,) bool points covered before the first press (None: none).

    Returns:
        The winning cover as (index, yaw) presses, their (W, N) maps, and how many maps were predicted
        in all.
    """
    needed = needed_points(target, n_points)
    rng = np.random.default_rng(seed)
    covered = np.zeros((n_sets, n_points), dtype=bool)
    if clean is not None:
        covered[:] = clean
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
