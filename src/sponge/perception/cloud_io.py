"""Point clouds from files: a dish already cut out of its scene (raw scans: see the scan ingestion).

Formats: ``.npy`` (N x 3 points, or N x 6 points + normals), ``.xyz``/``.txt`` (same columns, text),
``.ply``/``.pcd`` (Open3D). Metres, Z up (``up_axis`` turns other conventions). Normals missing from the
file are estimated as the camera does; all normals are oriented toward the camera position.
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

CLOUD_SUFFIXES = (".npy", ".xyz", ".txt", ".ply", ".pcd")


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

    Without ``camera_position`` the camera is put ``camera.height`` above the cloud's centre.
    """
    import open3d as o3d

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
    eye = (np.array([*points[:, :2].mean(axis=0), points[:, 2].max() + camera.height]) if camera_position is None
           else np.asarray(camera_position, dtype=float))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    if normals is not None:
        cloud.normals = o3d.utility.Vector3dVector(normals)
    else:
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(camera.normal_radius, camera.normal_neighbours))
    cloud.orient_normals_towards_camera_location(eye)
    return View(np.asarray(cloud.points).copy(), np.asarray(cloud.normals).copy(), eye)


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
    view = view_from_points(points, normals, camera_position)
    source = {"cloud_path": str(Path(path).resolve()), "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
              "up_axis": up_axis}
    return view, source
