"""The naive baseline: a rigid sponge touches what lies inside its footprint, on the tangent plane."""

from __future__ import annotations

import numpy as np

from sponge.model.base import ContactModel
from sponge.perception.camera import PointCloud
from sponge.sim.frames import tool_rotation
from sponge.sim.sponge_body import SpongeSpec


class RigidFootprint(ContactModel):
    """Points inside the sponge's rectangle projected along the normal, within ``band`` of the plane.

    Args:
        sponge: Gives the footprint (length x width).
        band: Half thickness of the slab around the tangent plane that counts as touching (m).
    """

    name = "rigid"

    def __init__(self, sponge: SpongeSpec = SpongeSpec(), band: float = 0.003):
        self.sponge = sponge
        self.half = np.asarray(sponge.size[:2]) / 2
        self.band = band

    def predict(self, cloud: PointCloud, indices, yaws) -> np.ndarray:
        out = np.zeros((len(indices), len(cloud)), dtype=np.float32)
        for k, (index, yaw) in enumerate(zip(indices, yaws)):
            rotation = tool_rotation(cloud.normals[index], yaw)
            local = (cloud.points - cloud.points[index]) @ rotation
            inside = np.all(np.abs(local[:, :2]) <= self.half, axis=1) & (np.abs(local[:, 2]) <= self.band)
            out[k] = inside
        return out
