"""Reading contact datasets: training samples by split, and relabelling without the physics."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from sponge.data.dataset_file import ContactDataset, DishRecord, load
from sponge.data.jobs import SPLIT_NAMES
from sponge.exceptions import InputError
from sponge.sim.labels import LabelRule, contact_map
from sponge.sim.sponge_body import SpongeSpec


@dataclasses.dataclass(frozen=True, eq=False)
class Sample:
    """One converged press as a training sample.

    Attributes:
        dish: Dish key.
        points, normals: (N, 3) float cloud of the dish.
        index: Cloud index of the contact point.
        yaw: Yaw (rad).
        force, young: Target force (N) and Young's modulus (Pa).
        contact: (N,) bool ground-truth contact map.
    """

    dish: str
    points: np.ndarray
    normals: np.ndarray
    index: int
    yaw: float
    force: float
    young: float
    contact: np.ndarray


def samples(dataset: ContactDataset | str | Path, split: str = "train") -> Iterator[Sample]:
    """Yield the converged presses of one split: "train", "val", "test", "heldout" or "all".

    Dishes generated elsewhere (with no split recorded) have every press in "test" by convention
    of the evaluation; see ``SPLIT_NAMES``.
    """
    if not isinstance(dataset, ContactDataset):
        dataset = load(dataset)
    if split != "all" and split not in SPLIT_NAMES:
        raise InputError(f"unknown split {split!r}; use one of {', '.join(SPLIT_NAMES)} or all")
    for dish in dataset.dishes.values():
        keep = dish.presses["converged"].copy()
        if split != "all":
            keep &= dish.presses["split"] == SPLIT_NAMES.index(split)
        if not keep.any():
            continue
        maps = dish.contact_maps()
        for row in np.flatnonzero(keep):
            yield Sample(dish.key, dish.points, dish.normals, int(dish.presses["index"][row]),
                         float(dish.presses["yaw"][row]), float(dish.presses["target_force"][row]),
                         float(dish.presses["young"][row]), maps[row])


def relabel(dish: DishRecord, sponge: SpongeSpec, rule: LabelRule) -> np.ndarray:
    """(P, N) bool contact maps of a dish's presses recomputed with another label rule.

    Uses the stored deformed nodes and per-node contact force magnitudes; failed presses stay empty.
    """
    triangles = sponge.boundary_triangles()
    maps = np.zeros((dish.count, len(dish.points)), dtype=bool)
    for row in np.flatnonzero(dish.presses["converged"]):
        forces = dish.presses["node_force"][row].astype(np.float64)[:, None]
        maps[row] = contact_map(dish.points, dish.presses["node_positions"][row].astype(np.float64), forces,
                                triangles, sponge.radius, rule)
    return maps
