"""The contact-model interface and the metrics every model is judged by."""

from __future__ import annotations

import abc

import numpy as np

from sponge.exceptions import InputError
from sponge.perception.camera import PointCloud
from sponge.sim.sponge_body import SpongeSpec


class ContactModel(abc.ABC):
    """Predicts contact maps. Subclasses set ``name`` and implement ``predict``.

    ``sponge`` is the sponge whose contacts it predicts: plans made with the model press with it.
    ``spacing_range`` (m: lowest, highest) is the point spacing of the clouds it was made for: plans
    give it clouds in that range (``perception.density``; ``None``: any).
    """

    name: str = "model"
    threshold: float = 0.5
    sponge: SpongeSpec = SpongeSpec()
    spacing_range: tuple[float, float] | None = None

    @abc.abstractmethod
    def predict(self, cloud: PointCloud, indices: np.ndarray, yaws: np.ndarray) -> np.ndarray:
        """Contact probabilities.

        Args:
            cloud: The dish as the camera sees it (N points).
            indices: (K,) int cloud indices of the contact points.
            yaws: (K,) float yaws in radians.

        Returns:
            (K, N) float in [0, 1].
        """

    def predict_maps(self, cloud: PointCloud, indices, yaws) -> np.ndarray:
        """(K, N) bool contact maps (probabilities above the model's threshold)."""
        return self.predict(cloud, np.asarray(indices), np.asarray(yaws, dtype=float)) >= self.threshold


def require_sponge(model: ContactModel, size, what: str, advice: str) -> None:
    """Refuse ``model`` (``what`` names it in the message) unless it was trained for a sponge of ``size``."""
    if tuple(model.sponge.size) != tuple(size):
        raise InputError(f"{what} was trained for a sponge of {list(model.sponge.size)} m, the dataset's "
                         f"sponge is {list(size)} m; {advice}")


def contact_metrics(predicted: np.ndarray, truth: np.ndarray) -> dict:
    """Precision, recall, F1 and IoU over all (press, point) cells (micro-averaged).

    Args:
        predicted, truth: (K, N) bool.
    """
    predicted, truth = np.asarray(predicted, bool), np.asarray(truth, bool)
    tp = int((predicted & truth).sum())
    fp = int((predicted & ~truth).sum())
    fn = int((~predicted & truth).sum())
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    iou = tp / (tp + fp + fn) if tp + fp + fn else 1.0
    return {"precision": precision, "recall": recall, "f1": f1, "iou": iou, "maps": int(len(truth))}
