"""Candidate presses: (point, yaw) pairs spread over the cloud, kept only where the sponge fits."""

from __future__ import annotations

import dataclasses

import numpy as np

from sponge.perception.camera import PointCloud
from sponge.sim.frames import in_frames, tool_rotation, tool_rotations
from sponge.sim.press import PressSpec, footprint_half_extents, free_start
from sponge.sim.sponge_body import SpongeSpec

# Four orientations cover the sponge's half-turn symmetry evenly (yaw and yaw + 180 deg are one press).
DEFAULT_YAWS_DEG = (-45.0, 0.0, 45.0, 90.0)


@dataclasses.dataclass(frozen=True)
class Candidates:
    """M candidate presses: cloud indices and yaws (radians)."""

    indices: np.ndarray
    yaws: np.ndarray

    def __len__(self) -> int:
        return len(self.indices)

    def extended(self, indices, yaws) -> Candidates:
        return Candidates(np.concatenate([self.indices, indices]).astype(int),
                          np.concatenate([self.yaws, yaws]).astype(float))


def farthest_points(points: np.ndarray, count: int, seed: int = 0) -> np.ndarray:
    """Indices of ``count`` points spread by farthest-point sampling, from a seeded first point."""
    count = min(count, len(points))
    chosen = np.empty(count, dtype=int)
    chosen[0] = np.random.default_rng(seed).integers(len(points))
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    for k in range(1, count):
        chosen[k] = int(np.argmax(distance))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[k]], axis=1))
    return chosen


def spread_out(points: np.ndarray, indices, spacing: float) -> np.ndarray:
    """A subset of ``indices``, in order, such that every one of them lies within ``spacing`` of a kept one."""
    kept, left = [], np.asarray(indices, dtype=int)
    while len(left):
        kept.append(left[0])
        left = left[np.linalg.norm(points[left] - points[left[0]], axis=1) > spacing]
    return np.array(kept, dtype=int)


def fits(cloud: PointCloud, index: int, yaw: float, sponge: SpongeSpec = SpongeSpec(),
         spec: PressSpec = PressSpec()) -> bool:
    """Whether the sponge can be laid down near the point: the physics' free-start test, on the cloud.

    Presses that fail it are the ones the simulator reports as "blocked" (no room for the sponge at
    a steep wall); the cloud stands in for the surface the camera sees.
    """
    rotation = tool_rotation(cloud.normals[index], yaw)
    local = (cloud.points - cloud.points[index]) @ rotation
    return free_start(local, sponge.size, spec) is not None


def make_candidates(cloud: PointCloud, centres: int = 128, yaws_deg=DEFAULT_YAWS_DEG,
                    sponge: SpongeSpec = SpongeSpec(), spec: PressSpec = PressSpec(), seed: int = 0) -> Candidates:
    """``centres`` farthest-point-sampled points times every yaw, without the presses that do not fit."""
    return candidates_at(cloud, farthest_points(cloud.points, centres, seed), yaws_deg, sponge, spec)


def candidates_at(cloud: PointCloud, indices, yaws_deg=DEFAULT_YAWS_DEG, sponge: SpongeSpec = SpongeSpec(),
                  spec: PressSpec = PressSpec()) -> Candidates:
    """Every yaw at each of ``indices``, without the presses that do not fit (``fits``, many at once)."""
    centres, yaws_rad = np.asarray(indices, dtype=int), np.radians(np.asarray(yaws_deg, dtype=float))
    indices, yaws = np.repeat(centres, len(yaws_rad)), np.tile(yaws_rad, len(centres))
    kept = np.zeros(len(indices), dtype=bool)
    points = cloud.points.astype(float)
    half = footprint_half_extents(sponge.size)
    for begin in range(0, len(indices), 64):
        block = slice(begin, begin + 64)
        rotations = tool_rotations(cloud.normals[indices[block]], yaws[block])
        # (B, N, 3) tool-frame points, each less its press's contact point.
        local = in_frames(points, rotations)
        local = (local - local[indices[block], np.arange(len(rotations))][None]).transpose(1, 0, 2)
        # Only the points under the footprint matter to ``free_start``: pick those for all at once.
        under = (np.abs(local[..., 0]) <= half[0]) & (np.abs(local[..., 1]) <= half[1])
        kept[block] = [free_start(patch[inside], sponge.size, spec) is not None for patch, inside in zip(local, under)]
    return Candidates(indices[kept], yaws[kept])
