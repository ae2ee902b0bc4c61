"""Physical validation of the press simulator (each test can fail if the physics is wrong)."""

import numpy as np
import open3d as o3d
import pytest

from sponge.geometry.dishes import make_dish
from sponge.perception.camera import capture
from sponge.sim.press import PressSpec, press
from sponge.sim.scene import PressScene, SimSpec
from sponge.sim.sponge_body import SpongeSpec
from sponge.sim.validation import (
    RIGID_YOUNG,
    bonded_block_stiffness,
    compression_stiffness,
    grid_cloud,
    slab,
    unconfined_stiffness,
)

pytestmark = pytest.mark.slow


def test_flat_compression_matches_e_a_over_h():
    spec = SpongeSpec(holder="face", poisson=0.0, young=1e4)
    assert compression_stiffness(spec) == pytest.approx(unconfined_stiffness(spec), rel=0.15)


def test_confined_compression_lies_between_free_and_bonded_block():
    # The held top and the gripping bottom (friction 0.5) keep the block from bulging, so with
    # Poisson 0.45 it is stiffer than E A / h, but not stiffer than a block bonded on both faces
    # (bonded_block_stiffness: 2.0 E A / h). Measured: 1.70 E A / h at 12x9x4 nodes.
    spec = SpongeSpec(holder="face", poisson=0.45, young=1e4)
    stiffness = compression_stiffness(spec)
    assert 1.3 * unconfined_stiffness(spec) < stiffness < 1.05 * bonded_block_stiffness(spec)
    assert stiffness == pytest.approx(bonded_block_stiffness(spec), rel=0.2)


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


def test_press_in_a_real_ycb_bowl():
    from conftest import ycb

    from sponge.geometry.mesh_io import load_dish

    dish = load_dish(ycb("bowl"), up_axis="y")
    cloud = capture(dish)
    bottom = cloud.nearest([0.0, 0.0, cloud.points[:, 2].min()])
    result = press(PressScene(dish), cloud, bottom, 0.5)
    assert result.converged, result.failure
    assert result.contact[bottom]
    assert result.contact_area(cloud) > 10e-4  # a soft sponge in a bowl touches more than 10 cm^2
