"""Strokes: count what the sponge wipes while it slides between presses, and drop the presses that then add nothing.

A plan executed with ``sponge execute --slide`` keeps the sponge pressed from one waypoint to the
next, along the course ``sim.slide.slide_course`` lays out (the shortest way over the surface, the
yaw turning evenly, lifted over sharp bends). What it touches on the way is predicted with the same
contact model, as presses every ``spacing`` metres along that course, and a point swept by a stroke
counts toward coverage with the strength of its most confident press along it, its probability
scaled by ``trust``: a slide can stop early (the sheared sponge goes unstable and the robot lifts
off: 16 of 43 slides of a 44-press plan on the built-in plate, most of them after part of the way),
while where a slide holds, the predicted stroke contact is 0.8-1.0 precise and finds 0.6-0.85 of
what the sponge really wipes (NOTES.md).

Pruning then goes through the presses, those that cover fewest points alone first, and removes a
press when the plan still covers the target without it and with the stroke that now joins its
neighbours; the visiting order of the rest is kept.
"""

from __future__ import annotations

import numpy as np

from sponge.perception.camera import PointCloud
from sponge.plan.cover import reaches
from sponge.sim.slide import SurfaceGraph, slide_course


class StrokePredictor:
    """Predicted strength per cloud point of the stroke from one press to the next (cached)."""

    def __init__(self, cloud: PointCloud, probabilities, strengths, spacing: float = 0.015, trust: float = 0.75):
        self.cloud, self.probabilities, self.strengths, self.spacing = cloud, probabilities, strengths, spacing
        self.trust = trust
        self.graph = SurfaceGraph(cloud)
        self._cache: dict = {}
        self.maps = 0  # contact maps predicted so far

    def __call__(self, start: int, start_yaw: float, end: int, end_yaw: float) -> np.ndarray:
        self.prefetch([(start, start_yaw, end, end_yaw)])
        return self._cache[self._key(start, start_yaw, end, end_yaw)]

    def known(self, start, start_yaw, end, end_yaw) -> bool:
        return self._key(start, start_yaw, end, end_yaw) in self._cache

    @staticmethod
    def _key(start, start_yaw, end, end_yaw):
        return int(start), float(start_yaw), int(end), float(end_yaw)

    def prefetch(self, strokes) -> None:
        """Predict the strokes (start, start_yaw, end, end_yaw) not cached yet, in one batch."""
        todo = [k for k in dict.fromkeys(self._key(*s) for s in strokes) if k not in self._cache]
        presses, owners = [], []
        for n, key in enumerate(todo):
            course = slide_course(self.graph, *key, self.spacing)
            self._cache[key] = np.zeros(len(self.cloud))
            if course.lifted or len(course.points) <= 2:
                continue
            # The model answers for cloud points: each course point is pressed at its nearest one.
            _, nearest = self.graph.tree.query(course.points[1:-1])
            presses += list(zip(nearest, course.yaws[1:-1]))
            owners += [n] * len(nearest)
        if not presses:
            return
        indices, yaws = map(np.asarray, zip(*presses))
        strength = self.strengths(self.trust * self.probabilities(indices, yaws))
        self.maps += len(presses)
        owners = np.asarray(owners)
        for n in np.unique(owners):
            self._cache[todo[n]] = strength[owners == n].max(axis=0)


def prune_with_strokes(indices, yaws, press_strengths: np.ndarray, strokes: StrokePredictor, need: float,
                       needed: int | None, passes: int = 2):
    """Drop presses the strokes make redundant; returns (kept positions, (N,) total strengths).

    Args:
        indices, yaws: The presses in visiting order.
        press_strengths: (W, N) strength of each press per point.
        needed: Points the plan must cover (None: every point it covers with all presses and strokes).
    """
    keep = list(range(len(indices)))

    def ends(a, b):
        return indices[a], yaws[a], indices[b], yaws[b]

    def stroke(a, b):
        return strokes(*ends(a, b))

    # The legs and the strokes that may replace a press, in one batch (more maps a batch, faster each).
    strokes.prefetch([ends(a, b) for a, b in zip(keep[:-1], keep[1:])]
                     + [ends(a, b) for a, b in zip(keep[:-2], keep[2:])])
    legs = [stroke(a, b) for a, b in zip(keep[:-1], keep[1:])]
    total = press_strengths.sum(axis=0) + (np.sum(legs, axis=0) if legs else 0.0)
    required = reaches(total, need) if needed is None else None

    def enough(strength) -> bool:
        covered = reaches(strength, need)
        return bool(covered[required].all()) if needed is None else int(covered.sum()) >= needed

    for _ in range(passes):
        removed = False
        covered = reaches(total, need)
        alone = (~reaches(total - press_strengths, need) & covered).sum(axis=1)  # points only this press holds
        order = sorted(keep, key=lambda p: alone[p])
        for n, press in enumerate(order):
            if len(keep) == 1:
                break
            at = keep.index(press)
            if 0 < at < len(keep) - 1 and not strokes.known(*ends(keep[at - 1], keep[at + 1])):
                # One at a time a stroke's few maps cost 3x as much each as in a batch: predict the joined
                # strokes of all the presses still to try, as they stand now (a removal changes two; after
                # the first pass this is where a pass's new joined strokes come from).
                strokes.prefetch([ends(keep[j - 1], keep[j + 1])
                                  for j in map(keep.index, order[n:]) if 0 < j < len(keep) - 1])
            trial = total - press_strengths[press]
            if at > 0:
                trial = trial - legs[at - 1]
            if at < len(keep) - 1:
                trial = trial - legs[at]
            joined = stroke(keep[at - 1], keep[at + 1]) if 0 < at < len(keep) - 1 else None
            if joined is not None:
                trial = trial + joined
            if not enough(trial):
                continue
            total, removed = trial, True
            del keep[at]
            if joined is not None:
                legs[at - 1:at + 1] = [joined]
            else:
                del legs[at - 1 if at > 0 else 0]
        if not removed:
            break
    return np.array(keep, dtype=int), total
