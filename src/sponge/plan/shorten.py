"""A shorter tour through an equally good cover: drop redundant presses, swap presses for nearer ones.

A set-cover solver knows nothing about the tour, and among covers of the same size the one it returns
is often spread out: a press at the far side of a point it shares with its neighbours, or one no
longer needed once the others are chosen (greedy covers keep such presses). Walking the tour, each
press is dropped if the rest still covers the target, or else replaced by the candidate that keeps
the target covered and adds the least detour between its tour neighbours; the order is then polished
by 2-opt, and the rounds repeat until nothing changes. The press count never grows and the coverage
never falls below the target; only the tour gets shorter (on the built-in plate 45 -> 41 presses and
1.19 -> 0.99 m, BENCHMARKS.md).
"""

from __future__ import annotations

import numpy as np

from sponge.plan.cover import reaches
from sponge.plan.tour import path_length, shortest_tour, two_opt


def shorten_tour(strength: np.ndarray, rows, positions: np.ndarray, needed: int, need: float = 1.0, start=None,
                 rounds: int = 6) -> np.ndarray:
    """Candidate rows in visiting order, no more than ``rows``, still covering ``needed`` points.

    Args:
        strength: (M, N) coverage matrix (booleans or strengths, see ``plan.cover``).
        rows: The cover's rows (any order).
        positions: (M, 3) tool positions of the candidates (the tour's distances are between these).
        needed: Points the cover must keep reaching (the chosen rows must reach it already).
        start: Optional start position of the tour.
    """
    strength = np.asarray(strength, dtype=float)
    rows = np.asarray(rows, dtype=int)
    rows = rows[shortest_tour(positions[rows], start)]
    have = strength[rows].sum(axis=0)
    if int(reaches(have, need).sum()) < needed:
        raise ValueError("the rows given do not cover the points needed")
    tightened = False
    for _ in range(rounds):
        changed = False
        k = 0
        while k < len(rows):
            without = have - strength[rows[k]]
            if len(rows) > 1 and int(reaches(without, need).sum()) >= needed:
                rows, have, changed = np.delete(rows, k), without, True
                continue
            ends = [positions[rows[k - 1]]] if k > 0 else ([np.asarray(start, float)] if start is not None else [])
            if k + 1 < len(rows):
                ends.append(positions[rows[k + 1]])
            if ends:
                swap = _nearest_swap(strength, rows, positions, ends, k, without, needed, need)
                if swap is not None:
                    rows[k], have, changed = swap, without + strength[swap], True
            k += 1
        rows = rows[two_opt(positions[rows], start)]
        tightened |= changed
        if not changed:
            break
    if not tightened:  # still the routed tour of the start
        return rows
    routed = rows[shortest_tour(positions[rows], start)]
    return routed if path_length(positions, routed, start) < path_length(positions, rows, start) else rows


def _nearest_swap(strength, rows, positions, ends, k: int, without, needed: int, need: float, block: int = 64):
    """The candidate with the least detour between ``ends`` that, in place of ``rows[k]``, keeps the cover."""
    detour = sum(np.linalg.norm(positions - end, axis=1) for end in ends)
    closer = np.flatnonzero(detour < detour[rows[k]] - 1e-4)  # 0.1 mm: no churn over ties
    closer = closer[~np.isin(closer, rows)]  # a press repeated adds nothing real
    closer = closer[np.argsort(detour[closer], kind="stable")]
    for begin in range(0, len(closer), block):  # nearest first: most swaps are decided in the first block
        trial = closer[begin:begin + block]
        keeps = reaches(without[None] + strength[trial], need).sum(axis=1) >= needed
        if keeps.any():
            return int(trial[np.argmax(keeps)])
    return None
