"""A contact model that answers with measured maps where a press has already been made."""

from __future__ import annotations

import numpy as np

from sponge.model.base import ContactModel
from sponge.perception.camera import PointCloud
from sponge.sim.frames import half_turn_yaw


class MeasuredWhereKnown(ContactModel):
    """``model``'s predictions, except for presses already made on this cloud: their measured maps.

    After a pass the physics (or a camera) has shown what each press really touched; planning the
    next pass with the prediction again would offer the same presses for points they did not clean.

    Args:
        model: The model for every other press.
        indices, yaws: (P,) the presses made (cloud index, yaw in radians as pressed).
        maps: (P, N) bool what each touched (all False for a press that failed).
    """

    def __init__(self, model: ContactModel, indices, yaws, maps):
        self.model = model
        self.name = model.name
        self.threshold = model.threshold
        maps = np.asarray(maps, dtype=bool)
        self._known = {press_key(i, y): m for i, y, m in zip(np.asarray(indices), np.asarray(yaws, dtype=float), maps)}

    def predict(self, cloud: PointCloud, indices: np.ndarray, yaws: np.ndarray) -> np.ndarray:
        probs = np.array(self.model.predict(cloud, indices, yaws), dtype=float)
        for row, (i, yaw) in enumerate(zip(indices, yaws)):
            known = self._known.get(press_key(i, yaw))
            if known is not None:
                probs[row] = known
        return probs


def press_key(index, yaw) -> tuple[int, float]:
    """A hashable name for the press at cloud point ``index`` turned by ``yaw`` (radians)."""
    # Yaws go through JSON and degree conversions: equal to the microradian (modulo a half turn) is
    # the same press.
    return int(index), round(float(half_turn_yaw(yaw)), 6)
