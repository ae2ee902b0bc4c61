import os
from pathlib import Path

import numpy as np
import pytest

from sponge.geometry.dishes import make_dish
from sponge.perception.camera import capture

# The real YCB dishes live beside the project (../shared/objects), or where $SPONGE_OBJECTS says.
SHARED_OBJECTS = Path(os.environ.get("SPONGE_OBJECTS", Path(__file__).resolve().parents[1].parent / "shared" / "objects"))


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


def random_upward_normal(rng) -> np.ndarray:
    """A random unit normal that a camera above could see (positive z, not grazing)."""
    normal = rng.normal(size=3)
    normal[2] = abs(normal[2]) + 0.2
    return normal / np.linalg.norm(normal)
