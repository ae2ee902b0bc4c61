"""The local model's height-map backbone: the patch as an image under the sponge, a small U-Net, a per-point head.

The sponge comes down along the contact normal, so what it meets is, to first order, a height field
over its tangent plane. The patch (tool frame, see ``local_patch``) is rasterised onto a square grid
of ``cell``-sized cells (per cell: occupancy, point count, highest / lowest / mean height, mean
normal); a U-Net turns that into a feature map whose receptive field spans the whole sponge; every
point reads the feature map at its (x, y) by bilinear interpolation and a small MLP combines it with
the point's own height, normal and height below its cell's top into a logit.

A PointNet sees the patch as a set and has to learn neighbourhoods from coordinates; convolutions
get them for free, which is what lifts the fit (``BENCHMARKS.md``), at a fraction of the PointNet's
multiply-adds per map.

The sponge is symmetric under a half turn about its normal, and under mirroring along either of its
sides. Two ways to make the prediction exactly invariant (``symmetry``):

- ``average``: the U-Net sees the patch both ways (as is and half turned) and every point averages
  what the two feature maps say at its place; the head reads only half-turn invariant combinations.
- ``canonical``: the patch is first mirrored into the one of its four mirror images whose first
  height moments along x and y are not negative, and the U-Net runs once, on that: half the work
  per map, and invariant to the mirrors too.

Only points within the sponge's reach are scored (``REACH`` for the default sponge, scaled with the
sponge's size otherwise: ``NetConfig.reach``); the rest of the patch is context.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial import cKDTree
from torch import nn

from sponge.sim.frames import in_frame_of_each, in_frames, tool_rotations

HEIGHT_SCALE = 0.04  # m: heights are divided by this before they enter the network
GRID_CHANNELS = 8  # occupied, count / 4, top, lowest and mean height, mean normal (x, y, z)
TURN_SIGN = (1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 1.0)  # what a half turn does to each channel
POINT_FEATURES = 13
# Only points inside this tool-frame box are scored; the rest of the patch is context. Every contact
# in the reference dataset lies within |x| < 6.3 cm, |y| < 5.2 cm, -0.7 cm < z (the sponge is 11.2 x
# 7.8 cm and bends about 1.2 cm beyond it); the box leaves 5-6 mm more. For the default sponge;
# ``NetConfig.for_sponge`` scales it for others.
REACH = (0.068, 0.058, -0.015)
SYMMETRIES = ("average", "canonical")


def local_patch(points, normals, index: int, yaw: float, half_width: float, reach=REACH):
    """Points of the square patch under the sponge, in the tool frame.

    Returns:
        features: (P, 7) float32: tool-frame xyz (m) and normal of every point with |x|, |y| and |z|
            below ``half_width``, and 1 where the point is within the sponge's ``reach`` (tool-frame
            |x|, |y| below its first two entries, z above its third), else 0.
        crop: (P,) int cloud indices of those points.
    """
    feats, mask, crops = patch_batch(points, normals, [index], [yaw], half_width, reach)
    return feats[0, : len(crops[0])], crops[0]


def patch_batch(cloud_points, cloud_normals, indices, yaws, half_width: float, reach=REACH, tree=None):
    """``local_patch`` for a batch of contacts, padded: (B, P, 7) features, (B, P) mask, crops.

    ``tree``: ``patch_tree(cloud_points, half_width)``, for a cloud much wider than a patch: only the
    points of a ball around each contact point that holds its patch are taken to its tool frame (the
    same features, to the bit).
    """
    indices = np.asarray(indices, dtype=int)
    rotations = tool_rotations(cloud_normals[indices], yaws).astype(np.float32)
    points, normals = cloud_points.astype(np.float32), cloud_normals.astype(np.float32)
    if tree is None:
        rows, cols, xyz = _inside_every_patch(points, indices, rotations, half_width)
    else:
        rows, cols, xyz = _inside_near_patches(points, indices, rotations, half_width, tree)
    counts = np.bincount(rows, minlength=len(rotations))
    slots = np.arange(len(rows)) - np.repeat(np.cumsum(counts) - counts, counts)
    feats = np.zeros((len(rotations), max(1, counts.max(initial=0)), 7), np.float32)
    kept = np.empty((len(rows), 7), np.float32)
    kept[:, :3] = xyz
    kept[:, 3:6] = in_frame_of_each(normals[cols], rotations[rows])
    kept[:, 6] = (np.abs(xyz[:, 0]) < reach[0]) & (np.abs(xyz[:, 1]) < reach[1]) & (xyz[:, 2] > reach[2])
    # Scatter through flat indices: numpy indexes by one array many times faster than by two.
    target = rows * feats.shape[1] + slots
    feats.reshape(-1, 7)[target] = kept
    mask = np.zeros(feats.shape[:2], bool)
    mask.reshape(-1)[target] = True
    return feats, mask, np.split(cols, np.cumsum(counts)[:-1])


def patch_tree(points: np.ndarray, half_width: float) -> cKDTree | None:
    """A KD-tree of a cloud much wider than a patch, for ``patch_batch`` (None: not worth it).

    Taking every point to every patch's frame costs the whole cloud per patch; the tree costs the
    points of a ball around each contact point (of radius sqrt(3) ``half_width``: the patch's cube
    fits in it) and the lookups. On the 2048-point built-in bowl the ball holds most of the cloud and
    the tree is 1.9x slower; on 38-42 cm dishes (3500-4500 points) the two are even; on a 90 x 60 cm
    basin (22834 points) the tree is 3.2x faster. So: where the cloud's footprint (its two longest
    sides) is over four times the ball's disc.
    """
    sides = np.sort(np.ptp(points, axis=0))
    return cKDTree(points) if sides[1] * sides[2] > 4 * np.pi * 3 * half_width ** 2 else None


def _inside(xyz: np.ndarray, half_width: float) -> np.ndarray:
    return (np.abs(xyz[..., 0]) < half_width) & (np.abs(xyz[..., 1]) < half_width) & (np.abs(xyz[..., 2]) < half_width)


def _inside_every_patch(points, indices, rotations, half_width):
    """(patch, point) pairs of the points inside each patch, patch by patch in cloud order, and their
    tool-frame xyz: every point taken to every patch's frame."""
    # (N, B, 3) points in every patch's tool frame, each less its patch's contact point (batched
    # 3 x 3 products and reductions over an axis of 3 are several times slower in numpy).
    local = in_frames(points, rotations)
    local -= local[indices, np.arange(len(indices))][None]
    rows, cols = np.nonzero(_inside(local, half_width).T)  # row-major: each patch in cloud order
    # Gather through flat indices: numpy indexes by one array many times faster than by two.
    return rows, cols, local.reshape(-1, 3)[cols * len(indices) + rows]


def _inside_near_patches(points, indices, rotations, half_width, tree):
    """``_inside_every_patch`` from the points of the ball around each contact point that holds its patch."""
    # The patch is a cube of half side ``half_width`` about the contact point: its corners are sqrt(3)
    # half sides away (a little more, so that rounding keeps every point the cube holds).
    near = tree.query_ball_point(tree.data[indices], half_width * np.sqrt(3) * (1 + 1e-6) + 1e-9,
                                 return_sorted=True)
    rows = np.repeat(np.arange(len(indices)), [len(n) for n in near])
    cols = np.concatenate([np.asarray(n, dtype=int) for n in near])
    xyz = in_frame_of_each(points[cols], rotations[rows])
    xyz -= in_frame_of_each(points[indices], rotations)[rows]
    inside = _inside(xyz, half_width)
    return rows[inside], cols[inside], xyz[inside]


def canonical_mirror(features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Each patch mirrored so that its first height moments along x and along y are not negative.

    Mirroring along x flips the sign of sum(x * z) and leaves sum(y * z) alone (and the other way
    round), so all four mirror images of a patch (half turn included) map to the same canonical one
    (a zero moment keeps its side as is). Near a zero moment a small change of the patch can flip
    the choice; training sees patches on both sides of that line.
    """
    z = features[..., 2] * mask
    moments = (features[..., :2] * z[..., None]).sum(dim=1)  # (B, 2)
    signs = torch.where(moments < 0, -1.0, 1.0).to(features.dtype)
    ones = torch.ones_like(signs[:, :1])
    flip = torch.cat([signs, ones, signs, ones, ones], dim=1)  # x, y, z, nx, ny, nz, reach
    return features * flip[:, None, :]


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride=stride, padding=1), nn.BatchNorm2d(cout), nn.ReLU())


def conv_of_concatenated(block: nn.Sequential, *parts: torch.Tensor) -> torch.Tensor:
    """``block(torch.cat(parts, 1))`` for a convolution-norm-ReLU block, without the concatenation.

    A convolution is linear in its input channels, so it is run on each part with its slice of the
    weights and summed: the same numbers (to rounding), without copying the skip connections.
    """
    conv, start, out = block[0], 0, None
    for part in parts:
        end = start + part.shape[1]
        term = F.conv2d(part, conv.weight[:, start:end], conv.bias if out is None else None, conv.stride, conv.padding)
        out, start = term if out is None else out + term, end
    return block[2](block[1](out))


def bilinear_upsample(x: torch.Tensor, size: int) -> torch.Tensor:
    """Bilinear resize (align_corners=True) of a square map: the same numbers as ``F.interpolate``.

    The U-Net doubles its maps from n to 2n - 1 cells, which puts a cell on every old one and one
    halfway between neighbours: copies and means, 1.5-2.5x faster than two small matrix products
    (themselves 2-3x faster than ``F.interpolate`` on a CPU, in bfloat16 too), which other sizes get.
    """
    n = x.shape[-1]
    if size == 2 * n - 1:
        out = x.new_empty(*x.shape[:-2], size, size)
        out[..., ::2, ::2] = x
        out[..., ::2, 1::2] = 0.5 * (x[..., :, :-1] + x[..., :, 1:])
        out[..., 1::2, :] = 0.5 * (out[..., :-2:2, :] + out[..., 2::2, :])
        return out
    where = torch.linspace(0, n - 1, size)
    low = where.floor().long().clamp(max=n - 2)
    weights = torch.zeros(size, n)
    weights[torch.arange(size), low] = 1 - (where - low)
    weights[torch.arange(size), low + 1] = where - low
    weights = weights.to(x.dtype)
    return torch.einsum("oi,bcij,pj->bcop", weights, x, weights)


def fuse_batch_norms(net: nn.Module) -> nn.Module:
    """``net`` with each (convolution or linear, batch norm, ReLU) block's norm folded into the layer
    before it and ReLUs in place: same outputs, for inference only."""
    for module in net.modules():
        if isinstance(module, nn.Sequential) and len(module) == 3 and isinstance(module[1], nn.BatchNorm2d):
            module[0] = nn.utils.fuse_conv_bn_eval(module[0], module[1])
            module[1] = nn.Identity()
        elif isinstance(module, nn.Sequential) and len(module) == 3 and isinstance(module[1], nn.BatchNorm1d):
            module[0] = nn.utils.fuse_linear_bn_eval(module[0], module[1])
            module[1] = nn.Identity()
        if isinstance(module, nn.ReLU):
            module.inplace = True
    return net


class HeightmapNet(nn.Module):
    """Per-point logits of a tool-frame patch: rasterise, U-Net, sample, per-point MLP.

    Input (B, P, 7) features from ``patch_batch`` and a (B, P) bool mask; output (B, P) logits (points
    out of reach get -30). The U-Net runs on the patch's grid and on the grid turned half a turn, and
    every point averages what the two feature maps say at its place; with half-turn invariant point
    features (heights, products of the odd coordinates) the logits are exactly invariant to the turn.
    With ``symmetry="canonical"`` the U-Net runs once, on the patch mirrored into its canonical image
    (``canonical_mirror``).
    """

    def __init__(self, grid: int = 33, cell: float = 0.005, width: int = 16, head: int = 64,
                 symmetry: str = "average"):
        super().__init__()
        if grid % 2 == 0:
            raise ValueError("the height map needs an odd number of cells per side")
        if symmetry not in SYMMETRIES:
            raise ValueError(f"unknown symmetry {symmetry!r}; use one of {', '.join(SYMMETRIES)}")
        self.grid, self.cell, self.symmetry = grid, cell, symmetry
        w = width
        self.enc1 = nn.Sequential(_conv(GRID_CHANNELS, w), _conv(w, w))
        self.enc2 = nn.Sequential(_conv(w, 2 * w, stride=2), _conv(2 * w, 2 * w))
        self.enc3 = nn.Sequential(_conv(2 * w, 4 * w, stride=2), _conv(4 * w, 4 * w), _conv(4 * w, 4 * w))
        self.dec2 = _conv(4 * w + 2 * w, 2 * w)
        self.dec1 = _conv(2 * w + w, w)
        self.head = nn.Sequential(nn.Linear(w + POINT_FEATURES, head), nn.ReLU(), nn.Linear(head, head), nn.ReLU(),
                                  nn.Linear(head, 1))

    @property
    def half_width(self) -> float:
        return self.grid * self.cell / 2  # the patch: |x|, |y|, |z| below this

    def rasterise(self, features: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, 8, G, G) grid channels and (B, P) height of each point's cell top.

        The contact point is the centre of the middle cell and points go to the nearest cell centre
        (ties to even), so the half-turned patch lands exactly on this grid turned by 180 degrees.
        """
        b, g = len(features), self.grid
        xyz, normal = features[..., :3].float(), features[..., 3:6].float()
        cells = (torch.round(xyz[..., :2] / self.cell).long() + g // 2).clamp(0, g - 1)
        flat = cells[..., 1] * g + cells[..., 0] + torch.arange(b)[:, None] * g * g
        flat = torch.where(mask, flat, b * g * g)  # padding goes to a spare cell, dropped below
        keys, size = flat.reshape(-1), b * g * g + 1
        z = xyz[..., 2].reshape(-1) / HEIGHT_SCALE
        count = torch.zeros(size).index_add_(0, keys, torch.ones_like(z))
        sums = torch.zeros(size, 4).index_add_(0, keys, torch.cat([z[:, None], normal.reshape(-1, 3)], dim=1))
        top = torch.full((size,), -1e4).scatter_reduce_(0, keys, z, "amax", include_self=True)
        low = torch.full((size,), 1e4).scatter_reduce_(0, keys, z, "amin", include_self=True)
        occupied = count > 0
        mean = sums / count.clamp(min=1)[:, None]
        channels = torch.stack([occupied.float(), count / 4, torch.where(occupied, top, 0), torch.where(occupied, low, 0),
                                mean[:, 0], mean[:, 1], mean[:, 2], mean[:, 3]], dim=1)[:-1]
        return channels.reshape(b, g, g, GRID_CHANNELS).permute(0, 3, 1, 2).contiguous(), top[flat]

    def unet(self, grid: torch.Tensor) -> torch.Tensor:
        e1 = self.enc1(grid)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        d2 = conv_of_concatenated(self.dec2, bilinear_upsample(e3, e2.shape[-1]), e2)
        return conv_of_concatenated(self.dec1, bilinear_upsample(d2, e1.shape[-1]), e1)

    def forward(self, features: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b = len(features)
        if self.symmetry == "canonical":
            features = canonical_mirror(features, mask)
        grid, top = self.rasterise(features, mask)
        # Cell centres sit at -1 .. 1 in grid_sample's align_corners=True coordinates.
        where = (features[..., :2] / (self.cell * (self.grid // 2)))[:, :, None, :]
        scored = mask & (features[..., 6] > 0.5)
        if self.symmetry == "canonical":
            maps = self.unet(grid)
        else:
            turned = grid.flip(2, 3) * grid.new_tensor(TURN_SIGN)[:, None, None]
            maps = self.unet(torch.cat([grid, turned]))
            # What the turned map says at a point's place -x, -y is what the map turned back says at
            # x, y (the grid is symmetric about its centre cell), and bilinear sampling is linear: one
            # sampling of the two maps' mean, half the work of sampling both.
            maps = 0.5 * (maps[:b] + maps[b:].flip(2, 3))
        sampled = F.grid_sample(maps, where.to(maps.dtype), mode="bilinear", align_corners=True)
        sampled = sampled.squeeze(-1).transpose(1, 2)[scored]
        picked = features[scored]
        z = picked[:, 2:3] / HEIGHT_SCALE
        odd = torch.stack([picked[:, 0] / self.half_width, picked[:, 1] / self.half_width, picked[:, 3], picked[:, 4]],
                          dim=-1)
        i, j = torch.triu_indices(4, 4)
        point = torch.cat([z, picked[:, 5:6], top[scored][:, None] - z, odd[:, i] * odd[:, j]], dim=1)
        scores = self.head(torch.cat([sampled, point.to(sampled.dtype)], dim=1)).squeeze(-1)
        logits = torch.full(mask.shape, -30.0, dtype=scores.dtype)
        logits[scored] = scores
        return logits
