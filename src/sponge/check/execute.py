"""Executing a plan in the physics: every waypoint pressed in order, coverage measured on the cloud.

The presses use the same sponge, force, simulator and labelling rule as the data generation, so the
measured coverage is what the contact models were trained to predict.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from pathlib import Path

import numpy as np

from sponge.exceptions import InputError
from sponge.geometry.dishes import Dish, dish_from_source
from sponge.perception.camera import PointCloud
from sponge.sim.labels import LabelRule
from sponge.sim.press import PressResult, PressSpec, blocked_from_above, press
from sponge.sim.scene import PressScene, SimSpec
from sponge.sim.slide import SurfaceGraph, slide_lifts
from sponge.sim.slide import slide as slide_to
from sponge.sim.sponge_body import SpongeSpec

# How ``Execution.slide_failures`` begins where a reseated waypoint kept the sponge as it slid in.
KEPT_SLID_IN = "kept as slid in"


@dataclasses.dataclass(frozen=True, eq=False)
class Execution:
    """What executing a plan did.

    Attributes:
        contact: (W, N) bool real contact map of each press (empty for failed presses).
        converged: (W,) bool.
        failures: (W,) str failure reason per press ("" when converged).
        path_length: Open path between the press points (m); over the surface when sliding.
        wall_time: s.
        swept: (W, N) bool contact while sliding to each waypoint (all False without ``slide``).
        slide_failures: (W,) str why the slide to each waypoint stopped early ("" when it did not), or
            why a reseated waypoint kept the sponge as it slid in ("kept as slid in: ...").
        retries: (W,) int presses tried again with the sponge turned or moved (``execute(retries=...)``).
        yaws: (W,) float yaw (radians) of the press that counted (the plan's, or a retry's).
        indices: (W,) int cloud indices of the presses, in the order pressed.
        repaired: (W,) bool presses added while executing (``execute(repair=...)``), not in the plan.
        deferred: (W,) bool presses made after the plan's next one, reached by sliding from it,
            because from above they had no room (``execute(slide=True)``).
        moved: (W,) bool blocked presses that settled moved down the wall (``execute(retries=3)``).
    """

    contact: np.ndarray
    converged: np.ndarray
    failures: list[str]
    path_length: float
    wall_time: float
    swept: np.ndarray
    slide_failures: list[str]
    retries: np.ndarray
    yaws: np.ndarray
    indices: np.ndarray
    repaired: np.ndarray
    deferred: np.ndarray
    moved: np.ndarray

    @property
    def kept_slid_in(self) -> int:
        """How many reseated waypoints kept the sponge as it slid in (their fresh press failed)."""
        return sum(f.startswith(KEPT_SLID_IN) for f in self.slide_failures)

    @property
    def covered(self) -> np.ndarray:
        return (self.contact | self.swept).any(axis=0)

    @property
    def coverage(self) -> float:
        return float(self.covered.mean()) if len(self.contact) else 0.0

    def summary(self) -> dict:
        seen = np.zeros(self.contact.shape[1], dtype=bool)
        per_waypoint = []
        for k, (contact, swept) in enumerate(zip(self.contact, self.swept)):
            touched = contact | swept
            per_waypoint.append({"order": k, "converged": bool(self.converged[k]), "failure": self.failures[k],
                                 "contact_points": int(contact.sum()), "swept_points": int(swept.sum()),
                                 "slide_failure": self.slide_failures[k], "retries": int(self.retries[k]),
                                 "yaw_deg": round(float(np.degrees(self.yaws[k])), 3),
                                 "cloud_index": int(self.indices[k]), "repair": bool(self.repaired[k]),
                                 "deferred": bool(self.deferred[k]), "moved": bool(self.moved[k]),
                                 "new_points": int((touched & ~seen).sum())})
            seen |= touched
        return {"coverage": round(self.coverage, 6), "waypoints": int(len(self.contact)),
                "failed_presses": int((~self.converged).sum()), "path_length_m": round(self.path_length, 5),
                "retried_presses": int((self.retries > 0).sum()), "repair_presses": int(self.repaired.sum()),
                "deferred_presses": int(self.deferred.sum()), "moved_presses": int(self.moved.sum()),
                "kept_slid_in_presses": self.kept_slid_in,
                "press_coverage": round(float(self.contact.any(axis=0).mean()), 6) if len(self.contact) else 0.0,
                "wall_time_s": round(self.wall_time, 2), "per_waypoint": per_waypoint}


def dish_for_plan(record: dict) -> Dish:
    """The dish a plan was made for, rebuilt from the plan's record (and checked to be the same)."""
    source = record["dish"]["source"]
    if "cloud_path" in source:
        raise InputError("this plan was made from a point cloud, which has no mesh to simulate; execute it on "
                         "the robot (sponge export), or plan from a mesh (--dish) to check it in the physics")
    if "path" in source:
        path = Path(source["path"])
        if not path.is_file():
            raise InputError(f"the plan's mesh {str(path)!r} is gone; put it back to execute the plan")
        if source.get("sha256") and hashlib.sha256(path.read_bytes()).hexdigest() != source["sha256"]:
            raise InputError(f"the mesh {str(path)!r} changed since the plan was made; plan again")
    return dish_from_source(source)


# A press that fails is tried again turned by these (degrees), in order: on the YCB plate's crease the
# force of 4 timed-out presses settled at +45 or -45 degrees in 3 cases, the same press turned 90
# degrees in none (NOTES.md).
RETRY_TURNS_DEG = (45.0, -45.0)
# The last retry moves a press still blocked (no collision-free start: the rim or the wall above it
# in the sponge's way) down the wall by this much (m), at its planned yaw: on a YCB bowl scan's plan
# each of its 6 blocked presses settled 4-7 mm down the wall (NOTES.md).
MOVE_DOWN_M = (0.003, 0.008)
MAX_RETRIES = len(RETRY_TURNS_DEG) + 1


def down_the_wall(scene: PressScene, cloud: PointCloud, index: int, yaw: float,
                  spec: PressSpec = PressSpec()) -> int | None:
    """The nearest cloud point ``MOVE_DOWN_M`` down the wall from ``index`` (within 45 degrees of the
    steepest descent along its tangent plane) where a press at ``yaw`` has room from above; None on
    a floor or a rim's top (less than 15 degrees of slope) or where no such point has room."""
    point, normal = cloud.points[index], cloud.normals[index]
    down = normal[2] * normal - np.array([0.0, 0.0, 1.0])  # -z less its part along the normal
    slope = float(np.linalg.norm(down))
    if slope < np.sin(np.radians(15.0)):
        return None
    offsets = cloud.points - point
    distance = np.linalg.norm(offsets, axis=1)
    near = np.flatnonzero((distance >= MOVE_DOWN_M[0]) & (distance <= MOVE_DOWN_M[1])
                          & (offsets @ (down / slope) >= np.cos(np.radians(45.0)) * distance))
    for j in near[np.argsort(distance[near], kind="stable")]:
        if not blocked_from_above(scene, cloud, int(j), yaw, spec):
            return int(j)
    return None


def execute(dish: Dish, cloud: PointCloud, indices, yaws, sponge: SpongeSpec = SpongeSpec(),
            spec: PressSpec = PressSpec(), rule: LabelRule = LabelRule(), sim: SimSpec = SimSpec(),
            slide: bool = False, speed: float = 0.05, retries: int = 0, repair=None,
            reseat: bool = False) -> Execution:
    """Press at every (index, yaw) in order and label each press's contact on ``cloud``.

    With ``slide`` the sponge stays pressed between waypoints and slides over the surface at
    ``speed`` m/s (after a failed press it starts the next one afresh); what it touches on the way
    counts toward coverage. With ``reseat`` (implies ``slide``) the sponge that slid into a waypoint
    is lifted and pressed there afresh: a slid-in sponge is sheared and touches less than a fresh
    press (37-91% of it on one plate plan, NOTES.md), and the fresh press is what the models
    predict; what the slid-in sponge touched counts with the slide's sweep. Where the fresh press
    fails (after its retries) the sponge is put back as it slid in, which then counts as the
    waypoint's press, and the next slide starts from there. With ``retries`` a press
    that fails (its force does not settle, it is blocked, ...: what a robot's force control notices)
    is lifted and pressed again at the same point turned by ``RETRY_TURNS_DEG``, at most ``retries``
    times; the first that converges counts. ``retries`` 3 adds a last one for a press still blocked
    (no collision-free start, which a robot meets before it touches): moved ``MOVE_DOWN_M`` down the
    wall (``down_the_wall``) at its planned yaw; the waypoint's index is then the moved one.
    When sliding, a press that would start from above (the slide to it lifts, or the press before
    failed) where it has no room at any yaw it may be tried at is made after the next press instead,
    reached by a slide from there (once; ``Execution.deferred``).
    ``repair(made, clean, remaining) -> [(position, index, yaw), ...]`` is asked after every press
    (``made``: the presses so far as (indices, yaws, contact maps), ``clean``: (N,) bool touched so
    far, ``remaining``: the (index, yaw) pairs still to press) for presses to add, each before
    ``remaining[position]`` (``len(remaining)``: at the end; ``check/repair.py``).
    """
    if not 0 <= retries <= MAX_RETRIES:
        raise InputError(f"--retries must be 0..{MAX_RETRIES} (turns of "
                         f"{', '.join(f'{t:+g}' for t in RETRY_TURNS_DEG)} degrees, then a blocked press moved "
                         f"down the wall), got {retries}")
    began = time.perf_counter()
    slide = slide or reseat
    scene = PressScene(dish, sponge, sim)
    queue = [(int(i), float(y), False, False) for i, y in zip(indices, yaws)]  # index, yaw, repaired, deferred
    contact, swept, converged, tries, used_yaws, failures, slide_failures, moves = [], [], [], [], [], [], [], []
    clean = np.zeros(len(cloud), dtype=bool)
    length = 0.0
    previous: PressResult | None = None
    graph = SurfaceGraph(cloud) if slide else None
    turns = np.radians([0.0, *RETRY_TURNS_DEG[:retries]])

    def no_room_from_above(index: int, yaw: float) -> bool:
        if not all(blocked_from_above(scene, cloud, index, yaw + t, spec) for t in turns):
            return False
        return (previous is None or not previous.converged
                or bool(slide_lifts(scene, graph, previous.index, previous.yaw, index, yaw, speed)))

    k = 0
    while k < len(queue):
        index, yaw, _, deferred = queue[k]
        if slide and not deferred and k + 1 < len(queue) and no_room_from_above(index, yaw):
            queue[k], queue[k + 1] = queue[k + 1], (index, yaw, queue[k][2], True)
            continue
        slid_in = None  # with reseat: the arrival, its slide's sweep and the scene's state then
        if slide and previous is not None and previous.converged:
            moved = slide_to(scene, cloud, previous.index, previous.yaw, index, yaw, spec, rule, speed, graph=graph)
            result, on_the_way = moved.arrival, moved.swept
            slide_failures.append(moved.failure)
            length += moved.length
            if reseat and not moved.failure:  # settled where it slid in (a failed slide's arrival is a fresh press)
                slid_in = result, on_the_way, scene.snapshot()
                on_the_way = on_the_way | result.contact
                result = press(scene, cloud, index, yaw, spec, rule)
        else:
            result, on_the_way = press(scene, cloud, index, yaw, spec, rule), np.zeros(len(cloud), dtype=bool)
            slide_failures.append("")
            if k > 0:
                length += float(np.linalg.norm(cloud.points[index] - cloud.points[queue[k - 1][0]]))
        tried, moved = 0, False
        for turn in RETRY_TURNS_DEG[:retries]:
            if result.converged:
                break
            result = press(scene, cloud, index, yaw + np.radians(turn), spec, rule)
            tried += 1
        if retries == MAX_RETRIES and result.failure.startswith("blocked"):
            lower = down_the_wall(scene, cloud, index, yaw, spec)
            if lower is not None:  # kept where it settles (a failed try there leaves the waypoint blocked)
                tried += 1
                shifted = press(scene, cloud, lower, yaw, spec, rule)
                if shifted.converged:
                    result, queue[k], moved = shifted, (lower, *queue[k][1:]), True
        if slid_in is not None and not result.converged:
            failed = result.failure
            result, on_the_way, state = slid_in
            scene.restore(state)
            slide_failures[-1] = f"{KEPT_SLID_IN}: pressed afresh it failed ({failed})"
        contact.append(result.contact)
        swept.append(on_the_way)
        converged.append(result.converged)
        tries.append(tried)
        moves.append(moved)
        used_yaws.append(result.yaw)
        failures.append(result.failure)
        clean |= result.contact | on_the_way
        previous = result
        k += 1
        if repair is not None:
            made = (np.array([q[0] for q in queue[:k]]), np.array(used_yaws), np.array(contact))
            added = sorted(repair(made, clean, [q[:2] for q in queue[k:]]), key=lambda a: a[0])
            for shift, (position, i, y) in enumerate(added):
                queue.insert(k + position + shift, (int(i), float(y), True, False))
    count = len(queue)
    shape = (count, len(cloud))
    return Execution(np.array(contact, dtype=bool).reshape(shape), np.array(converged, dtype=bool), failures, length,
                     time.perf_counter() - began, np.array(swept, dtype=bool).reshape(shape), slide_failures,
                     np.array(tries, dtype=int), np.array(used_yaws, dtype=float),
                     np.array([q[0] for q in queue], dtype=int), np.array([q[2] for q in queue], dtype=bool),
                     np.array([q[3] for q in queue], dtype=bool), np.array(moves, dtype=bool))


def execute_record(record: dict, slide: bool = False, retries: int = 0, reseat: bool = False) -> Execution:
    """Execute a loaded plan file (see ``sponge.plan.plan_file``)."""
    from sponge.plan.plan_file import cloud_from_record, presses_from_record

    dish = dish_for_plan(record)
    cloud = cloud_from_record(record)
    indices, yaws = presses_from_record(record)
    press_spec = PressSpec(**record["press"])
    result = execute(dish, cloud, indices, yaws, SpongeSpec.from_dict(record["sponge"]), press_spec, slide=slide,
                     retries=retries, reseat=reseat)
    return with_start_lead(result, cloud, indices, record.get("start"))


def with_start_lead(run: Execution, cloud: PointCloud, indices, start) -> Execution:
    """``run`` with the way from a plan's ``start`` (None: none) to its first press added to its path."""
    if start is None or not len(indices):
        return run
    lead = float(np.linalg.norm(cloud.points[indices[0]] - np.asarray(start, dtype=float)))
    return dataclasses.replace(run, path_length=run.path_length + lead)
