import numpy as np
import pytest
import trimesh

from sponge.sim.labels import LabelRule, contact_map, point_triangle_distance
from sponge.sim.sponge_body import SpongeSpec


def test_point_triangle_distance_matches_trimesh():
    rng = np.random.default_rng(1)
    triangles = rng.normal(size=(40, 3, 3))
    points = rng.normal(size=(200, 3)) * 2
    distance, nearest = point_triangle_distance(points, triangles)
    mesh = trimesh.Trimesh(triangles.reshape(-1, 3), np.arange(120).reshape(40, 3), process=False)
    _, expected, _ = trimesh.proximity.closest_point(mesh, points)
    assert distance == pytest.approx(expected, abs=1e-9)
    assert np.all(nearest < 40)


def test_boundary_triangles_close_the_grid():
    spec = SpongeSpec(count=(5, 4, 3))
    nodes = spec.rest_nodes()
    mesh = trimesh.Trimesh(nodes, spec.boundary_triangles(), process=True)
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(np.prod(spec.size), rel=1e-9)  # outward facing, positive


def test_contact_map_needs_proximity_and_load():
    spec = SpongeSpec(count=(5, 4, 3))
    nodes = spec.rest_nodes()
    nodes[:, 2] += spec.size[2] + spec.radius  # bottom face at z = radius above the plane z = 0
    g = np.linspace(-0.07, 0.07, 71)
    x, y = np.meshgrid(g, g)
    points = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    forces = np.zeros_like(nodes)
    tri = spec.boundary_triangles()
    assert not contact_map(points, nodes, forces, tri, spec.radius).any()  # nothing loaded
    forces[spec.bottom_nodes(), 2] = 0.1
    labels = contact_map(points, nodes, forces, tri, spec.radius)
    inside = (np.abs(points[:, 0]) <= spec.size[0] / 2) & (np.abs(points[:, 1]) <= spec.size[1] / 2)
    assert labels[inside].all()
    assert not labels[(np.abs(points[:, 0]) > spec.size[0] / 2 + 0.002)].any()
    # Lifted out of reach: no contact.
    lifted = nodes + [0, 0, LabelRule().tolerance + 0.001]
    assert not contact_map(points, lifted, forces, tri, spec.radius).any()
