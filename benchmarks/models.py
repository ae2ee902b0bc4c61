"""Contact models side by side on a dataset: local, paper, rigid footprint and the oracle.

Usage: python benchmarks/models.py --data data/contact_v1.h5 [--local DIR] [--paper DIR] [--oracle-presses 3]

The learned models are scored with the `sponge evaluate-model` protocol (test split of the training
dishes, held-out dishes, moved copies). The oracle re-simulates a few test presses per dish and is
compared with their stored labels (it is the ground truth, so this measures determinism).
"""

from __future__ import annotations

import argparse

import numpy as np

from sponge.data import dataset_file
from sponge.data.jobs import SPLIT_NAMES
from sponge.geometry.dishes import dish_from_source
from sponge.model.base import contact_metrics
from sponge.model.evaluate import evaluate
from sponge.model.nets import load_model
from sponge.model.rigid import RigidFootprint
from sponge.model.simulated import SimulatedContact
from sponge.perception.camera import PointCloud
from sponge.sim.sponge_body import SpongeSpec


def curved_f1(model, dataset) -> float:
    """F1 on presses whose contact point is curved: normal tilted more than 15 degrees from vertical."""
    pred, truth = [], []
    for dish in dataset.dishes.values():
        ok = dish.presses["converged"] & np.isin(dish.presses["split"], [2, 3])
        tilt = np.degrees(np.arccos(np.clip(dish.normals[dish.presses["index"], 2], -1, 1)))
        rows = np.flatnonzero(ok & (tilt > 15))
        if len(rows):
            cloud = PointCloud(dish.points, dish.normals, dish.camera_position, dish.point_area)
            pred.append(model.predict_maps(cloud, dish.presses["index"][rows], dish.presses["yaw"][rows]).ravel())
            truth.append(dish.contact_maps()[rows].ravel())
    return contact_metrics(np.concatenate(pred), np.concatenate(truth))["f1"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--local", default="default")
    parser.add_argument("--paper")
    parser.add_argument("--oracle-presses", type=int, default=3)
    args = parser.parse_args()
    dataset = dataset_file.load(args.data)
    sponge = SpongeSpec.from_dict(dataset.settings["sponge"])  # the rigid footprint and the oracle of the data's sponge
    models = {"local": load_model(args.local), "rigid": RigidFootprint(sponge)}
    if args.paper:
        models["paper"] = load_model(args.paper)
    print("| model | seen test F1 | IoU | precision | recall | held-out F1 | moved copies F1 | curved points F1 |")
    print("|---|---|---|---|---|---|---|---|")
    for name, model in models.items():
        r = evaluate(model, dataset)
        print(f"| {name} | {r['seen']['f1']:.3f} | {r['seen']['iou']:.3f} | {r['seen']['precision']:.3f} | "
              f"{r['seen']['recall']:.3f} | {r['heldout']['f1']:.3f} | {r['posed']['f1']:.3f} | "
              f"{curved_f1(model, dataset):.3f} |", flush=True)
    pred, truth = [], []
    rng = np.random.default_rng(0)
    for dish in dataset.dishes.values():
        split = SPLIT_NAMES.index("heldout" if dish.role == "heldout" else "test")
        rows = np.flatnonzero(dish.presses["converged"] & (dish.presses["split"] == split))
        rows = rng.choice(rows, min(args.oracle_presses, len(rows)), replace=False)
        oracle = SimulatedContact(dish_from_source(dish.source), sponge)
        cloud = PointCloud(dish.points, dish.normals, dish.camera_position, dish.point_area)
        pred.append(oracle.predict_maps(cloud, dish.presses["index"][rows], dish.presses["yaw"][rows]).ravel())
        truth.append(dish.contact_maps()[rows].ravel())
    m = contact_metrics(np.concatenate(pred), np.concatenate(truth))
    print(f"| oracle ({sum(len(p) for p in pred) // len(dataset.dishes[next(iter(dataset.dishes))].points)} "
          f"re-simulated presses) | {m['f1']:.3f} | {m['iou']:.3f} | {m['precision']:.3f} | {m['recall']:.3f} | | | |")


if __name__ == "__main__":
    main()
