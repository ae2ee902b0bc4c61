"""The PointNet segmentation network of Qi et al. (CVPR 2017), which the SPONGE paper's model is.

Its layers as in the PointNet paper's segmentation network (its Fig. 2) and in the common PyTorch
implementation of it (pointnet.pytorch's ``PointNetDenseCls`` with the feature transform): an input
transform (a T-Net: shared MLP 64-128-1024, max-pool, 512-256, a 3 x 3 matrix applied to the
points' xyz), a shared MLP 64-64, a feature transform (the same T-Net giving a 64 x 64 matrix), a
shared MLP 64-128-1024 and a max-pool to the cloud's 1024-d global feature, then per point its 64-d
feature beside the global one through a shared MLP 512-256-128 and one logit (the figure draws one
more 128-wide layer before the scores). Batch norm after every layer but the last, and the feature
transform kept near orthogonal by 0.001 ||I - A A^T||^2 in the loss, as there. The extra input
channels (normal, contact sin/cos) enter the input transform's T-Net and pass the 3 x 3 matrix
unchanged, as in implementations with normals (Pointnet_Pointnet2_pytorch).

For inference the batch norms fold into their linear layers (``fold_batch_norms``), and the
global part of the first segmentation layer is computed once per cloud, not per point.
"""

from __future__ import annotations

import torch
from torch import nn

from sponge.model.heightmap import fuse_batch_norms

FEATURE_TRANSFORM_WEIGHT = 0.001


def _unit(fan_in: int, fan_out: int) -> nn.Sequential:
    """Linear, batch norm, ReLU (the norm over the valid points, ``_run``)."""
    return nn.Sequential(nn.Linear(fan_in, fan_out), nn.BatchNorm1d(fan_out), nn.ReLU())


def _normed(norm: nn.Module, h: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """A batch norm (or the identity it was folded into) on (B, P, C); training statistics over ``mask``."""
    if not isinstance(norm, nn.BatchNorm1d):
        return h
    if norm.training and mask is not None and not bool(mask.all()):
        out = torch.zeros_like(h)
        out[mask] = norm(h[mask])
        return out
    return norm(h.reshape(-1, h.shape[-1])).reshape(h.shape)


def _run(unit: nn.Sequential, x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """One ``_unit`` on (B, P, C) per-point features."""
    return unit[2](_normed(unit[1], unit[0](x), mask))


def _shared(x: torch.Tensor, mask: torch.Tensor | None, units) -> torch.Tensor:
    for unit in units:
        x = _run(unit, x, mask)
    return x


def _max_pool(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, C) max over each cloud's valid points."""
    return x.masked_fill(~mask[..., None], -torch.inf).amax(dim=1)


class TNet(nn.Module):
    """A k x k transform predicted from the points: shared MLP 64-128-1024, max-pool, FC 512-256-k^2."""

    def __init__(self, in_dim: int, k: int):
        super().__init__()
        self.k = k
        self.points = nn.ModuleList([_unit(in_dim, 64), _unit(64, 128), _unit(128, 1024)])
        self.fc = nn.ModuleList([_unit(1024, 512), _unit(512, 256)])
        self.out = nn.Linear(256, k * k)
        nn.init.zeros_(self.out.weight)  # starts as the identity
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        g = _max_pool(_shared(x, mask, self.points), mask)
        for unit in self.fc:
            g = _run(unit, g[:, None], None)[:, 0]
        eye = torch.eye(self.k, dtype=g.dtype, device=g.device)
        return self.out(g).view(-1, self.k, self.k) + eye


class PaperPointNet(nn.Module):
    """Qi et al.'s PointNet segmentation network with one logit per point.

    Input (B, P, C) features whose first three are xyz and a (B, P) bool mask; output (B, P) logits.
    """

    def __init__(self, in_dim: int):
        super().__init__()
        self.input_transform = TNet(in_dim, 3)
        self.mlp1 = nn.ModuleList([_unit(in_dim, 64), _unit(64, 64)])
        self.feature_transform = TNet(64, 64)
        self.mlp2 = nn.ModuleList([_unit(64, 64), _unit(64, 128), _unit(128, 1024)])
        # The first segmentation layer on [point feature (64), global feature (1024)], as two products.
        self.seg_point = nn.Linear(64, 512)
        self.seg_global = nn.Linear(1024, 512, bias=False)
        self.seg_norm = nn.BatchNorm1d(512)
        self.seg = nn.ModuleList([_unit(512, 256), _unit(256, 128)])
        self.head = nn.Linear(128, 1)
        self._feature_matrix = None

    def forward(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        turn = self.input_transform(features, mask)
        x = torch.cat([features[..., :3] @ turn, features[..., 3:]], dim=-1)
        x = _shared(x, mask, self.mlp1)
        matrix = self.feature_transform(x, mask)
        point = x @ matrix
        self._feature_matrix = matrix if self.training else None
        pooled = _max_pool(_shared(point, mask, self.mlp2), mask)
        h = self.seg_point(point) + self.seg_global(pooled)[:, None]
        h = torch.relu(_normed(self.seg_norm, h, mask))
        return self.head(_shared(h, mask, self.seg)).squeeze(-1)

    def train(self, mode: bool = True) -> "PaperPointNet":
        self._feature_matrix = None  # holds the last training forward's graph
        return super().train(mode)

    def regularisation(self) -> torch.Tensor:
        """The feature transform's distance from orthogonal, weighted, for the last training forward."""
        a = self._feature_matrix
        eye = torch.eye(a.shape[-1], dtype=a.dtype, device=a.device)
        return FEATURE_TRANSFORM_WEIGHT * ((eye - a @ a.transpose(1, 2)) ** 2).sum(dim=(1, 2)).mean()

    def fold_batch_norms(self) -> "PaperPointNet":
        """This net with every batch norm folded into the linear layer before it (inference only)."""
        fuse_batch_norms(self)
        # seg_point + seg_global feed one norm: scale both, the shift goes into seg_point's bias.
        norm = self.seg_norm
        if isinstance(norm, nn.BatchNorm1d):
            scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
            with torch.no_grad():
                self.seg_global.weight.mul_(scale[:, None])
                self.seg_point.weight.mul_(scale[:, None])
                self.seg_point.bias.copy_((self.seg_point.bias - norm.running_mean) * scale + norm.bias)
            self.seg_norm = nn.Identity()
        return self
