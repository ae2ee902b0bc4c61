"""Clouds as dense as a contact model's training clouds.

A cloud of N points spreads them over the dish's visible area, so a dish twice as wide gets points
twice as far apart at the same N, and a small one gets them closer. A learned model reads a
patch's shape off its points and breaks down once they lie much farther apart or much closer
together than in its training clouds (``BENCHMARKS.md``: F1 0.90-0.97 from 2.4 to 8 mm between
points, 0.39-0.82 beyond 9 mm and 0.82 at 1.8 mm). So a cloud gets as many more or fewer points
as bring its spacing into the model's range.
"""

from __future__ import annotations

import math
from typing import Callable

from sponge.perception.camera import PointCloud


def spacing(cloud: PointCloud) -> float:
    """The cloud's point spacing (m): the side of the visible area per point."""
    return math.sqrt(cloud.point_area)


def at_density(make_cloud: Callable[[int], PointCloud], n_points: int,
               spacing_range: tuple[float, float] | None) -> PointCloud:
    """``make_cloud(n_points)``, or ``make_cloud`` of another count where that one's spacing is out of range.

    ``make_cloud(n)`` thins the dish's view to ``n`` points (all of them where the source has fewer):
    ``View.cloud``, so that a second count costs a thinning, not another look or segmentation.
    The area per point is the visible area over the count, so the count that brings the spacing to
    the nearer end of ``spacing_range`` (m: lowest, highest) follows from the first cloud's. ``None``
    (a model that takes any density) keeps the first cloud, and so does a source that gave fewer
    points than asked and is still too sparse (compare ``spacing`` with the range).
    """
    cloud = make_cloud(n_points)
    if spacing_range is None:
        return cloud
    low, high = spacing_range
    now = spacing(cloud)
    if now > high:
        return cloud if len(cloud) < n_points else make_cloud(math.ceil(len(cloud) * (now / high) ** 2))
    if now < low:
        return make_cloud(max(1, math.floor(len(cloud) * (now / low) ** 2)))
    return cloud
