"""A top-down virtual depth camera and the point cloud it gives.

The cloud is what every label, model and plan lives on, so it is made the way a real sensor's would
be: rays from a pinhole camera above the dish hit only what is visible, normals are estimated from
the points (not taken from the mesh) and oriented toward the camera, and the cloud is thinned to N
points by farthest-point sampling. What the camera sees before the thinning is a ``View``, so that
clouds of several sizes can be thinned from one look (``perception.density``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sponge.exceptions import InputError
from sponge.geometry.dishes import Dish


@dataclasses.dataclass(frozen=True)
class CameraSpec:
    """Pinhole depth camera looking straight down (-Z) at the dish.

    Attributes:
        height: Height of the camera above the dish's highest point (m); ``look`` raises it for a
            dish that would not fit the view from there.
        fov_deg: Vertical field of view (degrees).
        width, height_px: Resolution in pixels.
        normal_radius: Neighbourhood radius for normal estimation (m).
        normal_neighbours: At most this many neighbours for normal estimation.
    """

    height: float = 0.5
    fov_deg: float = 45.0
    width: int = 640
    height_px: int = 480
    normal_radius: float = 0.012
    normal_neighbours: int = 30


@dataclasses.dataclass(frozen=True, eq=False)
class PointCloud:
    """A dish as the camera sees it.

    Attributes:
        points: (n, 3) float positions in the dish frame (m).
        normals: (n, 3) float unit normals, oriented toward the camera.
        camera_position: (3,) float.
        point_area: Visible surface area per point (m^2): total visible area / n.
    """

    points: np.ndarray
    normals: np.ndarray
    camera_position: np.ndarray
    point_area: float

    def __len__(self) -> int:
        return len(self.points)

    def nearest(self, xyz) -> int:
        """Index of the cloud point nearest to ``xyz``."""
        xyz = np.asarray(xyz, dtype=float)
        return int(np.argmin(np.linalg.norm(self.points - xyz, axis=1)))


@dataclasses.dataclass(frozen=True, eq=False)
class View:
    """Everything a camera sees of a dish, before it is thinned to a cloud of N points.

    Attributes:
        points: (m, 3) float positions in the dish frame (m).
        normals: (m, 3) float normals, oriented toward the camera.
        camera_position: (3,) float.
        visible_area: The visible surface area (m^2), or None where it is measured on each thinned
            cloud (``cloud_io.area_per_point``: clouds from files, which carry no image).
    """

    points: np.ndarray
    normals: np.ndarray
    camera_position: np.ndarray
    visible_area: float | None = None

    def __len__(self) -> int:
        return len(self.points)

    def cloud(self, n_points: int) -> PointCloud:
        """The view thinned to ``n_points`` by farthest-point sampling (all of it where it has no more)."""
        import open3d as o3d

        points, normals = self.points, self.normals
        if n_points < len(points):
            cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
            cloud.normals = o3d.utility.Vector3dVector(normals)
            cloud = cloud.farthest_point_down_sample(n_points)
            points, normals = np.asarray(cloud.points), np.asarray(cloud.normals)
        points = points.copy()
        normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        if self.visible_area is None:
            from sponge.perception.cloud_io import area_per_point

            point_area = area_per_point(points, self.camera_position)
        else:
            point_area = self.visible_area / len(points)
        return PointCloud(points=points, normals=normals, camera_position=self.camera_position, point_area=point_area)


def capture(dish: Dish, n_points: int = 2048, camera: CameraSpec = CameraSpec()) -> PointCloud:
    """Render ``dish`` with the top-down camera and return an ``n_points`` cloud."""
    return sees_enough(look(dish, camera), n_points).cloud(n_points)


def sees_enough(view: View, n_points: int) -> View:
    """``view``, or an error where the camera saw fewer than ``n_points`` points of the dish."""
    if len(view) < n_points:
        raise InputError(
            f"the camera sees only {len(view)} points of the dish, fewer than the {n_points} asked for; "
            f"lower --points to {len(view)} or fewer"
        )
    return view


def look(dish: Dish, camera: CameraSpec = CameraSpec()) -> View:
    """What the top-down camera sees of ``dish``: a point per pixel that hits it, normals, the visible area."""
    import open3d as o3d

    mesh = dish.mesh
    lo, hi = mesh.bounds
    half_fov = np.radians(camera.fov_deg) / 2
    # The view's half widths per metre of height: along x (the image's width) and y (its height, the
    # field of view's side). A dish too wide for them at ``camera.height`` is seen from higher up
    # (2% to spare), as a person steps back: fewer pixels hit it, and the cloud is thinned anyway.
    spread = np.tan(half_fov) * np.array([camera.width / camera.height_px, 1.0])
    height = max(camera.height, 1.02 * float(np.max((hi[:2] - lo[:2]) / 2 / spread)))
    eye = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + height])

    # One ray per pixel through a pinhole looking down -Z (image x along +X, image y along -Y).
    focal = (camera.height_px / 2) / np.tan(half_fov)
    u = np.arange(camera.width) + 0.5 - camera.width / 2
    v = np.arange(camera.height_px) + 0.5 - camera.height_px / 2
    uu, vv = np.meshgrid(u, v)
    directions = np.stack([uu / focal, -vv / focal, -np.ones_like(uu)], axis=-1).reshape(-1, 3)
    rays = np.concatenate([np.broadcast_to(eye, directions.shape), directions], axis=1).astype(np.float32)

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)),
    )
    hits = scene.cast_rays(o3d.core.Tensor(rays))
    t_hit = hits["t_hit"].numpy()
    hit = np.isfinite(t_hit)
    points = eye + directions[hit] * t_hit[hit, None]

    # Visible area: each pixel's footprint, divided by the cosine of the incidence angle.
    face_normals = hits["primitive_normals"].numpy()[hit]
    ray_dir = directions[hit] / np.linalg.norm(directions[hit], axis=1, keepdims=True)
    cosine = np.maximum(np.abs(np.sum(face_normals * ray_dir, axis=1)), 0.1)
    distance = t_hit[hit] * np.linalg.norm(directions[hit], axis=1)
    pixel_solid_angle = (1 / focal) ** 2 * np.abs(ray_dir[:, 2]) ** 3
    visible_area = float(np.sum(distance**2 * pixel_solid_angle / cosine))

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(camera.normal_radius, camera.normal_neighbours))
    cloud.orient_normals_towards_camera_location(eye)
    return View(points=np.asarray(cloud.points).copy(), normals=np.asarray(cloud.normals).copy(), camera_position=eye,
                visible_area=visible_area)
