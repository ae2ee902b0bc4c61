"""Picture of a contact dataset: a few contact maps of each dish, seen from above."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sponge.data.dataset_file import ContactDataset


def save_dataset_png(path: str | Path, dataset: ContactDataset, per_dish: int = 3, seed: int = 0) -> None:
    """One row per dish, ``per_dish`` random converged presses each (contact in red, press point x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dishes = [d for d in dataset.dishes.values() if d.presses["converged"].any()]
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(len(dishes), per_dish, figsize=(2.6 * per_dish, 2.5 * len(dishes)), squeeze=False)
    for row, dish in zip(axes, dishes):
        maps = dish.contact_maps()
        chosen = rng.choice(np.flatnonzero(dish.presses["converged"]), min(per_dish, int(dish.presses["converged"].sum())),
                            replace=False)
        pts = dish.points * 100
        for ax, press in zip(row, chosen):
            hit = maps[press]
            ax.scatter(pts[~hit, 0], pts[~hit, 1], s=1, c="#b8c4d0")
            ax.scatter(pts[hit, 0], pts[hit, 1], s=3, c="#d62728")
            ax.scatter(*pts[dish.presses["index"][press], :2], s=40, marker="x", c="black")
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{dish.key} ({dish.role})\nyaw {np.degrees(dish.presses['yaw'][press]):.0f} deg, "
                         f"{int(hit.sum())} pts", fontsize=7)
        for ax in row[len(chosen):]:
            ax.axis("off")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
