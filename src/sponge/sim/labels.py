"""Ground-truth contact maps: which cloud points the deformed sponge touches.

The rule works on the deformed sponge's surface, not on its nodes, so it does not depend on the
mesh resolution: a cloud point is in contact when

1. its distance to the deformed sponge surface (the triangulated outer faces of the node grid) is at
   most ``radius + tolerance`` (MuJoCo's flex surface lies ``radius`` outside the node surface; the
   default tolerance of 1 mm absorbs the point cloud's own discretisation of curved surfaces), and
2. the nearest surface triangle has at least one node that carries contact force (so points near a
   part of the sponge that is not touching anything, e.g. the side faces hovering over a wall, are
   not labelled).

The paper's rule (nodes with more than 0.5 N, then points within tau of them) labels almost nothing
at 5 N over ~100 contact nodes and leaves gaps between nodes 1 cm apart; it is not used.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class LabelRule:
    """Parameters of the contact rule (see the module docstring).

    Attributes:
        tolerance: Extra distance beyond the flex radius (m).
        min_node_force: A node carries contact force when its normal contact force exceeds this (N).
    """

    tolerance: float = 0.001
    min_node_force: float = 1e-6

    def to_dict(self) -> dict:
        return dict(dataclasses.asdict(self), rule="surface-distance")


def point_triangle_distance(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point to its nearest triangle.

    Args:
        points: (p, 3) float.
        triangles: (t, 3, 3) float corner positions.

    Returns:
        distance: (p,) float.
        nearest: (p,) int index of the nearest triangle.
    """
    # Ericson's closest-point-on-triangle, vectorised over all (point, triangle) pairs.
    p = points[:, None, :]
    a, b, c = (triangles[None, :, i, :] for i in range(3))
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.sum(ab * ap, -1), np.sum(ac * ap, -1)
    bp = p - b
    d3, d4 = np.sum(ab * bp, -1), np.sum(ac * bp, -1)
    cp = p - c
    d5, d6 = np.sum(ab * cp, -1), np.sum(ac * cp, -1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        closest = a + ab * v[..., None] + ac * w[..., None]  # interior
        # Edge and vertex regions, from the least to the most specific.
        t_bc = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
        on_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        closest = np.where(on_bc[..., None], b + (c - b) * t_bc[..., None], closest)
        t_ac = np.clip(d2 / (d2 - d6), 0, 1)
        on_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        closest = np.where(on_ac[..., None], a + ac * t_ac[..., None], closest)
        t_ab = np.clip(d1 / (d1 - d3), 0, 1)
        on_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        closest = np.where(on_ab[..., None], a + ab * t_ab[..., None], closest)
    closest = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, closest)
    closest = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, closest)
    closest = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, closest)
    dist = np.linalg.norm(p - closest, axis=-1)
    nearest = np.argmin(dist, axis=1)
    return dist[np.arange(len(points)), nearest], nearest


def contact_map(
    points: np.ndarray,
    node_positions: np.ndarray,
    node_forces: np.ndarray,
    triangles: np.ndarray,
    radius: float,
    rule: LabelRule = LabelRule(),
) -> np.ndarray:
    """Boolean contact map over ``points``.

    Args:
        points: (p, 3) float target points, in the same frame as the nodes.
        node_positions: (n, 3) float deformed sponge nodes.
        node_forces: (n, 3) float contact force on each node (N).
        triangles: (t, 3) int boundary triangles of the node grid.
        radius: Flex collision radius (m).
        rule: Label parameters.

    Returns:
        (p,) bool.
    """
    labels = np.zeros(len(points), dtype=bool)
    loaded_node = np.linalg.norm(node_forces, axis=1) > rule.min_node_force
    if not loaded_node.any():
        return labels
    reach = radius + rule.tolerance
    lo = node_positions.min(axis=0) - reach
    hi = node_positions.max(axis=0) + reach
    near = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
    if len(near) == 0:
        return labels
    distance, nearest = point_triangle_distance(points[near], node_positions[triangles])
    loaded_triangle = loaded_node[triangles].any(axis=1)
    labels[near] = (distance <= reach) & loaded_triangle[nearest]
    return labels
