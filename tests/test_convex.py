import numpy as np
import pytest
import trimesh
from conftest import ycb

from sponge.geometry import convex
from sponge.geometry.dishes import Dish
from sponge.geometry.mesh_io import load_dish
from sponge.perception.camera import capture


def _protrusion(parts, points):
    """How deep each point lies inside the union of the parts' hulls (m, 0 on the surface)."""
    hulls = [trimesh.convex.convex_hull(p) for p in parts]
    return np.max([trimesh.proximity.signed_distance(h, points) for h in hulls], axis=0)


def test_prisms_follow_the_visible_surface_of_a_real_bowl():
    dish = load_dish(ycb("bowl"), up_axis="y")
    parts = convex.convex_parts(dish)
    assert len(parts) == len(dish.mesh.faces)
    cloud = capture(dish, n_points=400)
    depth = _protrusion(parts, cloud.points)
    assert np.percentile(depth, 95) < 1e-4  # the physics touches the surface the camera sees
    reach = np.linalg.norm(np.array(parts)[:, 3] - np.array(parts)[:, 0], axis=1)
    assert reach.max() <= convex.PRISM_DEPTH + 1e-9 and reach.min() > 0


def test_prisms_of_an_open_mesh_reach_away_from_above():
    # A single-sided square sheet: no inside, so the prisms must hang below it.
    sheet = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], [[0, 2, 1], [0, 3, 2]])
    parts = convex.prism_parts(sheet)
    assert len(parts) == 2
    for part in parts:
        assert np.allclose(part[:3, 2], 0.0) and np.allclose(part[3:, 2], -convex.PRISM_DEPTH)


def test_coacd_parts_are_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("SPONGE_CACHE", str(tmp_path))
    # A U-shaped channel: concave, small, decomposes in about a second.
    boxes = [trimesh.creation.box([0.1, 0.02, 0.01], trimesh.transformations.translation_matrix(t))
             for t in ([0, 0, 0], [0, 0.04, 0], [0, -0.04, 0])]
    base = trimesh.creation.box([0.1, 0.1, 0.01], trimesh.transformations.translation_matrix([0, 0, -0.01]))
    mesh = trimesh.util.concatenate([*boxes[1:], base])
    dish = Dish("channel", mesh, None, {"path": "channel"})
    first = convex.convex_parts(dish, method="coacd")
    assert len(list((tmp_path / "convex").glob("*.json"))) == 1

    def boom(*args, **kwargs):
        raise AssertionError("CoACD ran again instead of using the cache")

    import coacd

    monkeypatch.setattr(coacd, "run_coacd", boom)
    second = convex.convex_parts(dish, method="coacd")
    assert len(first) == len(second) and all(np.allclose(a, b) for a, b in zip(first, second))


def test_unknown_method_is_refused():
    dish = Dish("sheet", trimesh.creation.box([0.1, 0.1, 0.01]), None, {})
    with pytest.raises(Exception, match="unknown convex decomposition"):
        convex.convex_parts(dish, method="vhacd")
