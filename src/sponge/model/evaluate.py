"""Evaluating a contact model against simulated ground truth: seen test split, held-out dishes, poses."""

from __future__ import annotations

import numpy as np

from sponge.data.dataset_file import ContactDataset, DishRecord
from sponge.data.jobs import SPLIT_NAMES
from sponge.model.base import ContactModel, contact_metrics
from sponge.perception.camera import PointCloud
from sponge.sim.frames import half_turn_yaw, tool_rotation


def yaw_after_transform(normal: np.ndarray, yaw: float, rotation: np.ndarray) -> float:
    """The yaw that names the same physical sponge placement after the dish is rotated by ``rotation``."""
    turned = rotation @ tool_rotation(normal, yaw)[:, 0]
    base = tool_rotation(rotation @ normal, 0.0)
    angle = np.arctan2(base[:, 1] @ turned, base[:, 0] @ turned)
    return float(half_turn_yaw(angle))


def _posed(dish: DishRecord, rng) -> tuple[PointCloud, np.ndarray]:
    """A randomly turned (about the vertical) and shifted copy of the dish's cloud, and its rotation."""
    angle = rng.uniform(-np.pi, np.pi)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    shift = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.2)])
    cloud = PointCloud(dish.points @ rotation.T + shift, dish.normals @ rotation.T,
                       rotation @ dish.camera_position + shift, dish.point_area)
    return cloud, rotation


def _flat(arrays) -> np.ndarray:
    return np.concatenate([a.ravel() for a in arrays])


def _rows(dish: DishRecord, use_splits: bool) -> np.ndarray:
    ok = dish.presses["converged"]
    if not use_splits:
        return np.flatnonzero(ok)
    split = "heldout" if dish.role == "heldout" else "test"
    return np.flatnonzero(ok & (dish.presses["split"] == SPLIT_NAMES.index(split)))


def evaluate(model: ContactModel, dataset: ContactDataset, use_splits: bool = True, posed: bool = True,
             seed: int = 0) -> dict:
    """Precision, recall, F1 and IoU per dish and overall.

    Args:
        use_splits: Score the test split of training dishes and all presses of held-out dishes (for a
            model trained on this file); otherwise every converged press is test data.
        posed: Also score randomly rotated and shifted copies of every dish (pose invariance).

    Returns:
        {"f1", "iou", "precision", "recall", "maps", "seen": {...}, "heldout": {...},
         "posed": {...}, "per_dish": {key: {...}}}: "seen"/"heldout" aggregate their dishes, "posed" is
        all scored presses again on moved copies of the dishes.
    """
    rng = np.random.default_rng(seed)
    per_dish, groups = {}, {"seen": ([], []), "heldout": ([], []), "posed": ([], [])}
    for key, dish in dataset.dishes.items():
        rows = _rows(dish, use_splits)
        if not len(rows):
            continue
        truth = dish.contact_maps()[rows]
        indices, yaws = dish.presses["index"][rows].astype(int), dish.presses["yaw"][rows].astype(float)
        cloud = PointCloud(dish.points, dish.normals, dish.camera_position, dish.point_area)
        predicted = model.predict_maps(cloud, indices, yaws)
        group = "heldout" if dish.role == "heldout" else "seen"
        groups[group][0].append(predicted)
        groups[group][1].append(truth)
        per_dish[key] = {"role": dish.role, **contact_metrics(predicted, truth)}
        if posed:
            moved, rotation = _posed(dish, rng)
            moved_yaws = np.array([yaw_after_transform(dish.normals[i], y, rotation) for i, y in zip(indices, yaws)])
            moved_pred = model.predict_maps(moved, indices, moved_yaws)
            groups["posed"][0].append(moved_pred)
            groups["posed"][1].append(truth)
            per_dish[key]["posed_f1"] = contact_metrics(moved_pred, truth)["f1"]
    result = {}
    for name, (pred, truth) in groups.items():
        if pred:
            result[name] = contact_metrics(_flat(pred), _flat(truth))
    everything = [p for name in ("seen", "heldout") for p in groups[name][0]]
    truths = [t for name in ("seen", "heldout") for t in groups[name][1]]
    overall = contact_metrics(_flat(everything), _flat(truths)) if everything else {}
    return {**overall, **result, "per_dish": per_dish, "model": model.name}
