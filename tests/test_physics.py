"""Physical validation of the press simulator (each test can fail if the physics is wrong)."""

import numpy as np
import open3d as o3d
import pytest

from conftest import grid_cloud, slab
from sponge.geometry.dishes import make_dish
from sponge.perception.camera import capture
from sponge.sim.press import PressSpec, press
from sponge.sim.scene import PressScene, SimSpec
from sponge.sim.sponge_body import SpongeSpec

pytestmark = pytest.mark.slow
RIGID_YOUNG = 1e7  # the stiffest sponge MuJoCo keeps stable here (1e8 and 2e9 never settle)


def compression_stiffness(spec: SpongeSpec) -> float:
    """Slope of net force against the sponge's compression, whole top face held, on a flat slab."""
    dish = slab()
    cloud = grid_cloud(0.01, step=0.01)
    scene = PressScene(dish, spec)
    samples = []
    for force in (0.5, 1.0, 2.0, 3.0):
        result = press(scene, cloud, cloud.nearest([0, 0, 0.01]), 0.0, PressSpec(force=force, force_tolerance=0.05))
        assert result.converged, result.failure
        top = result.tool_position[2]
        bottom = result.node_positions[spec.bottom_nodes(), 2].mean()
        samples.append((result.net_force, spec.size[2] - (top - bottom)))
    samples = np.array(samples)
    return float(np.polyfit(samples[:, 1], samples[:, 0], 1)[0])


def test_flat_compression_matches_e_a_over_h():
    spec = SpongeSpec(holder="face", poisson=0.0, young=1e4)
    expected = spec.young * spec.size[0] * spec.size[1] / spec.size[2]
    assert compression_stiffness(spec) == pytest.approx(expected, rel=0.15)


def test_confined_compression_matches_a_bonded_block_estimate():
    # Held top face and gripping bottom face keep the block from bulging. For a bonded block of shape
    # factor S = A / (perimeter * h), Gent & Lindley: 1/Ec = 1/(E (1 + 2 S^2)) + 1/K_confined with
    # K_confined = E (1 - nu) / ((1 + nu)(1 - 2 nu)). With S = 1.28 and nu = 0.45: Ec = 2.0 E.
    spec = SpongeSpec(holder="face", poisson=0.45, young=1e4)
    length, width, height = spec.size
    shape = length * width / (2 * (length + width) * height)
    nu = spec.poisson
    confined = (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    factor = 1 / (1 / (1 + 2 * shape**2) + 1 / confined)
    expected = factor * spec.young * length * width / height
    assert compression_stiffness(spec) == pytest.approx(expected, rel=0.15)


def _radius(cloud):
    return np.hypot(cloud.points[:, 0], cloud.points[:, 1])


@pytest.mark.parametrize("where,radius,ratio", [("crease", 0.038, 3.0), ("wall", 0.062, 2.0)])
def test_soft_sponge_conforms_more_than_a_rigid_one(bowl, bowl_cloud, where, radius, ratio):
    index = int(np.argmin(np.abs(_radius(bowl_cloud) - radius)))
    areas = {}
    for young in (SpongeSpec().young, RIGID_YOUNG):
        result = press(PressScene(bowl, SpongeSpec(young=young)), bowl_cloud, index, 0.0)
        assert result.converged, result.failure
        areas[young] = result.contact_area(bowl_cloud)
    assert areas[SpongeSpec().young] >= ratio * areas[RIGID_YOUNG]


def test_face_holder_labels_its_footprint_at_two_resolutions():
    dish = slab()
    cloud = grid_cloud(0.01, step=0.002)
    centre = cloud.nearest([0, 0, 0.01])
    areas = []
    for count in [(12, 9, 3), (16, 12, 4)]:
        spec = SpongeSpec(holder="face", count=count)
        result = press(PressScene(dish, spec), cloud, centre, 0.0)
        assert result.converged, result.failure
        footprint = (np.abs(cloud.points[:, 0]) <= spec.size[0] / 2) & (np.abs(cloud.points[:, 1]) <= spec.size[1] / 2)
        assert result.contact[footprint].mean() >= 0.9
        areas.append(result.contact_area(cloud))
    assert areas[1] == pytest.approx(areas[0], rel=0.05)


def test_node_forces_add_up_to_the_net_force(bowl, bowl_cloud):
    scene = PressScene(bowl)
    rng = np.random.default_rng(5)
    checked = 0
    for index in rng.integers(0, len(bowl_cloud), 4):
        result = press(scene, bowl_cloud, int(index), float(rng.uniform(-1.5, 1.5)))
        if not result.converged:
            continue
        # The rail measures force along the press direction, the tool's z axis.
        along_press = result.node_forces.sum(axis=0) @ result.tool_rotation[:, 2]
        assert along_press == pytest.approx(result.net_force, rel=0.02)
        assert result.net_force == pytest.approx(5.0, rel=0.1)
        checked += 1
    assert checked >= 3


def test_no_tunnelling_through_a_3mm_wall_at_15_newtons():
    thin = slab(thickness=0.003)
    cloud = grid_cloud(0.003, step=0.01)
    result = press(PressScene(thin), cloud, cloud.nearest([0, 0, 0.003]), 0.3, PressSpec(force=15.0))
    assert result.converged, result.failure
    assert result.node_positions[:, 2].min() > 0.003 - 0.001  # nothing sank into or through the plate

    bowl = make_dish("bowl", thickness=0.003)
    cloud = capture(bowl)
    index = int(np.argmin(np.abs(_radius(cloud) - 0.06)))
    result = press(PressScene(bowl), cloud, index, 0.0, PressSpec(force=15.0))
    assert result.converged, result.failure
    # A node that went through the wall would have the wall above it: an upward ray would cross it.
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(bowl.mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(bowl.mesh.faces.astype(np.uint32)))
    rays = np.hstack([result.node_positions, np.tile([0, 0, 1.0], (len(result.node_positions), 1))])
    crossings = scene.count_intersections(o3d.core.Tensor(rays.astype(np.float32))).numpy()
    assert np.all(crossings == 0)


def _random_inner_presses(cloud, count, seed):
    rng = np.random.default_rng(seed)
    inner = np.flatnonzero(_radius(cloud) < 0.078)
    return rng.choice(inner, count, replace=False), rng.uniform(-np.pi / 2, np.pi / 2, count)


def test_labels_do_not_depend_on_the_timestep(bowl, bowl_cloud):
    indices, yaws = _random_inner_presses(bowl_cloud, 6, seed=11)
    coarse, fine = PressScene(bowl, sim=SimSpec(timestep=0.004)), PressScene(bowl, sim=SimSpec(timestep=0.002))
    changes = []
    for index, yaw in zip(indices, yaws):
        a, b = press(coarse, bowl_cloud, int(index), yaw), press(fine, bowl_cloud, int(index), yaw)
        if a.converged and b.converged:
            union = (a.contact | b.contact).sum()
            changes.append(1 - (a.contact & b.contact).sum() / union if union else 0.0)
    assert len(changes) >= 5
    assert np.mean(changes) < 0.10


def test_random_bowl_presses_converge(bowl, bowl_cloud):
    scene = PressScene(bowl)
    indices, yaws = _random_inner_presses(bowl_cloud, 20, seed=3)
    results = [press(scene, bowl_cloud, int(i), y) for i, y in zip(indices, yaws)]
    converged = [r for r in results if r.converged]
    assert len(converged) >= 18, [r.failure for r in results if not r.converged]
    for r in converged:
        assert abs(r.net_force - 5.0) < 0.5
        assert r.max_penetration < PressSpec().max_penetration
        assert r.contact.sum() > 0
