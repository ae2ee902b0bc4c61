"""Tool frames: where the sponge is and how it is turned for a contact point, normal and yaw."""

from __future__ import annotations

import numpy as np


def half_turn_yaw(yaw):
    """The yaw in [-pi/2, pi/2) that lays the sponge down the same way: it is symmetric under a half turn."""
    return (yaw + np.pi / 2) % np.pi - np.pi / 2


def tool_rotation(normal, yaw: float) -> np.ndarray:
    """(3, 3) rotation whose columns are the tool axes in the dish frame.

    The tool's z axis is the contact normal (pointing away from the surface, toward the sponge). Its
    x axis (the sponge's long side) is the dish's x axis carried onto the tangent plane by the
    shortest rotation from +Z to the normal, then turned by ``yaw`` radians about the normal. The
    convention is smooth everywhere except for normals pointing straight down, which a camera
    above the dish never sees.
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        base = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / s
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        base = np.eye(3) + s * kx + (1 - c) * kx @ kx
    cy, sy = np.cos(yaw), np.sin(yaw)
    spin = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return base @ spin

