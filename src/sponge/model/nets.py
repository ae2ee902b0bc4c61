"""The learned contact models: the paper's whole-cloud PointNet and our local-patch models.

- ``paper``: a PointNet segmentation network on every cloud point with xyz (zero-mean), normal, and
  [sin yaw, cos yaw] at the contact point ([0, 0] elsewhere), as in the SPONGE paper: Qi et al.'s
  network (``model/paper_pointnet.py``) or, for models trained before it, the compact
  ``PointNetSeg``. It sees where the dish stands.
- ``local``: the patch around the contact point in the tool frame (z along the contact normal, x
  along the sponge's long side at the yaw), invariant to where the dish stands and how it is turned,
  with one of two backbones:
  - ``heightmap`` (default, ``model/heightmap.py``): the patch as a height map through a U-Net.
  - ``pointnet``: the points within ``radius``, at most ``max_points`` of them (a fixed subsample;
    the others take the prediction of their nearest sampled neighbour), as features that a half
    turn of the symmetric sponge leaves alone, through the same PointNet as the paper model.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree
from torch import nn

from sponge.exceptions import InputError
from sponge.model.base import ContactModel
from sponge.model.heightmap import REACH, SYMMETRIES, HeightmapNet, fuse_batch_norms, patch_batch, patch_tree
from sponge.model.paper_pointnet import PaperPointNet
from sponge.perception.camera import PointCloud
from sponge.sim.frames import tool_rotation
from sponge.sim.sponge_body import SpongeSpec

ARCHS = ("local", "paper")
BACKBONES = ("heightmap", "pointnet")
PAPER_NETS = ("qi", "compact")
# Fewer batches than this run one after the other: the threads side by side cost their start and
# PyTorch's thread count set in each (which clears oneDNN's cache); with two batches side by side
# the paper planner's steps of about 50 maps made its plan of the built-in bowl 12 -> 17 s.
SIDE_BY_SIDE_BATCHES = 4


class _Join(nn.Module):
    """Linear([point, pooled]) without building the concatenation: W_p point + W_g pooled + b.

    The pooled (global) feature is the same for every point of a patch, so its product is computed
    once per patch and broadcast, which saves most of the memory traffic of a PointNet head.
    """

    def __init__(self, width: int, global_dim: int, out: int):
        super().__init__()
        self.point = nn.Linear(width, out)
        self.pooled = nn.Linear(global_dim, out, bias=False)

    def forward(self, point: torch.Tensor, pooled: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.point(point) + self.pooled(pooled))


class PointNetSeg(nn.Module):
    """Per-point logits from per-point features, with masked global max-pools for context.

    ``stages`` rounds of (lift to a global feature, max-pool, mix it back into every point): the
    second round lets each point see the patch as the first round described it.
    Input (B, P, C) features and (B, P) bool mask; output (B, P) logits.
    """

    def __init__(self, in_dim: int, width: int = 64, global_dim: int = 128, stages: int = 2):
        super().__init__()
        self.local = nn.Sequential(nn.Linear(in_dim, width), nn.ReLU(), nn.Linear(width, width), nn.ReLU())
        self.lifts = nn.ModuleList(
            nn.Sequential(nn.Linear(width, 2 * width), nn.ReLU(), nn.Linear(2 * width, global_dim))
            for _ in range(stages))
        self.mixes = nn.ModuleList(_Join(width, global_dim, width) for _ in range(stages - 1))
        self.join = _Join(width, global_dim, 2 * width)
        self.head = nn.Sequential(nn.Linear(2 * width, width), nn.ReLU(), nn.Linear(width, 1))

    def forward(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        point = self.local(features)
        for stage, lift in enumerate(self.lifts):
            # ReLU after the max-pool: max and ReLU commute, and the pooled tensor is tiny.
            pooled = torch.relu(lift(point).masked_fill(~mask[..., None], -1e4).amax(dim=1, keepdim=True))
            if stage < len(self.mixes):
                point = self.mixes[stage](point, pooled)
        return self.head(self.join(point, pooled)).squeeze(-1)


@dataclasses.dataclass(frozen=True)
class NetConfig:
    """Architecture and input settings of a learned model (stored in its model card)."""

    arch: str = "local"
    backbone: str = "heightmap"  # local: "heightmap" (model/heightmap.py) or "pointnet"
    width: int = 96
    global_dim: int = 256
    radius: float = 0.088  # local: sponge half diagonal (6.8 cm) + 2 cm
    max_points: int = 1024  # local: points per patch
    stages: int = 2
    threshold: float = 0.5
    grid: int = 33  # heightmap: cells per side (odd: the contact point is a cell centre)
    cell: float = 0.005  # heightmap: cell size (m); the patch is grid * cell wide
    grid_width: int = 16  # heightmap: channels of the first U-Net level
    symmetry: str = "average"  # heightmap: how the sponge's symmetry is built in (model/heightmap.py)
    coord_scale: float = 0.1  # paper: centred xyz are divided by this (m) so inputs are of order one
    # paper: "qi", Qi et al.'s segmentation network (model/paper_pointnet.py), what the paper used;
    # "compact", ``PointNetSeg`` at ``width`` / ``global_dim`` (the paper model until 2026-12-25).
    paper_net: str = "qi"
    reach: tuple = REACH  # heightmap: the tool-frame box whose points are scored (model/heightmap.py)

    def __post_init__(self):
        object.__setattr__(self, "reach", tuple(float(v) for v in self.reach))  # JSON gives a list back

    def for_sponge(self, size) -> "NetConfig":
        """This configuration for a sponge of ``size`` (m): the same for the default sponge; otherwise
        the scored box grows or shrinks with the sponge's sides, the patch keeps the default's 14.5 mm
        of context beyond it, and the PointNet's radius follows the sponge's half diagonal."""
        default = np.asarray(SpongeSpec().size[:2])
        change = (np.asarray(size[:2], dtype=float) - default) / 2
        if not change.any():
            return self
        reach = (REACH[0] + change[0], REACH[1] + change[1], REACH[2])
        context = NetConfig.grid * NetConfig.cell / 2 - REACH[0]
        grid = int(np.ceil(2 * (max(reach[:2]) + context) / self.cell - 1e-9))
        radius = self.radius + (np.hypot(*size[:2]) - np.hypot(*default)) / 2
        return dataclasses.replace(self, reach=reach, grid=grid + 1 - grid % 2, radius=float(radius))

    @property
    def heightmap(self) -> bool:
        return self.arch == "local" and self.backbone == "heightmap"

    @property
    def predict_batch(self) -> int:
        """Maps per forward pass in ``predict``: where each net ran fastest on two cores (``benchmarks/predict.py``).

        Smaller batches keep the activations in cache: the paper model's whole-cloud PointNet is
        2.5x faster two maps at a time than 64.
        """
        if self.heightmap:
            return 32
        return 8 if self.arch == "local" else 2

    @property
    def in_dim(self) -> int:
        if self.heightmap:
            return 7
        return 12 if self.arch == "local" else 8


def _subsample(count: int, keep: int) -> np.ndarray:
    """A fixed subset of ``keep`` positions out of ``count`` (same for the same counts, any pose)."""
    return np.sort(np.random.default_rng(count).permutation(count)[:keep])


def local_inputs(cloud_points, cloud_normals, index: int, yaw: float, config: NetConfig):
    """Features of one local patch.

    Returns:
        features: (P, 12) float32 half-turn invariant features of the tool-frame xyz / radius and normal.
        sampled: (P,) int cloud indices of the sampled points (P <= max_points).
        crop: (M,) int cloud indices of every point within the radius.
    """
    rotation = tool_rotation(cloud_normals[index], yaw)
    local = (cloud_points - cloud_points[index]) @ rotation
    crop = np.flatnonzero(np.linalg.norm(local, axis=1) < config.radius)
    sampled = crop[_subsample(len(crop), config.max_points)] if len(crop) > config.max_points else crop
    return half_turn_invariant(local[sampled] / config.radius, cloud_normals[sampled] @ rotation), sampled, crop, local


def half_turn_invariant(xyz: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(P, 12) float32 features that do not change when the tool turns half a turn about its z axis.

    The sponge is symmetric under that turn, so yaw and yaw + 180 degrees are the same press, and
    (x, y, nx, ny) -> (-x, -y, -nx, -ny) must not change the prediction. The even features (z, nz) and
    all pairwise products of the odd ones (x, y, nx, ny) are invariant and lose nothing else.
    """
    odd = np.stack([xyz[:, 0], xyz[:, 1], normals[:, 0], normals[:, 1]], axis=1)
    i, j = np.triu_indices(4)
    products = odd[:, i] * odd[:, j]
    return np.concatenate([xyz[:, 2:3], normals[:, 2:3], products], axis=1).astype(np.float32)


def paper_inputs(cloud_points, cloud_normals, index: int, yaw: float, coord_scale: float = 1.0) -> np.ndarray:
    """(N, 8) float32 features of the paper model: zero-mean xyz / ``coord_scale``, normal, contact sin/cos."""
    contact = np.zeros((len(cloud_points), 2))
    contact[index] = [np.sin(yaw), np.cos(yaw)]
    centred = (cloud_points - cloud_points.mean(axis=0)) / coord_scale
    return np.concatenate([centred, cloud_normals, contact], axis=1).astype(np.float32)


def native_bf16() -> bool:
    """Whether this CPU multiplies bfloat16 in hardware (AMX or AVX512-BF16).

    Where it does, inference in bfloat16 runs about 2.5x faster than float32 and changes the
    predicted probabilities by 1e-4 on average (``BENCHMARKS.md``); elsewhere bfloat16 is emulated and
    slower, so float32 stays. ``SPONGE_PRECISION=fp32`` or ``bf16`` overrides the choice.
    """
    forced = os.environ.get("SPONGE_PRECISION", "").lower()
    if forced in ("fp32", "bf16"):
        return forced == "bf16"
    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in probes)


class LearnedContact(ContactModel):
    """A trained network (``PointNetSeg``, ``PaperPointNet`` or ``HeightmapNet``) behind the contact-model interface.

    Args:
        bf16: Run inference in bfloat16 (default: where the CPU does it in hardware).
    """

    def __init__(self, net: nn.Module, config: NetConfig, card: dict | None = None, bf16: bool | None = None):
        self.net = net.eval()
        # What predicts: the same net with its batch norms folded into the convolutions (``self.net``
        # stays as trained, for saving).
        self.inference_net = self.net
        if config.heightmap:
            self.inference_net = fuse_batch_norms(copy.deepcopy(self.net))
        elif isinstance(self.net, PaperPointNet):
            self.inference_net = copy.deepcopy(self.net).fold_batch_norms()
        self.config = config
        self.card = card or {}
        self.name = config.arch
        self.threshold = config.threshold
        self.bf16 = native_bf16() if bf16 is None else bf16
        # Trained on a dataset of one sponge (cards from before sponges other than the default: that one).
        self.sponge = SpongeSpec.from_dict(self.card["sponge"]) if "sponge" in self.card else SpongeSpec()
        # Its training clouds' point spacing (cards from before it was recorded: any).
        spacing = self.card.get("cloud_spacing_m")
        self.spacing_range = (spacing["min"], spacing["max"]) if spacing else None

    def _probabilities(self, features: np.ndarray, mask: np.ndarray) -> np.ndarray:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            logits = self.inference_net(torch.from_numpy(features), torch.from_numpy(mask))
        return torch.sigmoid(logits.float()).numpy()

    def predict(self, cloud: PointCloud, indices, yaws, batch: int | None = None) -> np.ndarray:
        """(K, N) contact probabilities, ``batch`` maps at a time (default: ``NetConfig.predict_batch``).

        With several of PyTorch's threads and at least ``SIDE_BY_SIDE_BATCHES`` batches, the batches
        run side by side, one thread each: 1.2x the maps per second of one batch at a time on all
        threads, whose small convolutions leave the cores waiting on each other and on the patches'
        numpy work (``BENCHMARKS.md``); each map's numbers are the same either way.
        """
        indices, yaws = np.asarray(indices, dtype=int), np.asarray(yaws, dtype=float)
        batch = batch or self.config.predict_batch
        out = np.zeros((len(indices), len(cloud)), dtype=np.float32)
        chunks = [range(start, min(start + batch, len(indices))) for start in range(0, len(indices), batch)]
        tree = patch_tree(cloud.points, self.net.half_width) if self.config.heightmap and len(indices) else None
        threads = torch.get_num_threads()
        if threads < 2 or len(chunks) < SIDE_BY_SIDE_BATCHES:
            for chunk in chunks:
                self._predict_chunk(cloud, indices, yaws, chunk, out, tree)
            return out

        def work(chunk):
            # Per batch, not once per worker (a pool initializer): 1.09x faster, median of seven alternating
            # runs, six of them faster (why was not found).
            torch.set_num_threads(1)
            self._predict_chunk(cloud, indices, yaws, chunk, out, tree)

        try:
            with ThreadPoolExecutor(min(threads, len(chunks))) as pool:
                list(pool.map(work, chunks))
        finally:
            torch.set_num_threads(threads)  # PyTorch's count is process-wide
        return out

    @torch.no_grad()  # grad mode is per thread: here, in the thread that runs the batch
    def _predict_chunk(self, cloud: PointCloud, indices, yaws, chunk: range, out: np.ndarray, tree=None) -> None:
        """The maps of ``chunk`` (positions in ``indices``) into their rows of ``out`` (``tree``: ``patch_tree``)."""
        if self.config.heightmap:
            feats, mask, crops = patch_batch(cloud.points, cloud.normals, indices[chunk], yaws[chunk],
                                             self.net.half_width, self.config.reach, tree)
            probs = self._probabilities(feats, mask)
            for row, (k, crop) in enumerate(zip(chunk, crops)):
                out[k, crop] = probs[row, : len(crop)]
            return
        if self.config.arch == "paper":
            scale = self.config.coord_scale
            feats = np.stack([paper_inputs(cloud.points, cloud.normals, indices[k], yaws[k], scale) for k in chunk])
            mask = np.ones(feats.shape[:2], dtype=bool)
            out[chunk.start:chunk.stop] = self._probabilities(feats, mask)
            return
        patches = [local_inputs(cloud.points, cloud.normals, indices[k], yaws[k], self.config) for k in chunk]
        width = max(len(p[1]) for p in patches)
        feats = np.zeros((len(patches), width, self.config.in_dim), dtype=np.float32)
        mask = np.zeros((len(patches), width), dtype=bool)
        for row, (f, sampled, _, _) in enumerate(patches):
            feats[row, : len(sampled)] = f
            mask[row, : len(sampled)] = True
        probs = self._probabilities(feats, mask)
        for row, (k, (_, sampled, crop, local)) in enumerate(zip(chunk, patches)):
            out[k, sampled] = probs[row, : len(sampled)]
            if len(crop) > len(sampled):  # the rest of the patch: nearest sampled neighbour
                rest = np.setdiff1d(crop, sampled, assume_unique=True)
                _, nearest = cKDTree(local[sampled]).query(local[rest])
                out[k, rest] = probs[row, nearest]

    def save(self, folder: str | Path, card: dict) -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        torch.save(self.net.state_dict(), folder / "model.pt")
        card = {**card, "net": dataclasses.asdict(self.config)}
        (folder / "card.json").write_text(json.dumps(card, indent=2, sort_keys=True))


def build_net(config: NetConfig, seed: int = 0) -> nn.Module:
    if config.arch not in ARCHS:
        raise InputError(f"unknown architecture {config.arch!r}; use one of {', '.join(ARCHS)}")
    if config.backbone not in BACKBONES:
        raise InputError(f"unknown backbone {config.backbone!r}; use one of {', '.join(BACKBONES)}")
    if config.symmetry not in SYMMETRIES:
        raise InputError(f"unknown symmetry {config.symmetry!r}; use one of {', '.join(SYMMETRIES)}")
    if config.paper_net not in PAPER_NETS:
        raise InputError(f"unknown paper net {config.paper_net!r}; use one of {', '.join(PAPER_NETS)}")
    torch.manual_seed(seed)
    if config.heightmap:
        return HeightmapNet(config.grid, config.cell, config.grid_width, symmetry=config.symmetry)
    if config.arch == "paper" and config.paper_net == "qi":
        return PaperPointNet(config.in_dim)
    return PointNetSeg(config.in_dim, config.width, config.global_dim, config.stages)


DEFAULT_MODEL = Path(__file__).parent / "weights" / "local"


def load_model(folder: str | Path) -> LearnedContact:
    """Load a trained model folder (``model.pt`` + ``card.json``); "default" is the bundled model."""
    folder = DEFAULT_MODEL if str(folder) == "default" else Path(folder)
    card_path, weights = folder / "card.json", folder / "model.pt"
    if not card_path.is_file() or not weights.is_file():
        raise InputError(f"{str(folder)!r} is not a model folder (needs model.pt and card.json); "
                         "train one with 'sponge train' or use --model default")
    try:
        card = json.loads(card_path.read_text())
        # Cards from before the height map, the paper model's coordinate scale, the symmetry choice and
        # Qi et al.'s network:
        config = NetConfig(**{"backbone": "pointnet", "coord_scale": 1.0, "symmetry": "average",
                              "paper_net": "compact", **card["net"]})
        net = build_net(config)
        net.load_state_dict(torch.load(weights, weights_only=True))
    except (ValueError, KeyError, RuntimeError, TypeError) as exc:
        raise InputError(f"model in {str(folder)!r} could not be loaded: {str(exc).splitlines()[0]}") from None
    return LearnedContact(net, config, card)
