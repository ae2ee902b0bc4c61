"""Wiping in passes: execute a plan, see what is still dirty, plan again for that, press again.

SPONGE executes its plans open loop and leaves contact feedback to future work. Here, after each
pass, the points the sponge really touched count as clean (in the physics its measured contact; on
a robot, what a camera sees wiped off, ``sponge image-coverage``), and the planner covers the target
again with presses on the rest only, starting from where the last pass ended.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sponge.check.execute import Execution, execute
from sponge.check.repair import repairer
from sponge.exceptions import InputError
from sponge.geometry.dishes import Dish
from sponge.model.base import ContactModel
from sponge.model.measured import MeasuredWhereKnown
from sponge.perception.camera import PointCloud
from sponge.plan.cover import needed_points
from sponge.plan.planner import PlanSettings, plan_coverage
from sponge.plan.tour import path_length
from sponge.sim.press import PressSpec
from sponge.sim.sponge_body import SpongeSpec

MAX_PASSES = 5


@dataclasses.dataclass(frozen=True, eq=False)
class PassesRun:
    """What wiping in passes did.

    Attributes:
        execution: Every pass's presses, in the order pressed (its ``path_length`` includes the way
            from each pass's last press to the next pass's first).
        pass_of: (W,) int pass (0 = the first plan) of each press.
        coverage_after: Measured coverage after each pass.
        planned_path: The path through the presses in the order pressed, from the plan's start: the
            plans' paths joined end to start, with any presses added on the way (m).
    """

    execution: Execution
    pass_of: np.ndarray
    coverage_after: list[float]
    planned_path: float

    @property
    def indices(self) -> np.ndarray:
        """(W,) cloud indices of the presses, in the order pressed."""
        return self.execution.indices

    @property
    def passes(self) -> int:
        return len(self.coverage_after)

    def summary(self) -> dict:
        summary = self.execution.summary()
        for waypoint, k in zip(summary["per_waypoint"], self.pass_of):
            waypoint["pass"] = int(k)
        return {**summary, "passes": self.passes,
                "coverage_after_pass": [round(c, 6) for c in self.coverage_after],
                "waypoints_per_pass": np.bincount(self.pass_of, minlength=self.passes).tolist(),
                "planned_path_length_m": round(self.planned_path, 5)}


def later_pass_settings(settings: PlanSettings) -> PlanSettings:
    """The settings of a plan for what a pass left dirty: every dirty point some press is predicted
    to reach, up to the target, whatever ``settings.out_of_reach`` says.

    The first plan's "scale" leaves out the target's share of the reachable points, but a pass
    cleans more than it was planned to (slides, a wider contact), and what is then left of the
    reachable points falls under that share and would never be planned (YCB plate: a pass at 97.1%
    left 33 reachable points dirty and planned nothing); "stop" would end the run with an error
    after the presses already made.
    """
    return dataclasses.replace(settings, out_of_reach="max")


def replanner(cloud: PointCloud, model: ContactModel, settings: PlanSettings, sponge: SpongeSpec = SpongeSpec(),
              spec: PressSpec = PressSpec()):
    """``replan(start, clean, made) -> Plan`` for ``wipe_in_passes``: the planner of ``later_pass_settings``,
    the clean points left out, and the presses ``made = (indices, yaws, maps)`` so far answered with what
    they really touched."""
    settings = later_pass_settings(settings)

    def replan(start, clean, made):
        return plan_coverage(cloud, MeasuredWhereKnown(model, *made), settings, start, sponge, spec, clean=clean)

    return replan


def wipe_in_passes(dish: Dish, cloud: PointCloud, indices, yaws, replan, target: float | None, passes: int = 2,
                   slide: bool = False, retries: int = 0, sponge: SpongeSpec = SpongeSpec(),
                   spec: PressSpec = PressSpec(), start=None, repair=None, reseat: bool = False) -> PassesRun:
    """Execute the presses ``indices, yaws`` (a plan from ``start``), then up to ``passes - 1`` more plans
    (``replan``) for what the physics says they missed.

    A further pass is planned only while the measured coverage is below ``target`` (None: until no
    plan is left), from the last press, with the points touched so far counted clean and the presses
    made so far known by what they touched (``replan(start, clean, made)``); it stops early once the
    planner has nothing left in reach to press. ``repair(indices, yaws, made) -> hook`` gives each
    pass's execution a ``repair`` hook (``check/repair.py``); ``reseat``: as in ``execute``.
    """
    if not 1 <= passes <= MAX_PASSES:
        raise InputError(f"--passes must be 1..{MAX_PASSES} (1: execute the plan as it is), got {passes}")
    needed = len(cloud) if target is None else needed_points(target, len(cloud))
    indices, yaws = np.asarray(indices, dtype=int), np.asarray(yaws, dtype=float)
    runs, pass_of, coverage_after, leads = [], [], [], 0.0
    clean = np.zeros(len(cloud), dtype=bool)
    for k in range(passes):
        made = _made(runs) if runs else None
        if k > 0:
            if clean.sum() >= needed or not len(runs[-1].indices):
                break
            last = cloud.points[runs[-1].indices[-1]]
            plan = replan(last, clean, made)
            if len(plan) == 0:
                break
            indices, yaws = plan.indices, plan.yaws
            leads += float(np.linalg.norm(cloud.points[indices[0]] - last))
        hook = None if repair is None else repair(indices, yaws, made)
        run = execute(dish, cloud, indices, yaws, sponge, spec, slide=slide, retries=retries, repair=hook,
                      reseat=reseat)
        runs.append(run)
        pass_of += [k] * len(run.indices)
        clean |= run.covered
        coverage_after.append(float(clean.mean()))
    joined = _joined(runs, leads)
    return PassesRun(joined, np.array(pass_of, dtype=int), coverage_after,
                     path_length(cloud.points, joined.indices, start))


def wipe_record(record: dict, model: ContactModel, passes: int, slide: bool = False, retries: int = 0,
                repair: bool = False, reseat: bool = False) -> PassesRun:
    """``wipe_in_passes`` for a loaded plan file, replanned (and repaired) with its own settings and ``model``."""
    from sponge.check.execute import dish_for_plan, with_start_lead
    from sponge.plan.plan_file import cloud_from_record, presses_from_record, settings_from_record

    dish = dish_for_plan(record)
    cloud = cloud_from_record(record)
    indices, yaws = presses_from_record(record)
    settings = settings_from_record(record)
    sponge, spec = SpongeSpec.from_dict(record["sponge"]), PressSpec(**record["press"])
    start = record.get("start")
    run = wipe_in_passes(dish, cloud, indices, yaws, replanner(cloud, model, settings, sponge, spec),
                         settings.target, passes, slide, retries, sponge, spec, start,
                         repairer(cloud, model, settings, sponge, spec) if repair else None, reseat)
    return dataclasses.replace(run, execution=with_start_lead(run.execution, cloud, indices, start))


def _made(runs: list[Execution]):
    """The presses of ``runs`` as (indices, yaws, contact maps)."""
    return (np.concatenate([r.indices for r in runs]), np.concatenate([r.yaws for r in runs]),
            np.vstack([r.contact for r in runs]))


def _joined(runs: list[Execution], leads: float) -> Execution:
    def cat(field):
        return np.concatenate([getattr(r, field) for r in runs])

    return Execution(contact=np.vstack([r.contact for r in runs]), converged=cat("converged"),
                     failures=[f for r in runs for f in r.failures],
                     path_length=sum(r.path_length for r in runs) + leads,
                     wall_time=sum(r.wall_time for r in runs), swept=np.vstack([r.swept for r in runs]),
                     slide_failures=[f for r in runs for f in r.slide_failures], retries=cat("retries"),
                     yaws=cat("yaws"), indices=cat("indices"), repaired=cat("repaired"), deferred=cat("deferred"),
                     moved=cat("moved"))
