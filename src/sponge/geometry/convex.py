"""Convex parts of a dish for collision.

MuJoCo collides a mesh geom as its convex hull, so a concave dish must be split into convex parts.

- Swept (procedural) dishes carry their exact parts (see ``dishes.py``).
- Mesh files get one thin prism per triangle by default: the triangle itself and a copy moved
  into the material. The prisms' outer faces *are* the mesh, so the physics touches exactly the
  surface the camera sees. CoACD's hulls, the alternative, stood 1.1 mm (median) and up to 2.4 mm
  proud of the YCB bowl's visible surface at threshold 0.02, as much as the label tolerance.
- ``method="coacd"`` runs CoACD instead; its parts are cached on disk by mesh hash and settings.

Caches live under ``$SPONGE_CACHE`` or the user's cache folder, never next to the mesh.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import trimesh

from sponge.exceptions import InputError
from sponge.geometry.dishes import Dish

COACD_THRESHOLD = 0.02  # concavity tolerance, relative to the mesh size
PRISM_DEPTH = 0.003  # how far each prism reaches into the material (m)
MAX_PRISM_FACES = 3000  # finer meshes are decimated for collision (Open3D quadric decimation)


def cache_dir() -> Path:
    """Folder for cached data: $SPONGE_CACHE, else $XDG_CACHE_HOME/sponge, else ~/.cache/sponge."""
    root = os.environ.get("SPONGE_CACHE")
    if root:
        return Path(root)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "sponge"


def convex_parts(dish: Dish, method: str = "prisms") -> list[np.ndarray]:
    """Convex parts of ``dish`` as a list of (k, 3) float vertex arrays.

    Args:
        dish: The dish. Its own exact parts are used when it has them.
        method: "prisms" (default) or "coacd", for dishes without exact parts.
    """
    if dish.convex_parts is not None:
        return list(dish.convex_parts)
    if method == "prisms":
        return prism_parts(dish.mesh)
    if method == "coacd":
        return coacd_parts(dish)
    raise InputError(f"unknown convex decomposition {method!r}; use 'prisms' or 'coacd'")


def prism_parts(mesh: trimesh.Trimesh, depth: float = PRISM_DEPTH) -> list[np.ndarray]:
    """One prism per triangle, reaching ``depth`` into the material.

    Into the material is against the outward normal for watertight meshes; open meshes have no
    inside, so their triangles reach away from a viewpoint high above the dish, where the sponge
    comes from. Triangles that face that viewpoint (the ones the sponge presses) always reach the full
    depth, even through a wall thinner than that (real dish meshes can be 1 mm thin, too little to
    stop a node), poking out of the far side where the sponge does not go. The others reach at most
    45% of the way to the surface behind them, so they never poke into the dish's inside.
    """
    import open3d as o3d

    if len(mesh.faces) > MAX_PRISM_FACES:
        legacy = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                           o3d.utility.Vector3iVector(mesh.faces))
        legacy = legacy.simplify_quadric_decimation(MAX_PRISM_FACES)
        mesh = trimesh.Trimesh(np.asarray(legacy.vertices), np.asarray(legacy.triangles), process=True)
    normals = mesh.face_normals.copy()
    centroids = mesh.triangles_center
    above = mesh.bounds.mean(axis=0) + [0.0, 0.0, 10.0 * max(mesh.extents)]
    faces_up = np.sum(normals * (above - centroids), axis=1) > 0
    if mesh.is_watertight:
        if mesh.volume < 0:
            normals, faces_up = -normals, ~faces_up
    else:
        normals[~faces_up] *= -1.0
        faces_up[:] = True
    inward = -normals
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    origins = centroids + inward * 1e-6
    hits = scene.cast_rays(o3d.core.Tensor(np.hstack([origins, inward]).astype(np.float32)))
    behind = hits["t_hit"].numpy()
    reach = np.where(faces_up, depth, np.minimum(depth, np.where(np.isfinite(behind), 0.45 * behind, depth)))
    reach = np.maximum(reach, 2e-4)
    triangles = mesh.triangles
    parts = np.concatenate([triangles, triangles + (inward * reach[:, None])[:, None, :]], axis=1)
    keep = mesh.area_faces > 1e-9
    return list(parts[keep])


def coacd_parts(dish: Dish, threshold: float = COACD_THRESHOLD, seed: int = 0) -> list[np.ndarray]:
    """CoACD's approximate convex decomposition, cached on disk."""
    path = cache_dir() / "convex" / f"{dish.mesh_hash[:24]}_coacd_t{threshold:g}_s{seed}.json"
    if path.is_file():
        try:
            return [np.asarray(p, dtype=float) for p in json.loads(path.read_text())["parts"]]
        except (ValueError, KeyError):
            pass  # a corrupt cache entry is recomputed
    import coacd

    coacd.set_log_level("error")
    mesh = coacd.Mesh(np.asarray(dish.mesh.vertices), np.asarray(dish.mesh.faces))
    result = coacd.run_coacd(mesh, threshold=threshold, seed=seed)
    parts = [np.asarray(vertices, dtype=float) for vertices, _ in result]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps({"mesh_hash": dish.mesh_hash, "parts": [p.tolist() for p in parts]}))
    tmp.replace(path)  # atomic: concurrent workers never read half a file
    return parts
