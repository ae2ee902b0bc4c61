"""Reference set-ups for checking the physics: a flat slab, a dense grid cloud, compression stiffness.

Used by the test suite and by ``benchmarks/validate_sim.py``, which prints the figures.
"""

from __future__ import annotations

import numpy as np
import trimesh

from sponge.geometry.dishes import Dish
from sponge.perception.camera import PointCloud
from sponge.sim.press import PressSpec, press
from sponge.sim.scene import PressScene
from sponge.sim.sponge_body import SpongeSpec

RIGID_YOUNG = 1e7  # the stiffest sponge MuJoCo keeps stable here (1e8 and 2e9 never settle)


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


def compression_stiffness(spec: SpongeSpec, forces=(0.5, 1.0, 2.0, 3.0)) -> float:
    """Slope of net force against compression (N/m) for presses on a flat slab.

    Compression is the change of the distance between the held top and the mean bottom node, so
    the compliance of the contact itself does not count.
    """
    cloud = grid_cloud(0.01, step=0.01)
    scene = PressScene(slab(), spec)
    samples = []
    for force in forces:
        result = press(scene, cloud, cloud.nearest([0, 0, 0.01]), 0.0, PressSpec(force=force, force_tolerance=0.05))
        if not result.converged:
            raise RuntimeError(f"flat compression press at {force} N failed: {result.failure}")
        top = result.tool_position[2]
        bottom = result.node_positions[spec.bottom_nodes(), 2].mean()
        samples.append((result.net_force, spec.size[2] - (top - bottom)))
    samples = np.array(samples)
    return float(np.polyfit(samples[:, 1], samples[:, 0], 1)[0])


def unconfined_stiffness(spec: SpongeSpec) -> float:
    """E * A / h."""
    length, width, height = spec.size
    return spec.young * length * width / height


def bonded_block_stiffness(spec: SpongeSpec) -> float:
    """Compression stiffness of a block bonded on both faces (Gent & Lindley, with compressibility).

    1/Ec = 1/(E (1 + 2 S^2)) + 1/M, shape factor S = A / (perimeter * h), confined modulus
    M = E (1 - nu) / ((1 + nu)(1 - 2 nu)). For the default sponge (S = 1.28, nu = 0.45): Ec = 2.0 E.
    """
    length, width, height = spec.size
    shape = length * width / (2 * (length + width) * height)
    nu = spec.poisson
    confined = (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    factor = 1 / (1 / (1 + 2 * shape**2) + 1 / confined)
    return factor * unconfined_stiffness(spec)
