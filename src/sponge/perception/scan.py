"""From a raw depth scan of a scene to the dish's point cloud, in a frame standing on the table.

Steps (Open3D but for the plane): drop non-finite points, optionally crop, thin to a voxel grid,
find the table as the largest plane (seeded RANSAC, ``table_plane``), keep what stands above it,
remove statistical outliers, keep the largest cluster (DBSCAN), add back the dish's floor where the
table's plane took it (``dish_floor``), and express it in the *table frame*: origin on the table
under the dish, Z along the table's normal toward the camera, X along the sensor's x axis laid on
the table. The dish's points are moved onto local quadrics (``smoothing``: the sensor's noise off
them), normals estimated and oriented toward the camera (a ``View``), and the cloud is thinned to N
points. A depth image is first turned into the sensor's points (``depth_image.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from sponge.exceptions import InputError
from sponge.perception.camera import PointCloud, View
from sponge.perception.cloud_io import view_from_points
from sponge.perception.depth_image import DEPTH_SCALE, is_depth_image, read_depth_image
from sponge.perception.smoothing import SMOOTHING_NEIGHBOURS, smoothed_if_dense


@dataclasses.dataclass(frozen=True)
class ScanSpec:
    """Segmentation settings (metres).

    Attributes:
        voxel: Grid of the first thinning.
        plane_distance: RANSAC inlier distance of the table plane.
        min_height: Points closer than this above the table belong to it.
        outlier_neighbours, outlier_std: Statistical outlier removal.
        cluster_eps, min_cluster_points: DBSCAN.
        floor_eps: DBSCAN distance that joins the table's points into pieces (``dish_floor``).
        smoothing_neighbours: Neighbours of each dish point's quadric fit (0: no smoothing).
        crop: (xmin, ymin, zmin, xmax, ymax, zmax) box in the scan's frame, applied first.
    """

    voxel: float = 0.002
    plane_distance: float = 0.004
    min_height: float = 0.005
    outlier_neighbours: int = 20
    outlier_std: float = 2.0
    cluster_eps: float = 0.012
    min_cluster_points: int = 30
    floor_eps: float = 0.006
    smoothing_neighbours: int = SMOOTHING_NEIGHBOURS
    crop: tuple | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class SegmentedScan:
    """The dish cut out of a scan.

    Attributes:
        view: The dish's points in the table frame, to be thinned to a cloud (``View.cloud``).
        scan_to_table: (4, 4) transform from the scan's frame to the table frame.
        counts: Points at each step: "scan", "voxels" (after thinning), "table", "dish" (the floor
            included), "floor" (the dish's points the table's plane took: ``dish_floor``).
        smoothing: What smoothed the dish's points (``smoothing.smoothed_if_dense``), in words.
        table_spread: Robust spread (1.4826 x MAD, m) of the table's thinned points about its plane: the
            sensor's depth noise, less what the voxel grid averaged away.
    """

    view: View
    scan_to_table: np.ndarray
    counts: dict
    smoothing: str
    table_spread: float


def segment_scan(points: np.ndarray, camera_position=(0.0, 0.0, 0.0), spec: ScanSpec = ScanSpec(),
                 seed: int = 0) -> SegmentedScan:
    """Cut the dish out of a scene scan (see the module docstring). ``camera_position`` in the scan frame."""
    import open3d as o3d

    points = np.asarray(points, dtype=float)
    counts = {"scan": len(points)}
    points = points[np.all(np.isfinite(points), axis=1)]
    if spec.crop is not None:
        lo, hi = np.asarray(spec.crop[:3]), np.asarray(spec.crop[3:])
        points = points[np.all((points >= lo) & (points <= hi), axis=1)]
    if len(points) < 100:
        raise InputError(f"the scan has {len(points)} usable points (after the crop); it needs a few thousand")
    if np.max(points.max(axis=0) - points.min(axis=0)) > 20:
        raise InputError("the scan spans more than 20 units: probably millimetres; scale it by 0.001")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(spec.voxel)
    counts["voxels"] = len(cloud.points)
    xyz = np.asarray(cloud.points)
    normal, offset, inliers = table_plane(xyz, spec.plane_distance, seed)
    camera = np.asarray(camera_position, dtype=float)
    if normal @ camera + offset < 0:  # the table's normal points toward the camera
        normal, offset = -normal, -offset
    counts["table"] = len(inliers)
    if len(inliers) < 0.1 * len(cloud.points):
        raise InputError("no table plane found in the scan (the largest plane holds under 10% of the points); "
                         "crop the scan to the table and the dish (--crop)")
    height = xyz @ normal + offset
    on_table = height[inliers]
    table_spread = 1.4826 * float(np.median(np.abs(on_table - np.median(on_table))))
    above = cloud.select_by_index(np.flatnonzero(height > spec.min_height).tolist())
    if len(above.points) < spec.min_cluster_points:
        raise InputError("nothing stands on the table in the scan: no dish found")
    above, _ = above.remove_statistical_outlier(spec.outlier_neighbours, spec.outlier_std)
    labels = np.asarray(above.cluster_dbscan(spec.cluster_eps, spec.min_cluster_points))
    if labels.size == 0 or labels.max() < 0:
        raise InputError("no dish found on the table: no cluster of points stands on it")
    biggest = np.bincount(labels[labels >= 0]).argmax()
    dish = np.asarray(above.points)[labels == biggest]
    floor = dish_floor(xyz[np.abs(height) <= spec.min_height], dish, table_frame(normal, offset, dish), spec)
    dish = np.concatenate([dish, floor])
    counts["dish"], counts["floor"] = len(dish), len(floor)
    scan_to_table = table_frame(normal, offset, dish)
    in_table = dish @ scan_to_table[:3, :3].T + scan_to_table[:3, 3]
    in_table, smoothing = smoothed_if_dense(in_table, spec.smoothing_neighbours)
    eye = scan_to_table[:3, :3] @ camera + scan_to_table[:3, 3]
    return SegmentedScan(view_from_points(in_table, None, eye), scan_to_table, counts, smoothing, table_spread)


def table_plane(xyz: np.ndarray, distance: float, seed: int = 0, hypotheses: int = 1000,
                probe: int = 4096) -> tuple[np.ndarray, float, np.ndarray]:
    """The largest plane among ``xyz``: (unit normal, offset, inlier indices), the same for the same seed.

    RANSAC: ``hypotheses`` planes through random point triples, scored by their inliers (within
    ``distance``) among ``probe`` random points; the best is then fitted by least squares to its
    inliers among all the points until they stop changing. Open3D's ``segment_plane`` is not used:
    it draws its samples across threads, so on a loaded machine the same scan and seed gave another
    table (250 of 60 000 inliers apart) and another plan.
    """
    rng = np.random.default_rng(seed)
    sample = xyz[rng.choice(len(xyz), min(probe, len(xyz)), replace=False)]
    triples = sample[rng.integers(0, len(sample), (hypotheses, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    proper = lengths > 1e-12
    if not proper.any():
        raise InputError("the scan's points lie on one line (or one point): no table plane in it; check the file")
    normals = normals[proper] / lengths[proper, None]
    offsets = -np.einsum("ij,ij->i", normals, triples[proper, 0])
    best = (np.abs(sample @ normals.T + offsets) < distance).sum(axis=0).argmax()
    normal, offset = normals[best], float(offsets[best])
    inliers = np.flatnonzero(np.abs(xyz @ normal + offset) < distance)
    for _ in range(10):
        centre = xyz[inliers].mean(axis=0)
        normal = np.linalg.svd(xyz[inliers] - centre, full_matrices=False)[2][-1]
        offset = -float(normal @ centre)
        refitted = np.flatnonzero(np.abs(xyz @ normal + offset) < distance)
        if np.array_equal(refitted, inliers):
            break
        inliers = refitted
    return normal, offset, inliers


def dish_floor(level: np.ndarray, dish: np.ndarray, scan_to_table: np.ndarray,
               spec: ScanSpec = ScanSpec()) -> np.ndarray:
    """The points among ``level`` (scan points within ``min_height`` of the table) that are the dish's floor.

    A dish's floor may lie closer to the table than ``min_height`` (the YCB bowl's 2 mm, the built-in
    dishes' 4 mm), and then the table's plane takes it. But the dish hides the table under itself:
    the table's points split into pieces (DBSCAN at ``floor_eps``) and a piece lying inside the
    dish's outline on the table, cut off from the table around it, is floor seen through the dish's
    opening. Table seen under an overhanging rim stays joined to the rest of the table. A ring on
    the table would pass the table in its hole off as floor.
    """
    import open3d as o3d
    from scipy.spatial import ConvexHull, Delaunay

    if len(level) == 0:
        return level
    to_plane = scan_to_table[:2, :3]
    outline = dish @ to_plane.T + scan_to_table[:2, 3]
    flat = level @ to_plane.T + scan_to_table[:2, 3]
    margin = 3 * spec.floor_eps  # enough of the table around the dish to join its pieces there
    near = np.all((flat >= outline.min(axis=0) - margin) & (flat <= outline.max(axis=0) + margin), axis=1)
    if near.sum() < spec.min_cluster_points:
        return level[:0]
    pieces = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(level[near]))
    labels = np.asarray(pieces.cluster_dbscan(spec.floor_eps, 5))
    inside = Delaunay(outline[ConvexHull(outline).vertices]).find_simplex(flat[near]) >= 0
    floor = np.zeros(len(labels), dtype=bool)
    for label in np.unique(labels[labels >= 0]):
        piece = labels == label
        if piece.sum() >= spec.min_cluster_points and inside[piece].mean() > 0.95:
            floor |= piece & inside
    return level[near][floor]


def table_frame(normal: np.ndarray, offset: float, dish: np.ndarray) -> np.ndarray:
    """(4, 4) scan -> table transform: Z = ``normal``, origin on the plane under the dish's centroid."""
    z = normal
    x = np.array([1.0, 0.0, 0.0]) - z * z[0]
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - z * z[1]
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rotation = np.stack([x, y, z])  # rows: table axes in the scan frame
    centre = dish.mean(axis=0)
    origin = centre - (centre @ z + offset) * z
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = -rotation @ origin
    return transform


def load_scan(path, camera_position=(0.0, 0.0, 0.0), crop=None, n_points: int = 2048, intrinsics=None,
              depth_scale: float | None = None) -> tuple[PointCloud, dict]:
    """The dish's cloud from a scene scan file (any format ``read_points`` takes, or a depth image with its
    ``intrinsics``), and its ``source``."""
    view, source = read_scan_view(path, camera_position, crop, intrinsics, depth_scale)
    return view.cloud(n_points), source


def read_scan_view(path, camera_position=(0.0, 0.0, 0.0), crop=None, intrinsics=None,
                   depth_scale: float | None = None) -> tuple[View, dict]:
    """``load_scan`` before the thinning: the dish cut out of the scan as a ``View``, and its ``source``.

    ``intrinsics`` and ``depth_scale`` (default ``DEPTH_SCALE``): of a depth image (``depth_image.py``),
    which needs the first and nothing else takes either; its points are in the sensor's frame, so
    its camera is at the origin.
    """
    import hashlib
    from pathlib import Path

    from sponge.perception.cloud_io import read_points

    if is_depth_image(path):
        if intrinsics is None:
            raise InputError(f"the depth image {str(path)!r} needs --intrinsics fx,fy,cx,cy (or a JSON file) "
                             "to be turned into points")
        if any(camera_position):
            raise InputError("a depth image's points are in its sensor's frame, the camera at 0,0,0: leave out "
                             "--camera-pos")
        depth_scale = DEPTH_SCALE if depth_scale is None else depth_scale
        points = read_depth_image(path, intrinsics, depth_scale)
    elif intrinsics is not None or depth_scale is not None:
        given = "--intrinsics" if intrinsics is not None else "--depth-scale"
        raise InputError(f"{given} is for a depth image (.png); {str(path)!r} already holds points in metres")
    else:
        points, _ = read_points(path)  # a scene's normals are re-estimated on the dish alone
    segmented = segment_scan(points, camera_position, ScanSpec(crop=None if crop is None else tuple(crop)))
    source = {"cloud_path": str(Path(path).resolve()), "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
              "scan_to_dish": np.round(segmented.scan_to_table, 9).tolist(),
              "camera_position": [float(v) for v in camera_position], "segmentation": segmented.counts,
              "table_spread_mm": round(segmented.table_spread * 1000, 3),
              "smoothing": segmented.smoothing}
    if intrinsics is not None:
        source["depth_image"] = {"intrinsics": [float(v) for v in intrinsics], "depth_scale": float(depth_scale)}
    return segmented.view, source
