"""Convex parts of a dish for collision: exact ones for swept dishes, CoACD (cached) otherwise.

MuJoCo collides a mesh geom as its convex hull, so a concave dish must be split into convex parts.
CoACD takes seconds to minutes per mesh, so its parts are cached on disk keyed by the mesh hash and
the decomposition settings, under the user's cache folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sponge.geometry.dishes import Dish

COACD_THRESHOLD = 0.02  # concavity tolerance, relative to the mesh size


def cache_dir() -> Path:
    """Folder for cached data: $SPONGE_CACHE, else $XDG_CACHE_HOME/sponge, else ~/.cache/sponge."""
    root = os.environ.get("SPONGE_CACHE")
    if root:
        return Path(root)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "sponge"


def convex_parts(dish: Dish, threshold: float = COACD_THRESHOLD, seed: int = 0) -> list[np.ndarray]:
    """Convex parts of ``dish`` as a list of (k, 3) float vertex arrays."""
    if dish.convex_parts is not None:
        return list(dish.convex_parts)
    path = cache_dir() / "convex" / f"{dish.mesh_hash[:24]}_t{threshold:g}_s{seed}.json"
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
