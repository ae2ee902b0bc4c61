import numpy as np
import pytest
import trimesh

from sponge.exceptions import InputError
from sponge.geometry.convex import convex_parts
from sponge.geometry.dishes import (FAMILIES, SAMPLED_FAMILIES, dish_from_source, make_dish, place_dish, sample_dish,
                                   sample_stretch, stretch_dish)


@pytest.mark.parametrize("family", FAMILIES)
def test_family_is_a_closed_shell_with_real_thickness(family):
    dish = make_dish(family)
    mesh = dish.mesh
    assert mesh.is_watertight
    assert mesh.volume > 0
    assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-9)  # stands on z = 0
    # Thickness: the inner floor centre lies `thickness` above the outer bottom.
    thickness = dish.source["params"]["thickness"]
    down = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
    hits, _, _ = down.intersects_location([[0, 0, 1.0]], [[0, 0, -1.0]])
    assert np.sort(hits[:, 2])[::-1][:2] == pytest.approx([thickness, 0.0], abs=1e-6)


@pytest.mark.parametrize("family", SAMPLED_FAMILIES)
def test_sampler_is_seeded(family):
    a, b, c = sample_dish(family, 3), sample_dish(family, 3), sample_dish(family, 4)
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
    assert a.source == b.source and a.source["seed"] == 3
    assert not np.array_equal(a.mesh.vertices, c.mesh.vertices) or a.mesh.vertices.shape != c.mesh.vertices.shape
    for seed in range(6):
        dish = sample_dish(family, seed)
        assert dish.mesh.is_watertight and dish.mesh.volume > 0
        assert 0.1 < max(dish.mesh.extents[:2]) < 0.5


def test_deep_bowls_are_bowls_beyond_the_bowl_family_s_ranges():
    # The YCB bowl's kind: a floor over half the rim's radius, depth over half of it, a near-conical
    # wall (the bowl family draws floors of 0.2-0.5 rims and wall exponents of 1.4-3).
    for seed in range(5):
        dish = sample_dish("deep_bowl", seed)
        p = dish.source["params"]
        assert dish.source["family"] == "bowl" and p["bottom_radius"] >= 0.5 * p["rim_radius"]
        assert p["depth"] >= 0.55 * p["rim_radius"] and 1.0 <= p["wall_exponent"] <= 1.8
        assert np.array_equal(dish_from_source(dish.source).mesh.vertices, dish.mesh.vertices)


def test_rebuild_from_source():
    dish = sample_dish("pan", 7)
    again = dish_from_source(dish.source)
    assert np.array_equal(dish.mesh.vertices, again.mesh.vertices)


@pytest.mark.parametrize("family", FAMILIES)
def test_exact_convex_parts_tile_the_shell(family):
    dish = make_dish(family)
    parts = convex_parts(dish)
    hulls = [trimesh.convex.convex_hull(p) for p in parts]
    # Volumes add up to the shell's volume: no gaps, no overlaps (up to face planarity).
    assert sum(h.volume for h in hulls) == pytest.approx(dish.mesh.volume, rel=0.02)
    # Every inner-surface point seen from above lies on the boundary of some part.
    rng = np.random.default_rng(0)
    samples = dish.mesh.sample(300, seed=rng)
    distance = np.min([np.abs(trimesh.proximity.signed_distance(h, samples)) for h in hulls], axis=0)
    assert distance.max() < 2e-4


def test_a_stretched_dish_scales_about_its_axis_and_bottom_and_keeps_exact_parts():
    dish = make_dish("bowl")
    stretched = stretch_dish(dish, [1.2, 0.9, 1.5])
    assert stretched.mesh.extents == pytest.approx(dish.mesh.extents * [1.2, 0.9, 1.5])
    assert stretched.mesh.bounds[0][2] == pytest.approx(dish.mesh.bounds[0][2])  # still stands on the table
    assert stretched.mesh.centroid[:2] == pytest.approx(dish.mesh.centroid[:2], abs=1e-9)
    hulls = [trimesh.convex.convex_hull(p) for p in convex_parts(stretched)]
    assert sum(h.volume for h in hulls) == pytest.approx(stretched.mesh.volume, rel=0.02)
    assert stretched.mesh.volume == pytest.approx(dish.mesh.volume * 1.2 * 0.9 * 1.5, rel=1e-6)
    again = dish_from_source(place_dish(stretched, 30, [0.1, 0, 0]).source)
    assert np.allclose(again.mesh.vertices, place_dish(stretched, 30, [0.1, 0, 0]).mesh.vertices)
    assert sample_stretch(3) == sample_stretch(3) != sample_stretch(4)
    with pytest.raises(InputError, match="three positive"):
        stretch_dish(dish, [1, 0, 1])


def test_bad_parameters_are_refused():
    with pytest.raises(InputError, match="bottom_radius"):
        make_dish("bowl", bottom_radius=0.1, rim_radius=0.05)
    with pytest.raises(InputError, match="positive"):
        make_dish("plate", radius=float("nan"))
    with pytest.raises(InputError, match="unknown dish family"):
        make_dish("teapot")
