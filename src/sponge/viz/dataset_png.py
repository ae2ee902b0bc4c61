"""Picture of a contact dataset: a few contact maps of each dish family, seen from above."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sponge.data.dataset_file import ContactDataset


def save_dataset_png(path: str | Path, dataset: ContactDataset, per_row: int = 4, seed: int = 0) -> None:
    """One row per dish family (and per mesh file), ``per_row`` random converged presses each.

    Contact points in red, the press point as a cross, the cloud in grey, seen from above.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list] = {}
    for dish in dataset.dishes.values():
        if dish.presses["converged"].any():
            family = dish.source.get("family") or dish.name
            groups.setdefault(family, []).append(dish)
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(len(groups), per_row, figsize=(2.6 * per_row, 2.6 * len(groups)), squeeze=False)
    for row, (family, dishes) in zip(axes, groups.items()):
        choices = [(d, r) for d in dishes for r in np.flatnonzero(d.presses["converged"])]
        picked = [choices[i] for i in rng.choice(len(choices), min(per_row, len(choices)), replace=False)]
        for ax, (dish, press) in zip(row, picked):
            hit = dish.contact_maps()[press]
            pts = dish.points * 100  # centimetres
            ax.scatter(pts[~hit, 0], pts[~hit, 1], s=1, c="#b8c4d0")
            ax.scatter(pts[hit, 0], pts[hit, 1], s=3, c="#d62728")
            ax.scatter(*pts[dish.presses["index"][press], :2], s=40, marker="x", c="black")
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{dish.key} ({dish.role})\nyaw {np.degrees(dish.presses['yaw'][press]):.0f} deg, "
                         f"{int(hit.sum())} points", fontsize=7)
        for ax in row[len(picked):]:
            ax.axis("off")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
