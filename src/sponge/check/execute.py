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
from sponge.plan.tour import path_length
from sponge.sim.labels import LabelRule
from sponge.sim.press import PressSpec, press
from sponge.sim.scene import PressScene, SimSpec
from sponge.sim.sponge_body import SpongeSpec


@dataclasses.dataclass(frozen=True, eq=False)
class Execution:
    """What executing a plan did.

    Attributes:
        contact: (W, N) bool real contact map of each press (empty for failed presses).
        converged: (W,) bool.
        failures: (W,) str failure reason per press ("" when converged).
        path_length: Open path between the press points (m).
        wall_time: s.
    """

    contact: np.ndarray
    converged: np.ndarray
    failures: list[str]
    path_length: float
    wall_time: float

    @property
    def covered(self) -> np.ndarray:
        return self.contact.any(axis=0) if len(self.contact) else np.zeros(0, dtype=bool)

    @property
    def coverage(self) -> float:
        return float(self.covered.mean()) if len(self.contact) else 0.0

    def summary(self) -> dict:
        seen = np.zeros(self.contact.shape[1], dtype=bool)
        per_waypoint = []
        for k, contact in enumerate(self.contact):
            per_waypoint.append({"order": k, "converged": bool(self.converged[k]), "failure": self.failures[k],
                                 "contact_points": int(contact.sum()), "new_points": int((contact & ~seen).sum())})
            seen |= contact
        return {"coverage": round(self.coverage, 6), "waypoints": int(len(self.contact)),
                "failed_presses": int((~self.converged).sum()), "path_length_m": round(self.path_length, 5),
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


def execute(dish: Dish, cloud: PointCloud, indices, yaws, sponge: SpongeSpec = SpongeSpec(),
            spec: PressSpec = PressSpec(), rule: LabelRule = LabelRule(), sim: SimSpec = SimSpec()) -> Execution:
    """Press at every (index, yaw) in order and label each press's contact on ``cloud``."""
    began = time.perf_counter()
    scene = PressScene(dish, sponge, sim)
    contact = np.zeros((len(indices), len(cloud)), dtype=bool)
    converged = np.zeros(len(indices), dtype=bool)
    failures = []
    for k, (index, yaw) in enumerate(zip(indices, yaws)):
        result = press(scene, cloud, int(index), float(yaw), spec, rule)
        contact[k], converged[k] = result.contact, result.converged
        failures.append(result.failure)
    return Execution(contact, converged, failures, path_length(cloud.points, np.asarray(indices, dtype=int)),
                     time.perf_counter() - began)


def execute_record(record: dict) -> Execution:
    """Execute a loaded plan file (see ``sponge.plan.plan_file``)."""
    from sponge.plan.plan_file import cloud_from_record

    dish = dish_for_plan(record)
    cloud = cloud_from_record(record)
    indices = [w["cloud_index"] for w in record["waypoints"]]
    yaws = [np.radians(w["yaw_deg"]) for w in record["waypoints"]]
    press_spec = PressSpec(**record["press"])
    result = execute(dish, cloud, indices, yaws, SpongeSpec.from_dict(record["sponge"]), press_spec)
    start = record.get("start")
    if start is not None:
        result = dataclasses.replace(result, path_length=path_length(cloud.points, np.asarray(indices, dtype=int),
                                                                     start))
    return result
