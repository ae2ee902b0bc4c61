"""Repairing on the way: a press that leaves dirty what no later press is meant to clean is made good at once.

A later pass (``check/passes.py``) goes round the dish again for what the first one missed, and the
misses of a model's wrong guesses lie all round it. Here the executor asks after every press
whether the plan's predicted coverage still holds: the points the plan expected to clean, that are
still dirty and that no press still to come is predicted to touch, are the misses of the presses
just made, next to where the sponge is. They get presses centred on them now, a few centimetres
away, instead of a lap later.
"""

from __future__ import annotations

import numpy as np

from sponge.model.base import ContactModel
from sponge.model.measured import MeasuredWhereKnown, press_key
from sponge.perception.camera import PointCloud
from sponge.plan.candidates import DEFAULT_YAWS_DEG, candidates_at, spread_out
from sponge.sim.press import PressSpec
from sponge.sim.sponge_body import SpongeSpec


class Repairer:
    """The ``repair`` hook of ``execute`` for one plan.

    Args:
        cloud, model: The cloud and the model the plan was made with.
        indices, yaws: The plan's presses; their predicted maps say what the plan expects to clean.
        min_points: A press is added only where it is predicted to clean at least this many misses.
        per_press: At most this many presses added after any one press.
        attempts: A missed point is aimed at by at most this many added presses.
        made_before: Presses of earlier passes (indices, yaws, maps), known by what they touched.
    """

    def __init__(self, cloud: PointCloud, model: ContactModel, indices, yaws, sponge: SpongeSpec = SpongeSpec(),
                 spec: PressSpec = PressSpec(), yaws_deg=DEFAULT_YAWS_DEG, min_points: int = 3, per_press: int = 2,
                 attempts: int = 2, made_before=None):
        self.cloud, self.model, self.sponge, self.spec, self.yaws_deg = cloud, model, sponge, spec, yaws_deg
        self.min_points, self.per_press, self.attempts = min_points, per_press, attempts
        self.made_before = made_before
        indices, yaws = np.asarray(indices, dtype=int), np.asarray(yaws, dtype=float)
        maps = model.predict_maps(cloud, indices, yaws) if len(indices) else np.zeros((0, len(cloud)), bool)
        self._predicted = {press_key(i, y): m for i, y, m in zip(indices, yaws, maps)}
        self.expected = maps.any(axis=0)
        self._aimed = np.zeros(len(cloud), dtype=int)
        self.added = 0

    def __call__(self, made, clean: np.ndarray, remaining) -> list[tuple[int, int, float]]:
        still = np.zeros(len(self.cloud), dtype=bool)
        for index, yaw in remaining:
            predicted = self._predicted.get(press_key(index, yaw))
            if predicted is not None:
                still |= predicted
        missed = self.expected & ~clean & ~still & (self._aimed < self.attempts)
        if missed.sum() < self.min_points:
            return []
        targets = spread_out(self.cloud.points, np.flatnonzero(missed), 0.01)
        candidates = candidates_at(self.cloud, targets, self.yaws_deg, self.sponge, self.spec)
        if len(candidates) == 0:
            self._aimed[missed] = self.attempts  # nothing fits there: do not ask again
            return []
        known = MeasuredWhereKnown(self.model, *_together(self.made_before, made))
        maps = known.predict_maps(self.cloud, candidates.indices, candidates.yaws)
        chosen, left = [], missed.copy()
        for _ in range(self.per_press):
            gains = (maps & left).sum(axis=1)
            best = int(np.argmax(gains))
            if gains[best] < self.min_points:
                break
            chosen.append(best)
            self._aimed[maps[best] & left] += 1
            left &= ~maps[best]
        self._aimed[left & ~maps.any(axis=0)] = self.attempts  # no press is predicted to reach them
        presses = [(int(candidates.indices[c]), float(candidates.yaws[c])) for c in chosen]
        for c, (index, yaw) in zip(chosen, presses):
            self._predicted[press_key(index, yaw)] = maps[c]
        self.added += len(presses)
        return _cheapest_insertions(self.cloud.points, made[0][-1], [i for i, _ in remaining], presses)


def _cheapest_insertions(points: np.ndarray, here: int, remaining: list[int], presses) -> list[tuple]:
    """Where on the way from ``here`` through ``remaining`` each press adds the least path, as
    ``execute``'s (position in ``remaining``, index, yaw), one press after the other."""
    way = [(here, None)] + [(i, None) for i in remaining]  # (cloud index, press added or None)
    for press in presses:
        at = points[press[0]]
        ends = points[[w[0] for w in way]]
        detour = np.linalg.norm(ends - at, axis=1)
        costs = np.append(detour[:-1] + detour[1:] - np.linalg.norm(np.diff(ends, axis=0), axis=1), detour[-1])
        way.insert(int(np.argmin(costs)) + 1, (press[0], press))
    insertions, passed = [], 0
    for _, press in way[1:]:
        if press is None:
            passed += 1
        else:
            insertions.append((passed, *press))
    return insertions


def repairer(cloud: PointCloud, model: ContactModel, settings, sponge: SpongeSpec = SpongeSpec(),
             spec: PressSpec = PressSpec()):
    """``repair(indices, yaws, made_before) -> Repairer`` for ``wipe_in_passes``, with a plan's settings."""
    return lambda indices, yaws, made_before: Repairer(cloud, model, indices, yaws, sponge, spec, settings.yaws_deg,
                                                       made_before=made_before)


def _together(before, made):
    if before is None:
        return made
    return tuple(np.concatenate([a, b]) for a, b in zip(before, made))
