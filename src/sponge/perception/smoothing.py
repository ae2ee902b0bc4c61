"""Moving-least-squares smoothing of a scanned surface: each point onto a quadric fitted to its neighbours.

A depth sensor's points scatter along its rays, and a 2 mm voxel grid's averages sit off a curved
surface; normals fitted to such points are rough, and the contact models learned from exact
surfaces. Projecting onto the neighbours' *plane* removes the noise but flattens a rim's lip; a
quadric (height over the neighbours' tangent plane, to second order) keeps the curvature. Measured on
scans of the built-in bowl (NOTES.md, 2026-12-24): the executed coverage rose at every noise level.
In sparse clouds (a 4096-point bowl: the 30 nearest reach ~9 mm) the quadrics smooth over the rim and
cost coverage, so ``smoothed_if_dense`` leaves those alone.
"""

from __future__ import annotations

import numpy as np

SMOOTHING_NEIGHBOURS = 30
# Median distance to the 30th neighbour: ~3.3 mm in the camera's views, ~5-6 mm in a scan's 2 mm grid
# (both gained from the smoothing), ~9 mm in a 4096-point file of the bowl (lost).
SMOOTHING_MAX_REACH = 0.007  # m
_CHUNK = 20000  # points per batch: the (chunk, k, 6) design matrices stay under ~30 MB


def project_onto_local_quadrics(points: np.ndarray, neighbours: int = SMOOTHING_NEIGHBOURS) -> np.ndarray:
    """(N, 3) points, each moved along its neighbourhood's normal onto the quadric fitted to its ``neighbours`` nearest.

    The quadric is the least-squares height w = a u^2 + b uv + c v^2 + d u + e v + f over the tangent
    plane of the neighbourhood (its two largest principal axes u, v; the smallest is the normal w).
    Clouds smaller than ``neighbours + 1`` points are returned unchanged.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    if neighbours < 6 or len(points) <= neighbours:
        return points.copy()
    return _projected(points, cKDTree(points).query(points, neighbours)[1])


def smoothed_if_dense(points: np.ndarray, neighbours: int = SMOOTHING_NEIGHBOURS,
                      max_reach: float = SMOOTHING_MAX_REACH) -> tuple[np.ndarray, str]:
    """``project_onto_local_quadrics`` where the median point's ``neighbours`` nearest lie within
    ``max_reach``; else the points unchanged. Also says which, in words for a plan's record."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    if neighbours < 6 or len(points) <= neighbours:
        return points.copy(), "none"
    distances, nearest = cKDTree(points).query(points, neighbours + 1)  # itself and its neighbours
    reach = float(np.median(distances[:, -1]))
    if reach > max_reach:
        return points.copy(), f"none (too sparse: the {neighbours} nearest reach {reach * 1000:.1f} mm)"
    return _projected(points, nearest[:, :neighbours]), f"local quadrics of {neighbours} neighbours"


def _projected(points: np.ndarray, nearest: np.ndarray) -> np.ndarray:
    """``points`` onto the quadrics of their ``nearest`` (N, k) indices, a chunk at a time."""
    smoothed = np.empty_like(points)
    for start in range(0, len(points), _CHUNK):
        rows = slice(start, start + _CHUNK)
        smoothed[rows] = _project(points[rows], points[nearest[rows]])
    return smoothed


def _project(points: np.ndarray, neighbourhoods: np.ndarray) -> np.ndarray:
    centre = neighbourhoods.mean(axis=1)
    offsets = neighbourhoods - centre[:, None]
    _, axes = np.linalg.eigh(np.einsum("nki,nkj->nij", offsets, offsets))  # ascending: normal first
    # Unitless coordinates (the neighbourhood's RMS radius is 1) keep the 6 x 6 normal equations well conditioned.
    scale = np.sqrt(np.mean(np.sum(offsets ** 2, axis=2), axis=1)) + 1e-12
    local = np.einsum("nki,nij->nkj", offsets, axes) / scale[:, None, None]  # columns: w, v, u
    w, v, u = local[..., 0], local[..., 1], local[..., 2]
    design = np.stack([u * u, u * v, v * v, u, v, np.ones_like(u)], axis=2)
    normal_matrix = np.einsum("nki,nkj->nij", design, design) + 1e-9 * np.eye(6)
    coefficients = np.linalg.solve(normal_matrix, np.einsum("nki,nk->ni", design, w)[..., None])[..., 0]
    own = np.einsum("ni,nij->nj", points - centre, axes) / scale[:, None]
    pw, pv, pu = own[:, 0], own[:, 1], own[:, 2]
    own_terms = np.stack([pu * pu, pu * pv, pv * pv, pu, pv, np.ones_like(pu)], axis=1)
    height = np.einsum("ni,ni->n", coefficients, own_terms)
    return points + ((height - pw) * scale)[:, None] * axes[:, :, 0]
