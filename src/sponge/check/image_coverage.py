"""The paper's real-world metric: blue marker pixels on the object before and after wiping.

coverage = (1 - n_after / n_before) * 100, where n counts the pixels inside the object mask whose
colour falls in an HSV box (blue by default). Images are aligned photos from a fixed camera.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from sponge.exceptions import InputError


@dataclasses.dataclass(frozen=True)
class MarkerColour:
    """HSV box of the marker colour: hue in degrees (a range that may wrap through 0), S and V in [0, 1]."""

    hue_deg: tuple[float, float] = (190.0, 260.0)
    min_saturation: float = 0.35
    min_value: float = 0.15

    def __post_init__(self):
        lo, hi = self.hue_deg
        if not (0 <= lo <= 360 and 0 <= hi <= 360):
            raise InputError(f"hue range must lie in 0..360 degrees, got {lo:g},{hi:g}")
        if not (0 <= self.min_saturation <= 1 and 0 <= self.min_value <= 1):
            raise InputError("saturation and value thresholds must lie in 0..1")


def read_image(path: str | Path) -> np.ndarray:
    """(H, W, 3) float RGB in [0, 1]."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise InputError(f"image {str(path)!r} does not exist")
    try:
        with Image.open(path) as image:
            return np.asarray(image.convert("RGB"), dtype=float) / 255.0
    except (UnidentifiedImageError, OSError) as exc:
        raise InputError(f"could not read image {str(path)!r}: {exc}".splitlines()[0]) from None


def marker_pixels(rgb: np.ndarray, colour: MarkerColour = MarkerColour()) -> np.ndarray:
    """(H, W) bool pixels of the marker colour."""
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(rgb)
    hue = hsv[..., 0] * 360
    lo, hi = colour.hue_deg
    in_hue = (hue >= lo) & (hue <= hi) if lo <= hi else (hue >= lo) | (hue <= hi)
    return in_hue & (hsv[..., 1] >= colour.min_saturation) & (hsv[..., 2] >= colour.min_value)


def image_coverage(before: str | Path, after: str | Path, mask: str | Path | None = None,
                   colour: MarkerColour = MarkerColour()) -> dict:
    """Coverage from a before and an after photo; ``mask`` (white = object) limits the count."""
    first, second = read_image(before), read_image(after)
    if first.shape != second.shape:
        raise InputError(f"the before and after images differ in size ({first.shape[1]}x{first.shape[0]} vs "
                         f"{second.shape[1]}x{second.shape[0]}); use aligned photos from the same camera")
    inside = np.ones(first.shape[:2], dtype=bool)
    if mask is not None:
        inside = read_image(mask).mean(axis=2) > 0.5
        if inside.shape != first.shape[:2]:
            raise InputError("the mask must have the size of the photos")
        if not inside.any():
            raise InputError("the mask is empty: the object must be white on black")
    n_before = int((marker_pixels(first, colour) & inside).sum())
    n_after = int((marker_pixels(second, colour) & inside).sum())
    if n_before == 0:
        raise InputError("no marker pixels on the object in the before image; check the image, the mask or "
                         "the colour thresholds (--hue, --min-saturation, --min-value)")
    return {"coverage_percent": round((1 - n_after / n_before) * 100, 4), "n_before": n_before, "n_after": n_after,
            "object_pixels": int(inside.sum())}


def clean_from_photo(record: dict, photo: str | Path, colour: MarkerColour = MarkerColour(),
                     intrinsics=None) -> tuple[np.ndarray, dict]:
    """Which of a scan plan's cloud points an after photo shows clean: (N,) bool, and counts.

    The photo is taken by the scan's sensor from where it scanned (a colour image registered to the
    depth image). Each cloud point goes back into the sensor's frame (the plan's ``scan_to_dish``
    undone) and onto the photo through the pinhole ``intrinsics`` (default: those of the depth image
    the plan was made from); a point whose pixel shows the marker colour is dirty, and so is one
    outside the photo (nothing says it is clean).
    """
    from sponge.perception.depth_image import project

    source = record.get("dish", {}).get("source", {})
    if "scan_to_dish" not in source:
        raise InputError("a photo can say what is clean only on a plan made from a scan (sponge plan --cloud): this "
                         "plan's cloud was not seen by a real sensor")
    if any(source.get("camera_position", [0.0, 0.0, 0.0])):
        raise InputError("the plan's scan was not in its sensor's frame (it was planned with --camera-pos), so its "
                         "points cannot be put onto the sensor's photo; scan in the sensor's frame")
    if intrinsics is None:
        if "depth_image" not in source:
            raise InputError("the plan was made from a point file, which records no camera intrinsics: give the "
                             "photo's with --photo-intrinsics fx,fy,cx,cy")
        intrinsics = source["depth_image"]["intrinsics"]
    rgb = read_image(photo)
    points = np.asarray(record["cloud"]["points"], dtype=float)
    to_scan = np.linalg.inv(np.asarray(source["scan_to_dish"], dtype=float))
    in_sensor = points @ to_scan[:3, :3].T + to_scan[:3, 3]
    u, v = project(in_sensor, intrinsics)
    height, width = rgb.shape[:2]
    seen = (in_sensor[:, 2] > 0) & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    marker = marker_pixels(rgb, colour)
    clean = np.zeros(len(points), dtype=bool)
    clean[seen] = ~marker[v[seen], u[seen]]
    counts = {"points": len(points), "clean": int(clean.sum()), "marked": int((seen & ~clean).sum()),
              "outside_photo": int((~seen).sum())}
    if counts["outside_photo"] == len(points):
        raise InputError(f"no point of the plan's cloud falls inside the {width}x{height} photo: is it the scan's "
                         "sensor's, at the depth image's resolution and intrinsics?")
    return clean, counts
