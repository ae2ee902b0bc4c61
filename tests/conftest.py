import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from sponge.geometry.dishes import Dish, make_dish
from sponge.perception.camera import PointCloud, capture

SHARED_OBJECTS = Path(__file__).resolve().parents[1].parent / "shared" / "objects"


@pytest.fixture(autouse=True, scope="session")
def _cache_in_tmp(tmp_path_factory):
    # Never write into the user's real cache from tests unless asked to.
    if "SPONGE_CACHE" not in os.environ:
        os.environ["SPONGE_CACHE"] = str(tmp_path_factory.mktemp("sponge-cache"))


def ycb(name: str) -> Path:
    path = SHARED_OBJECTS / f"{name}_ycb.obj"
    if not path.is_file():
        pytest.skip(f"{path} is not available")
    return path


@pytest.fixture(scope="session")
def bowl():
    return make_dish("bowl")


@pytest.fixture(scope="session")
def bowl_cloud(bowl):
    return capture(bowl)


def slab(thickness: float = 0.01, size: float = 0.3) -> Dish:
    """A flat square plate with its top at z = thickness (one convex part: the box itself)."""
    mesh = trimesh.creation.box(extents=[size, size, thickness])
    mesh.apply_translation([0, 0, thickness / 2])
    return Dish("slab", mesh, (np.asarray(mesh.vertices),), {"family": "slab", "thickness": thickness})


def grid_cloud(z: float, step: float = 0.002, half: float = 0.08) -> PointCloud:
    """A dense regular grid of points on the plane at height z, normals +Z."""
    g = np.arange(-half, half + 1e-9, step)
    x, y = np.meshgrid(g, g)
    points = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])
    normals = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    return PointCloud(points, normals, np.array([0.0, 0.0, 1.0]), step * step)
