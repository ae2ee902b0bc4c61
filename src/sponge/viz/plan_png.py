"""Pictures of a plan: the cloud coloured by how many presses cover each point, and the tour."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sponge.perception.camera import PointCloud
from sponge.sim.frames import tool_rotation


def _footprint(point, normal, yaw, size) -> np.ndarray:
    """Corners (5, 3) of the sponge's rectangle at a press, closed."""
    rotation = tool_rotation(normal, yaw)
    hx, hy = size[0] / 2, size[1] / 2
    corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy], [hx, hy]])
    return point + corners[:, :1] * rotation[:, 0] + corners[:, 1:] * rotation[:, 1]


def save_plan_png(path: str | Path, cloud: PointCloud, indices, yaws, counts, sponge_size, title: str = "",
                  start=None, counted: str = "predicted", added=None) -> None:
    """Top view and perspective view of the plan (written to a temporary file, then renamed).

    ``added``: (W,) bool presses added while executing (``execute --repair``), marked apart.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import colors

    path = Path(path)
    pts = cloud.points * 100  # centimetres read better
    counts = np.asarray(counts)
    top_count = max(int(counts.max()), 1)
    cmap = plt.get_cmap("viridis", top_count)
    norm = colors.BoundaryNorm(np.arange(0.5, top_count + 1.5), cmap.N)
    path_xyz = pts[np.asarray(indices, dtype=int)]
    if start is not None:
        path_xyz = np.vstack([np.asarray(start) * 100, path_xyz])

    fig = plt.figure(figsize=(13, 6))
    top = fig.add_subplot(1, 2, 1)
    miss = counts == 0
    top.scatter(pts[miss, 0], pts[miss, 1], s=14, c="#d62728", marker="x", label=f"not covered ({int(miss.sum())})")
    sc = top.scatter(pts[~miss, 0], pts[~miss, 1], s=7, c=counts[~miss], cmap=cmap, norm=norm)
    for k, (index, yaw) in enumerate(zip(indices, yaws)):
        rect = _footprint(cloud.points[index], cloud.normals[index], yaw, sponge_size) * 100
        top.plot(rect[:, 0], rect[:, 1], color="#999999", lw=0.6, alpha=0.6)
    top.plot(path_xyz[:, 0], path_xyz[:, 1], "-", color="#ff7f0e", lw=1.6, label="tour")
    added = np.zeros(len(indices), bool) if added is None else np.asarray(added, bool)
    presses = path_xyz[len(path_xyz) - len(indices):]
    top.scatter(presses[~added, 0], presses[~added, 1], s=30, c="#ff7f0e", edgecolors="black", zorder=3)
    if added.any():
        top.scatter(presses[added, 0], presses[added, 1], s=40, c="#9467bd", marker="s", edgecolors="black",
                    zorder=4, label=f"added where a press missed ({int(added.sum())})")
    for k, xyz in enumerate(pts[np.asarray(indices, dtype=int)]):
        top.annotate(str(k + 1), xyz[:2], fontsize=7, xytext=(3, 3), textcoords="offset points")
    top.set_aspect("equal")
    top.set_xlabel("x (cm)")
    top.set_ylabel("y (cm)")
    top.set_title(f"from above: {counted} presses per point, sponge footprints, tour")
    top.legend(loc="upper right", fontsize=8)
    fig.colorbar(sc, ax=top, shrink=0.7, label="presses covering the point", ticks=range(1, top_count + 1))

    side = fig.add_subplot(1, 2, 2, projection="3d")
    side.scatter(pts[miss, 0], pts[miss, 1], pts[miss, 2], s=10, c="#d62728", marker="x", depthshade=False)
    side.scatter(pts[~miss, 0], pts[~miss, 1], pts[~miss, 2], s=3, c=counts[~miss], cmap=cmap, norm=norm,
                 depthshade=False)
    side.plot(path_xyz[:, 0], path_xyz[:, 1], path_xyz[:, 2], "-o", color="#ff7f0e", ms=3, lw=1.2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span, mid = (hi - lo).max() / 2, (hi + lo) / 2
    side.set_xlim(mid[0] - span, mid[0] + span)
    side.set_ylim(mid[1] - span, mid[1] + span)
    side.set_zlim(mid[2] - span / 2, mid[2] + span / 2)
    side.view_init(elev=35, azim=-60)
    side.set_title("perspective")
    side.set_xlabel("x (cm)")
    side.set_ylabel("y (cm)")
    side.set_zlabel("z (cm)")
    fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
