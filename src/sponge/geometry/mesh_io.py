"""Loading dishes from mesh files (OBJ, STL, PLY, ...), with the checks a user needs."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import trimesh

from sponge.exceptions import InputError
from sponge.geometry.dishes import Dish

# Rotations that take the named axis to +Z (right-handed, so nothing is mirrored).
_UP_TO_Z = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # +90 deg about x
    "x": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),  # -90 deg about y
}
MAX_DISH_SIZE_M = 1.0
MIN_DISH_SIZE_M = 0.01


def up_axis_rotation(up_axis: str) -> np.ndarray:
    """(3, 3) rotation that maps the mesh's up axis onto +Z."""
    if up_axis not in _UP_TO_Z:
        raise InputError(f"--up-axis must be one of x, y, z, got {up_axis!r}")
    return _UP_TO_Z[up_axis]


def load_dish(path: str | Path, up_axis: str = "z") -> Dish:
    """Load a dish mesh and turn it Z-up, keeping its coordinates otherwise (no recentring).

    Non-watertight meshes are accepted (real scans rarely are). Raises ``InputError`` for
    unreadable, empty or degenerate meshes and for meshes that look like millimetres.
    """
    path = Path(path)
    rotation = up_axis_rotation(up_axis)
    if not path.is_file():
        raise InputError(f"mesh file {str(path)!r} does not exist; give a path to an OBJ, STL or PLY file")
    try:
        loaded = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for bad files
        raise InputError(f"could not read mesh {str(path)!r}: {exc}".splitlines()[0]) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise InputError(f"mesh {str(path)!r} has no triangles; export it as a surface mesh")
    mesh = trimesh.Trimesh(loaded.vertices @ rotation.T, loaded.faces, process=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) < 4 or not np.all(np.isfinite(mesh.vertices)):
        raise InputError(f"mesh {str(path)!r} is degenerate (fewer than 4 valid triangles or NaN vertices)")
    size = float(np.max(mesh.extents))
    if size > MAX_DISH_SIZE_M:
        raise InputError(
            f"mesh {str(path)!r} is {size:.1f} units across: dishes are under {MAX_DISH_SIZE_M:g} m, so it is "
            "probably in millimetres; scale it by 0.001 and save it in metres"
        )
    if size < MIN_DISH_SIZE_M:
        raise InputError(f"mesh {str(path)!r} is only {size * 1000:.1f} mm across; is it in metres?")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    source = {"path": str(path.resolve()), "sha256": digest, "up_axis": up_axis}
    return Dish(name=path.stem, mesh=mesh, convex_parts=None, source=source)


MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")


def is_mesh_path(name: str) -> bool:
    """Whether a dish name is meant as a mesh file (a mesh suffix, or a file that exists)."""
    return Path(name).suffix.lower() in MESH_SUFFIXES or Path(name).exists()


def write_obj(mesh: trimesh.Trimesh, path: str | Path) -> Path:
    """Write ``mesh`` as an OBJ file, left untouched where it already holds that mesh (so datasets of it resume)."""
    path = Path(path)
    text = trimesh.exchange.obj.export_obj(mesh, include_normals=False, include_texture=False)
    if not path.is_file() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return path


def resolve_dish(name_or_path: str, up_axis: str = "z") -> Dish:
    """A built-in dish by family name ("bowl", "plate", "pan", "square"), or a mesh file by path."""
    from sponge.geometry.dishes import FAMILIES, make_dish

    if name_or_path in FAMILIES:
        return make_dish(name_or_path)
    if is_mesh_path(name_or_path):
        return load_dish(name_or_path, up_axis=up_axis)
    raise InputError(
        f"unknown dish {name_or_path!r}: use one of {', '.join(FAMILIES)} or the path of an OBJ, STL or PLY mesh"
    )
