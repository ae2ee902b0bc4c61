"""The oracle: the physics itself, pressing at every candidate (slow; the upper bound of a model)."""

from __future__ import annotations

import numpy as np

from sponge.geometry.dishes import Dish
from sponge.model.base import ContactModel
from sponge.perception.camera import PointCloud
from sponge.sim.labels import LabelRule
from sponge.sim.press import PressSpec, press
from sponge.sim.scene import PressScene, SimSpec
from sponge.sim.sponge_body import SpongeSpec


class SimulatedContact(ContactModel):
    """Runs one press per candidate on ``dish``; failed presses predict no contact."""

    name = "oracle"

    def __init__(self, dish: Dish, sponge: SpongeSpec = SpongeSpec(), sim: SimSpec = SimSpec(),
                 spec: PressSpec = PressSpec(), rule: LabelRule = LabelRule()):
        self.sponge = sponge
        self.scene = PressScene(dish, sponge, sim)
        self.spec, self.rule = spec, rule
        self.failures: list[str] = []

    def predict(self, cloud: PointCloud, indices, yaws) -> np.ndarray:
        out = np.zeros((len(indices), len(cloud)), dtype=np.float32)
        for k, (index, yaw) in enumerate(zip(indices, yaws)):
            result = press(self.scene, cloud, int(index), float(yaw), self.spec, self.rule)
            out[k] = result.contact
            if not result.converged:
                self.failures.append(result.failure)
        return out
