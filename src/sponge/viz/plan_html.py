"""A self-contained interactive 3D view of a plan (plotly; the page carries its own script)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sponge.perception.camera import PointCloud
from sponge.viz.plan_png import _footprint


def save_plan_html(path: str | Path, cloud: PointCloud, indices, yaws, counts, sponge_size, title: str = "",
                   start=None) -> None:
    import plotly.graph_objects as go

    path = Path(path)
    pts = cloud.points * 100
    counts = np.asarray(counts)
    indices = np.asarray(indices, dtype=int)
    miss = counts == 0
    traces = [
        go.Scatter3d(x=pts[~miss, 0], y=pts[~miss, 1], z=pts[~miss, 2], mode="markers", name="covered",
                     marker=dict(size=2.5, color=counts[~miss], colorscale="Viridis", cmin=1,
                                 colorbar=dict(title="presses"), showscale=True),
                     text=[f"point {i}: {c} presses" for i, c in zip(np.flatnonzero(~miss), counts[~miss])],
                     hoverinfo="text"),
        go.Scatter3d(x=pts[miss, 0], y=pts[miss, 1], z=pts[miss, 2], mode="markers", name="not covered",
                     marker=dict(size=3.5, color="#d62728", symbol="x")),
    ]
    path_xyz = pts[indices]
    if start is not None:
        path_xyz = np.vstack([np.asarray(start) * 100, path_xyz])
    traces.append(go.Scatter3d(x=path_xyz[:, 0], y=path_xyz[:, 1], z=path_xyz[:, 2], mode="lines",
                               name="tour", line=dict(color="#ff7f0e", width=5)))
    traces.append(go.Scatter3d(
        x=pts[indices, 0], y=pts[indices, 1], z=pts[indices, 2], mode="markers+text", name="presses",
        text=[str(k + 1) for k in range(len(indices))], textposition="top center",
        marker=dict(size=5, color="#ff7f0e", line=dict(color="black", width=1)),
        hovertext=[f"press {k + 1}: point {i}, yaw {np.degrees(y):.0f} deg" for k, (i, y) in
                   enumerate(zip(indices, yaws))], hoverinfo="text"))
    rects = [np.vstack([_footprint(cloud.points[i], cloud.normals[i], y, sponge_size) * 100, [[np.nan] * 3]])
             for i, y in zip(indices, yaws)]
    if rects:
        r = np.vstack(rects)
        traces.append(go.Scatter3d(x=r[:, 0], y=r[:, 1], z=r[:, 2], mode="lines", name="sponge footprints",
                                   line=dict(color="#888888", width=2),
                                   visible="legendonly"))
    fig = go.Figure(traces)
    fig.update_layout(title=title, scene=dict(aspectmode="data", xaxis_title="x (cm)", yaxis_title="y (cm)",
                                              zaxis_title="z (cm)"), margin=dict(l=0, r=0, t=40, b=0),
                      legend=dict(x=0.01, y=0.01, xanchor="left", yanchor="bottom"))
    tmp = path.with_name(f".{path.stem}.tmp.html")
    fig.write_html(tmp, include_plotlyjs=True, full_html=True)
    os.replace(tmp, path)
