"""Trusting the model as far as the dish shows it right: its threshold where its maps hold, confidence where not.

At the model's threshold a plan has the fewest presses, and where the model is right about a dish
the repairs (``check/repair.py``) make good its few misses on the way. Where it is wrong more
often, the repairs chase its misses all round the dish, and a plan that wants every point touched
with a probability (``PlanSettings.confidence``: more overlap from the start) is shorter. Which of
the two a dish needs shows in its first presses: after ``PROBE_PRESSES`` presses of a threshold
plan, sliding, the share of the points they were predicted to clean that were still dirty was
0.044-0.056 on the built-in bowl and plate and 0.081-0.094 on the YCB bowl and plate (the
benchmark's placements 0 and 1, NOTES.md), the two dishes where confident plans had been shorter.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sponge.check.execute import NewCourse
from sponge.check.repair import Repairer
from sponge.model.base import ContactModel
from sponge.model.measured import MeasuredWhereKnown
from sponge.perception.camera import PointCloud
from sponge.plan.planner import PlanSettings, plan_coverage
from sponge.sim.press import PressSpec
from sponge.sim.sponge_body import SpongeSpec

PROBE_PRESSES = 8
MISSED_LIMIT = 0.07
SWITCH_CONFIDENCE = 0.9


def missed_share(model: ContactModel, cloud: PointCloud, made, clean: np.ndarray) -> float:
    """Of the points the presses ``made = (indices, yaws, maps)`` were predicted to touch, the share still
    not ``clean``; presses that touched nothing (failed) say nothing about the model and are left out."""
    indices, yaws, maps = made
    pressed = np.asarray(maps, dtype=bool).any(axis=1)
    if not pressed.any():
        return 0.0
    expected = model.predict_maps(cloud, np.asarray(indices)[pressed], np.asarray(yaws)[pressed]).any(axis=0)
    return float((expected & ~clean).sum() / max(expected.sum(), 1))


class TrustCheck:
    """The ``repair`` hook of ``execute`` for a plan made at the model's threshold.

    For the first ``probe`` presses it only watches; then, if more than ``limit`` of what they were
    predicted to clean is still dirty, the rest of the dish is planned again at ``confidence``
    (from where the sponge is, the clean points left out, the presses made known by what they
    touched) and pressed without repairs; otherwise the plan goes on with repairs (``Repairer``).

    Attributes:
        missed: The share measured after the probe (None before).
        switched: Whether the rest was planned at ``confidence``.
    """

    def __init__(self, cloud: PointCloud, model: ContactModel, settings: PlanSettings, indices, yaws,
                 sponge: SpongeSpec = SpongeSpec(), spec: PressSpec = PressSpec(),
                 confidence: float = SWITCH_CONFIDENCE, probe: int = PROBE_PRESSES, limit: float = MISSED_LIMIT):
        self.cloud, self.model, self.sponge, self.spec = cloud, model, sponge, spec
        self.probe, self.limit = probe, limit
        # Scale: asking for the last reachable points at a confidence costs the most presses (NOTES.md).
        self.confident = dataclasses.replace(settings, confidence=confidence, out_of_reach="scale")
        self.repairer = Repairer(cloud, model, indices, yaws, sponge, spec, settings.yaws_deg)
        self.missed: float | None = None
        self.switched = False

    def __call__(self, made, clean: np.ndarray, remaining):
        if self.missed is None:
            if len(made[0]) < self.probe and remaining:
                return []
            self.missed = missed_share(self.model, self.cloud, made, clean)
            if self.missed > self.limit:
                self.switched = True
                plan = plan_coverage(self.cloud, MeasuredWhereKnown(self.model, *made), self.confident,
                                     self.cloud.points[made[0][-1]], self.sponge, self.spec, clean=clean)
                return NewCourse([(int(i), float(y)) for i, y in zip(plan.indices, plan.yaws)])
        if self.switched:
            return []
        return self.repairer(made, clean, remaining)


class AdaptiveRepair:
    """``repair(indices, yaws, made_before) -> hook`` for ``wipe_in_passes``: a ``TrustCheck`` on the first
    pass, a ``Repairer`` on later ones.

    Args:
        settings: The first plan's settings (made at the model's threshold).
        confidence: What the rest is planned at when the first presses miss too much.
    """

    def __init__(self, cloud: PointCloud, model: ContactModel, settings: PlanSettings,
                 sponge: SpongeSpec = SpongeSpec(), spec: PressSpec = PressSpec(),
                 confidence: float = SWITCH_CONFIDENCE):
        self.cloud, self.model, self.settings, self.sponge, self.spec = cloud, model, settings, sponge, spec
        self.confidence = confidence
        self.check: TrustCheck | None = None

    def __call__(self, indices, yaws, made_before):
        if made_before is None:
            self.check = TrustCheck(self.cloud, self.model, self.settings, indices, yaws, self.sponge, self.spec,
                                    self.confidence)
            return self.check
        return Repairer(self.cloud, self.model, indices, yaws, self.sponge, self.spec, self.settings.yaws_deg,
                        made_before=made_before)

    @property
    def switched(self) -> bool:
        return self.check is not None and self.check.switched
