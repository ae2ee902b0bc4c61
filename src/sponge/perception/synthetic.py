"""A synthetic depth scan of a dish standing on a table, as a real sensor would return it.

Used to test scan ingestion end to end: the points come back in the sensor's own frame (origin at
the camera, z along its optical axis, y down the image), with depth noise and stray outliers.
"""

from __future__ import annotations

import numpy as np
import trimesh

from sponge.geometry.dishes import Dish


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) sensor -> world transform of a camera at ``eye`` looking at ``target`` (z forward, y down)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def render_scan(dish: Dish, eye, target=(0.0, 0.0, 0.02), table_size: float = 0.8, width: int = 320,
                height: int = 240, fov_deg: float = 50.0, noise: float = 0.001, outliers: float = 0.02,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points of the dish and the table (top at z = 0) in the sensor frame, and the sensor pose.

    Args:
        noise: Standard deviation of the depth noise along each ray (m).
        outliers: Fraction of extra points scattered through the view (flying pixels, dust).
    """
    import open3d as o3d

    table = trimesh.creation.box((table_size, table_size, 0.02))
    table.apply_translation((0, 0, -0.0101))  # top just below the dish's foot, so they do not overlap
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in (dish.mesh, table):
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    pose = look_at(eye, target)
    focal = (width / 2) / np.tan(np.radians(fov_deg) / 2)
    u, v = np.meshgrid(np.arange(width) + 0.5 - width / 2, np.arange(height) + 0.5 - height / 2)
    rays_sensor = np.stack([u / focal, v / focal, np.ones_like(u)], axis=-1).reshape(-1, 3)
    rays_world = rays_sensor @ pose[:3, :3].T
    origins = np.broadcast_to(pose[:3, 3], rays_world.shape)
    hits = scene.cast_rays(o3d.core.Tensor(np.concatenate([origins, rays_world], axis=1).astype(np.float32)))
    t = hits["t_hit"].numpy()
    hit = np.isfinite(t)
    rng = np.random.default_rng(seed)
    depth = t[hit] + rng.normal(0, noise, hit.sum()) / np.linalg.norm(rays_sensor[hit], axis=1)
    points = rays_sensor[hit] * depth[:, None]
    extra = int(outliers * len(points))
    lo, hi = points.min(axis=0), points.max(axis=0)
    points = np.vstack([points, rng.uniform(lo, hi, (extra, 3))])
    return points[rng.permutation(len(points))], pose
