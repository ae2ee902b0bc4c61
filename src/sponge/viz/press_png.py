"""Picture of one press: the cloud with its contact map, seen from above and from the side."""

from __future__ import annotations

import os
from pathlib import Path

from sponge.perception.camera import PointCloud
from sponge.sim.press import PressResult


def save_press_png(path: str | Path, cloud: PointCloud, result: PressResult, title: str = "") -> None:
    """Write a two-view PNG of a press (written to a temporary file first, then renamed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    pts, hit = cloud.points * 100, result.contact  # centimetres read better
    nodes = result.node_positions * 100
    fig = plt.figure(figsize=(11, 5))
    top = fig.add_subplot(1, 2, 1)
    top.scatter(pts[~hit, 0], pts[~hit, 1], s=4, c="#b8c4d0", label="cloud")
    top.scatter(pts[hit, 0], pts[hit, 1], s=8, c="#d62728", label=f"in contact ({int(hit.sum())} points)")
    top.scatter(*pts[result.index, :2], s=90, marker="x", c="black", label="press point")
    top.set_aspect("equal")
    top.set_xlabel("x (cm)")
    top.set_ylabel("y (cm)")
    top.set_title("from above")
    top.legend(loc="upper right", fontsize=8)

    side = fig.add_subplot(1, 2, 2, projection="3d")
    side.scatter(pts[~hit, 0], pts[~hit, 1], pts[~hit, 2], s=2, c="#b8c4d0", depthshade=False)
    side.scatter(pts[hit, 0], pts[hit, 1], pts[hit, 2], s=6, c="#d62728", depthshade=False)
    side.scatter(nodes[:, 0], nodes[:, 1], nodes[:, 2], s=3, c="#e6b422", depthshade=False, label="sponge nodes")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = (hi - lo).max() / 2
    mid = (hi + lo) / 2
    side.set_xlim(mid[0] - span, mid[0] + span)
    side.set_ylim(mid[1] - span, mid[1] + span)
    side.set_zlim(mid[2] - span / 2, mid[2] + span / 2)
    side.set_box_aspect((2, 2, 1))
    side.view_init(elev=25, azim=-60)
    side.set_title("deformed sponge")
    side.legend(loc="upper right", fontsize=8)
    state = "converged" if result.converged else f"FAILED ({result.failure})"
    fig.suptitle(title or f"press: {state}, {result.net_force:.2f} N")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
