"""Depth images (16-bit PNG, as RealSense, Azure Kinect and ROS tools save them) as scan points.

A pixel (u, v) with depth d (``depth_scale`` units a metre; 0: no reading) becomes the point
((u - cx) d / fx, (v - cy) d / fy, d) in the sensor's frame: origin at the camera, z along its optical
axis, y down the image, the frame the scan ingestion (``scan.py``) takes. Intrinsics are
"fx,fy,cx,cy" (pixels) or a JSON file: Open3D's ``PinholeCameraIntrinsic`` (``intrinsic_matrix``,
column-major) or an object with ``fx``, ``fy``, ``cx`` (or ``ppx``) and ``cy`` (or ``ppy``), as
pyrealsense2's intrinsics print.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from sponge.exceptions import InputError

DEPTH_SUFFIXES = (".png",)
DEPTH_SCALE = 1000.0  # units a metre: millimetres, what RealSense and Kinect depth PNGs hold


def is_depth_image(path) -> bool:
    return Path(path).suffix.lower() in DEPTH_SUFFIXES


def parse_intrinsics(text: str, what: str = "--intrinsics") -> tuple[float, float, float, float]:
    """(fx, fy, cx, cy) in pixels from "fx,fy,cx,cy" or a JSON file (see the module's docstring)."""
    path = Path(text)
    if path.is_file():
        try:
            loaded = json.loads(path.read_text())
            values = _intrinsics_of(loaded) if isinstance(loaded, dict) else None
            values = None if values is None else [float(v) for v in values]
        except (ValueError, TypeError, OSError) as exc:
            raise InputError(f"could not read {what} from {text!r}: {exc}".splitlines()[0]) from None
        if values is None:
            raise InputError(f"{text!r} holds no camera intrinsics: give an Open3D intrinsic_matrix or fx, fy, cx, cy")
    else:
        try:
            values = [float(v) for v in text.split(",")]
        except ValueError:
            values = []
        if len(values) != 4:
            raise InputError(f"{what} must be fx,fy,cx,cy (pixels) or a JSON file, got {text!r}")
    fx, fy, cx, cy = values
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0:
        raise InputError(f"{what} needs positive finite focal lengths and a finite centre, got "
                         f"fx={fx:g}, fy={fy:g}, cx={cx:g}, cy={cy:g}")
    return fx, fy, cx, cy


def _intrinsics_of(loaded: dict):
    if "intrinsic_matrix" in loaded:  # Open3D: a 3x3 matrix flattened column by column
        m = np.asarray(loaded["intrinsic_matrix"], dtype=float).reshape(3, 3).T
        return m[0, 0], m[1, 1], m[0, 2], m[1, 2]
    cx, cy = loaded.get("cx", loaded.get("ppx")), loaded.get("cy", loaded.get("ppy"))
    if None in (loaded.get("fx"), loaded.get("fy"), cx, cy):
        return None
    return loaded["fx"], loaded["fy"], cx, cy


def read_depth_image(path, intrinsics, depth_scale: float = DEPTH_SCALE) -> np.ndarray:
    """(N, 3) points of a 16-bit depth image's valid pixels, in the sensor's frame (m)."""
    import open3d as o3d

    path = Path(path)
    if not path.is_file():
        raise InputError(f"depth image {str(path)!r} does not exist")
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise InputError(f"--depth-scale must be a positive number of depth units a metre, got {depth_scale:g}")
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        image = o3d.io.read_image(str(path))
    depth = np.asarray(image)
    if depth.size == 0:
        raise InputError(f"could not read the depth image {str(path)!r}; is it a complete PNG file?")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise InputError(f"{str(path)!r} is not a 16-bit single-channel depth image ({depth.dtype}, shape "
                         f"{depth.shape}); save the sensor's raw depth, not a rendering of it")
    fx, fy, cx, cy = intrinsics
    v, u = np.nonzero(depth)
    if len(u) == 0:
        raise InputError(f"the depth image {str(path)!r} has no valid pixel (every depth is 0)")
    z = depth[v, u] / depth_scale
    return np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)


def project(points: np.ndarray, intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(N,) int pixel columns and rows of sensor-frame points (the inverse of ``read_depth_image``)."""
    fx, fy, cx, cy = intrinsics
    z = np.where(points[:, 2] > 0, points[:, 2], np.inf)
    return (np.rint(points[:, 0] / z * fx + cx).astype(int), np.rint(points[:, 1] / z * fy + cy).astype(int))
