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


def tool_rotations(normals, yaws) -> np.ndarray:
    """(K, 3, 3) ``tool_rotation`` of each of K normals and yaws at once (the same numbers)."""
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    yaws = np.broadcast_to(np.asarray(yaws, dtype=float), len(n))
    axis = np.stack([-n[:, 1], n[:, 0], np.zeros(len(n))], axis=1)  # +Z x n
    s, c = np.linalg.norm(axis, axis=1), n[:, 2]
    k = axis / np.where(s < 1e-12, 1.0, s)[:, None]
    kx = np.zeros((len(n), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx[:, 1, 0], kx[:, 2, 0], kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    base = np.eye(3) + s[:, None, None] * kx + (1 - c)[:, None, None] * (kx @ kx)
    straight = s < 1e-12  # the normal is +Z or -Z: no shortest rotation to carry x along
    base[straight] = np.where((c[straight] > 0)[:, None, None], np.eye(3), np.diag([1.0, -1.0, -1.0]))
    cy, sy = np.cos(yaws), np.sin(yaws)
    spin = np.zeros((len(n), 3, 3))
    spin[:, 0, 0], spin[:, 0, 1], spin[:, 1, 0], spin[:, 1, 1], spin[:, 2, 2] = cy, -sy, sy, cy, 1.0
    return base @ spin


def in_frames(vectors: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """(N, B, 3) each of N vectors in each of B frames: ``vectors @ rotations[b]`` for every b.

    Nine broadcast products rather than a matrix product: numpy's BLAS would spread a product this
    size over threads that then spin beside PyTorch's and slowed planning by 1.4x (measured).
    """
    vectors = np.asarray(vectors)
    out = vectors[:, None, 0:1] * rotations[None, :, 0]
    out += vectors[:, None, 1:2] * rotations[None, :, 1]
    out += vectors[:, None, 2:3] * rotations[None, :, 2]
    return out


def in_frame_of_each(vectors: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """(P, 3) each vector in its own frame, ``vectors[p] @ rotations[p]``, as ``in_frames`` does it
    (the same products, added in the same order: the same numbers)."""
    out = vectors[:, 0:1] * rotations[:, 0]
    out += vectors[:, 1:2] * rotations[:, 1]
    out += vectors[:, 2:3] * rotations[:, 2]
    return out
