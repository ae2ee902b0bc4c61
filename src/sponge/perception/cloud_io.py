"""Point clouds from files: a dish already cut out of its scene (raw scans: see the scan ingestion).

Formats: ``.npy`` (N x 3 points, or N x 6 points + normals), ``.xyz``/``.txt`` (same columns, text),
``.ply``/``.pcd`` (Open3D). Metres, Z up (``up_axis`` turns other conventions). Normals missing from the
file are estimated at the scale of the camera's (``estimate_normals``), after the points of a dense
file are moved onto local quadrics (``smoothing``); all normals are oriented toward the camera position.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from sponge.exceptions import InputError
from sponge.geometry.mesh_io import MAX_DISH_SIZE_M, up_axis_rotation
from sponge.perception.camera import CameraSpec, PointCloud, View
from sponge.perception.smoothing import smoothed_if_dense

CLOUD_SUFFIXES = (".npy", ".xyz", ".txt", ".ply", ".pcd")
# The built-in camera's views are dense (a point per pixel, ~1 mm apart), so the 30 neighbours its
# normals are fitted to lie within ~3.3 mm: the models were trained on normals of that scale. A
# sparser cloud's 30 neighbours reach much further, and normals smoothed over 9-12 mm (a 4096- or
# 2048-point bowl) turned the bundled model's plan of the built-in bowl from 32 presses executing
# 99.4% into 17-19 presses executing 91-93%. So a file's normals come from the neighbours within this
# radius, and from the nearest few where fewer lie within it.
NORMAL_RADIUS = 0.004  # m
NORMAL_MIN_NEIGHBOURS = 8


def read_points(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(N, 3) points and (N, 3) normals or None, as stored in the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"cloud file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise InputError(f"cloud file {str(path)!r}: unknown format; use one of {', '.join(CLOUD_SUFFIXES)}")
    try:
        if suffix in (".npy", ".xyz", ".txt"):
            data = np.load(path, allow_pickle=False) if suffix == ".npy" else np.loadtxt(path, ndmin=2)
            data = np.asarray(data, dtype=float)
            if data.ndim != 2 or data.shape[1] not in (3, 6):
                raise InputError(f"cloud file {str(path)!r} holds an array of shape {data.shape}; "
                                 "expected N x 3 (points) or N x 6 (points and normals)")
            return data[:, :3], (data[:, 3:] if data.shape[1] == 6 else None)
        import open3d as o3d

        # Its own warnings (on stdout) repeat the reader's error less precisely: silenced.
        with _c_stderr_captured() as messages, o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            cloud = o3d.io.read_point_cloud(str(path))
        points = np.asarray(cloud.points, dtype=float)
        # Open3D's PLY reader (RPly) prints its parse errors and returns what it read so far (nothing,
        # or the points before a truncation): either way the file is not the cloud it claims to be.
        errors = [line for line in messages() if line.startswith("RPly")]
        if errors or (len(points) == 0 and path.stat().st_size > 0):
            reason = errors[0] if errors else "no points in it"
            raise InputError(f"could not read cloud {str(path)!r} ({reason}); is it a complete {suffix[1:].upper()} file?")
        for line in messages():  # anything else that came meanwhile is not ours to swallow
            print(line, file=sys.stderr)
        normals = np.asarray(cloud.normals, dtype=float) if cloud.has_normals() else None
        return points, normals
    except InputError:
        raise
    except Exception as exc:  # numpy and Open3D raise many types for bad files
        raise InputError(f"could not read cloud {str(path)!r}: {exc}".splitlines()[0]) from None


@contextlib.contextmanager
def _c_stderr_captured():
    """Collect what C code writes to the process's stderr meanwhile (Open3D's file readers print
    their errors there, past Python); yields a function returning its non-empty lines."""
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lambda: lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines += [line.strip() for line in sink.read().decode(errors="replace").splitlines() if line.strip()]


def cloud_from_points(points: np.ndarray, normals: np.ndarray | None = None, camera_position=None,
                      n_points: int = 2048, camera: CameraSpec = CameraSpec()) -> PointCloud:
    """A ``PointCloud`` from raw points: checked, thinned to ``n_points``, normals toward the camera."""
    return view_from_points(points, normals, camera_position, camera).cloud(n_points)


def view_from_points(points: np.ndarray, normals: np.ndarray | None = None, camera_position=None,
                     camera: CameraSpec = CameraSpec()) -> View:
    """A ``View`` of raw points, to be thinned: checked, normals estimated where missing and turned toward the camera.

    Without ``camera_position`` the camera is put ``camera.height`` above the cloud's centre. Missing
    normals come from ``estimate_normals`` (at most ``camera.normal_neighbours`` within
    ``NORMAL_RADIUS``), not from ``camera.normal_radius``, which is for the camera's own dense views.
    """
    import open3d as o3d

    points = checked_points(points, normals)
    eye = (np.array([*points[:, :2].mean(axis=0), points[:, 2].max() + camera.height]) if camera_position is None
           else np.asarray(camera_position, dtype=float))
    if normals is None:
        normals = estimate_normals(points, camera.normal_neighbours)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(normals)
    cloud.orient_normals_towards_camera_location(eye)
    return View(np.asarray(cloud.points).copy(), np.asarray(cloud.normals).copy(), eye)


def checked_points(points: np.ndarray, normals: np.ndarray | None = None) -> np.ndarray:
    """``points`` as floats, or an ``InputError`` saying why no plan can be made from them."""
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        raise InputError("the cloud is empty")
    if not np.all(np.isfinite(points)) or (normals is not None and not np.all(np.isfinite(normals))):
        raise InputError("the cloud has NaN or infinite values; remove those points first")
    size = float(np.max(points.max(axis=0) - points.min(axis=0)))
    if size > MAX_DISH_SIZE_M:
        raise InputError(f"the cloud is {size:.1f} units across: probably millimetres; scale it by 0.001")
    if len(points) < 64:
        raise InputError(f"the cloud has {len(points)} points; a plan needs at least 64")
    return points


def estimate_normals(points: np.ndarray, max_neighbours: int = 30, radius: float = NORMAL_RADIUS,
                     min_neighbours: int = NORMAL_MIN_NEIGHBOURS) -> np.ndarray:
    """(N, 3) unit normals (unoriented): the plane of each point's neighbours within ``radius`` (the
    nearest ``max_neighbours`` of them), or of its ``min_neighbours`` nearest where fewer lie within it.

    In a cloud as dense as the camera's views these are the camera's normals; in a sparser one, the
    nearest to them that its points allow.
    """
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius, max_neighbours))
    near = np.asarray(cloud.normals).copy()
    sparse = too_few_neighbours(points, radius, min_neighbours)
    if sparse.any():
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(min_neighbours + 1))
        near[sparse] = np.asarray(cloud.normals)[sparse]
    return near


def too_few_neighbours(points: np.ndarray, radius: float = NORMAL_RADIUS,
                       min_neighbours: int = NORMAL_MIN_NEIGHBOURS) -> np.ndarray:
    """(N,) bool: points with fewer than ``min_neighbours`` others within ``radius``."""
    from scipy.spatial import cKDTree

    return cKDTree(points).query_ball_point(points, radius, return_length=True) < min_neighbours + 1  # itself too


def area_per_point(points: np.ndarray, camera_position: np.ndarray) -> float:
    """Visible surface area per point: the cloud triangulated as the camera sees it, divided by N.

    Triangles of the Delaunay triangulation in the image plane (seen from the camera, roughly top
    down) that span gaps (edges over 3x the median edge) are left out.
    """
    from scipy.spatial import Delaunay, QhullError

    seen_from = points - camera_position
    image = seen_from[:, :2] / np.maximum(-seen_from[:, 2:3], 1e-6)
    try:
        triangles = Delaunay(image).simplices
    except QhullError:
        raise InputError("the cloud is degenerate as the camera sees it (its points lie on a line or a "
                         "point); give a scan of a surface") from None
    corners = points[triangles]
    edges = np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)
    keep = edges.max(axis=1) <= 3 * np.median(edges)
    areas = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    return float(areas[keep].sum() / len(points))


def load_cloud(path: str | Path, up_axis: str = "z", camera_position=None, n_points: int = 2048) -> tuple[PointCloud, dict]:
    """A dish's cloud from a file, and its ``source`` record (path, hash, up axis)."""
    view, source = read_cloud_view(path, up_axis, camera_position)
    return view.cloud(n_points), source


def read_cloud_view(path: str | Path, up_axis: str = "z", camera_position=None) -> tuple[View, dict]:
    """``load_cloud`` before the thinning: the file's points as a ``View``, and its ``source`` record."""
    rotation = up_axis_rotation(up_axis)
    points, normals = read_points(path)
    points = points @ rotation.T
    normals = None if normals is None else normals @ rotation.T
    smoothing = "none (the file's normals are used)"
    if normals is None:  # points without normals are a sensor's, as it measured them: as a scan's
        points, smoothing = smoothed_if_dense(checked_points(points))
    view = view_from_points(points, normals, camera_position)
    source = {"cloud_path": str(Path(path).resolve()), "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
              "up_axis": up_axis, "normals": "estimated" if normals is None else "from the file",
              "smoothing": smoothing}
    return view, source
