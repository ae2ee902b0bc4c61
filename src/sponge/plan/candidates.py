"""Candidate presses: (point, yaw) pairs spread over the cloud, kept only where the sponge fits."""

from __future__ import annotations

import dataclasses

import numpy as np

from sponge.perception.camera import PointCloud
from sponge.sim.frames import tool_rotation
from sponge.sim.press import PressSpec, free_start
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
    """Every yaw at each of ``indices``, without the presses that do not fit."""
    pairs = [(int(i), np.radians(y)) for i in indices for y in yaws_deg]
    kept = [(i, y) for i, y in pairs if fits(cloud, i, y, sponge, spec)]
    if not kept:
        return Candidates(np.zeros(0, dtype=int), np.zeros(0))
    idx, yaws = zip(*kept)
    return Candidates(np.array(idx, dtype=int), np.array(yaws, dtype=float))
