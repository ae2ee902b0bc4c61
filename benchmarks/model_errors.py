"""Where a contact model's wrong points lie: binned by their distance to the edge of the true contact patch.

Usage: python benchmarks/model_errors.py [--data data/contact_v1.h5] [--model default] [--all]

For every scored press of the file (the test split of its training dishes and its held-out dishes,
as ``sponge evaluate-model`` scores them; ``--all``: every converged press), each cloud point's
distance to the nearest point of the other label says how far it is from the patch's edge. The
wrong points are counted per distance band, and the F1 the model would have were every error
beyond a band fixed is printed: what is left is the edge, where the labels themselves move under
nudges no point cloud resolves (``benchmarks/labels.py``).
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial import cKDTree

from sponge.data.dataset_file import load
from sponge.model.evaluate import _rows
from sponge.model.nets import load_model
from sponge.perception.camera import PointCloud

BANDS_MM = (0, 4, 8, 12, 20)


def distance_to_edge(points: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(N,) distance from each point to the nearest point of the other label (inf where there is none)."""
    if truth.all() or not truth.any():
        return np.full(len(points), np.inf)
    to_contact, _ = cKDTree(points[truth]).query(points)
    to_free, _ = cKDTree(points[~truth]).query(points)
    return np.where(truth, to_free, to_contact)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/contact_v1.h5")
    parser.add_argument("--model", default="default")
    parser.add_argument("--all", action="store_true", help="every converged press, not the test split")
    args = parser.parse_args()
    dataset, model = load(args.data), load_model(args.model)
    edges = np.array(BANDS_MM) / 1000
    bands = len(BANDS_MM)
    missed, extra, points, true_positive = np.zeros(bands), np.zeros(bands), np.zeros(bands), 0
    for dish in dataset.dishes.values():
        rows = _rows(dish, not args.all)
        if not len(rows):
            continue
        truth = dish.contact_maps()[rows]
        cloud = PointCloud(dish.points, dish.normals, dish.camera_position, dish.point_area)
        predicted = model.predict_maps(cloud, dish.presses["index"][rows].astype(int),
                                       dish.presses["yaw"][rows].astype(float))
        for t, p in zip(truth, predicted):
            band = np.digitize(distance_to_edge(dish.points, t), edges) - 1  # a press without an edge: the last band
            missed += np.bincount(band[t & ~p], minlength=bands)
            extra += np.bincount(band[p & ~t], minlength=bands)
            points += np.bincount(band, minlength=bands)
            true_positive += int((p & t).sum())

    def f1(fixed_from: int) -> float:
        """F1 were every wrong point in the bands from ``fixed_from`` on put right (a missed one becomes a hit)."""
        hits = true_positive + missed[fixed_from:].sum()
        return float(2 * hits / (2 * hits + missed[:fixed_from].sum() + extra[:fixed_from].sum()))

    wrong = missed + extra
    print(f"# {args.data}, model {args.model}, {'every converged press' if args.all else 'test and held-out presses'}: "
          f"F1 {f1(bands):.4f}, {wrong.sum():.0f} wrong points")
    for k in range(bands):
        upper = f"{BANDS_MM[k + 1]} mm" if k + 1 < bands else "beyond"
        print(f"{BANDS_MM[k]:>2} mm - {upper:>6} from the edge: {points[k]:8.0f} points, {wrong[k]:6.0f} wrong "
              f"({wrong[k] / max(points[k], 1):.2%} of them, {wrong[k] / max(wrong.sum(), 1):.1%} of all wrong; "
              f"{missed[k]:.0f} missed); F1 with every error from here out fixed: {f1(k):.4f}")


if __name__ == "__main__":
    main()
