"""The soft sponge: its size, material, tetrahedral grid and how it is held."""

from __future__ import annotations

import dataclasses

import numpy as np

from sponge.exceptions import InputError

HOLDERS = ("pad", "face")


def _check_size(size: tuple) -> tuple:
    if len(size) != 3 or not all(np.isfinite(v) and 0 < v <= 0.5 for v in size):
        raise InputError(f"the sponge's size must be three lengths in metres, each in (0, 0.5], got {size}")
    return size


@dataclasses.dataclass(frozen=True)
class SpongeSpec:
    """A box sponge meshed as a regular grid of nodes (MuJoCo ``flexcomp`` grid, full dofs).

    Attributes:
        size: (length, width, thickness) in metres; length lies along the tool's x axis.
        young: Young's modulus (Pa).
        poisson: Poisson ratio.
        density: kg/m^3.
        count: Grid nodes along (length, width, thickness).
        holder: "pad": a rigid pad of ``pad_size`` at the middle of the top holds the sponge, so it
            can bend around the pad (the paper's finger); "face": the whole top face is held (a test
            configuration that can only compress).
        pad_size: (x, y) size of the pad in metres (nodes of the top layer inside it are pinned).
        friction: Sliding friction coefficient against the dish.
        radius: Collision radius of the flex elements (m); also the offset of the contact surface.
    """

    size: tuple[float, float, float] = (0.112, 0.078, 0.018)
    young: float = 3e4
    poisson: float = 0.45
    density: float = 100.0
    count: tuple[int, int, int] = (12, 9, 4)
    holder: str = "pad"
    pad_size: tuple[float, float] = (0.04, 0.04)
    friction: float = 0.5
    radius: float = 0.001

    def __post_init__(self):
        if self.holder not in HOLDERS:
            raise InputError(f"sponge holder must be one of {HOLDERS}, got {self.holder!r}")
        if not (np.isfinite(self.young) and self.young > 0):
            raise InputError(f"Young's modulus must be a positive number of pascals, got {self.young}")
        if not 0 <= self.poisson < 0.5:
            raise InputError(f"Poisson ratio must be in [0, 0.5), got {self.poisson}")
        if min(self.count) < 2:
            raise InputError(f"the sponge grid needs at least 2 nodes per axis, got {self.count}")
        _check_size(self.size)

    @classmethod
    def of_size(cls, size, young: float = 3e4) -> "SpongeSpec":
        """A sponge of another ``size`` (length, width, thickness; m), meshed and held like the default one.

        The grid's nodes are at most the default sponge's spacing apart (about 1 cm across, 6 mm
        through), so the physics resolves it at least as well, and the pad is the default 4 x 4 cm, shrunk along a side where the
        sponge is smaller than the default one. ``of_size(SpongeSpec().size)`` is the default sponge.
        """
        base = cls()
        size = _check_size(tuple(float(v) for v in size))
        count = tuple(max(2, int(np.ceil(v / s - 1e-6)) + 1) for v, s in zip(size, base.spacing))
        pad = tuple(p * min(1.0, v / d) for p, v, d in zip(base.pad_size, size, base.size))
        return cls(size=size, young=young, count=count, pad_size=pad)

    @property
    def spacing(self) -> np.ndarray:
        return np.asarray(self.size) / (np.asarray(self.count) - 1)

    @property
    def mass(self) -> float:
        return float(np.prod(self.size) * self.density)

    def rest_nodes(self) -> np.ndarray:
        """(n, 3) float node positions at rest in the holder frame: top face at z = 0, centred in x, y.

        Node order is MuJoCo's for grids: index = (ix * ny + iy) * nz + iz (z fastest).
        """
        axes = [(np.arange(c) - (c - 1) / 2) * s for c, s in zip(self.count, self.spacing)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        grid[:, 2] -= self.size[2] / 2
        return grid

    def pinned_grid(self) -> list[tuple[int, int, int]]:
        """Grid coordinates (ix, iy, iz) of the nodes fixed to the holder."""
        nx, ny, nz = self.count
        top = nz - 1
        if self.holder == "face":
            return [(ix, iy, top) for ix in range(nx) for iy in range(ny)]
        x = (np.arange(nx) - (nx - 1) / 2) * self.spacing[0]
        y = (np.arange(ny) - (ny - 1) / 2) * self.spacing[1]
        in_x = np.flatnonzero(np.abs(x) <= self.pad_size[0] / 2 + 1e-9)
        in_y = np.flatnonzero(np.abs(y) <= self.pad_size[1] / 2 + 1e-9)
        if len(in_x) == 0:  # a pad narrower than one cell holds the nearest nodes
            in_x = np.argsort(np.abs(x))[:2]
        if len(in_y) == 0:
            in_y = np.argsort(np.abs(y))[:2]
        return [(int(ix), int(iy), top) for ix in in_x for iy in in_y]

    def boundary_triangles(self) -> np.ndarray:
        """(t, 3) int node indices of the triangulated outer surface of the grid, outward facing."""
        nx, ny, nz = self.count
        index = np.arange(nx * ny * nz).reshape(nx, ny, nz)
        quads = []

        def face(grid2d, flip):
            a, b = grid2d[:-1, :-1], grid2d[1:, :-1]
            c, d = grid2d[1:, 1:], grid2d[:-1, 1:]
            q = np.stack([a, b, c, d], axis=-1).reshape(-1, 4)
            quads.append(q[:, ::-1] if flip else q)

        face(index[:, :, 0], True)  # bottom (-z)
        face(index[:, :, -1], False)  # top (+z)
        face(index[:, 0, :], False)  # -y
        face(index[:, -1, :], True)  # +y
        face(index[0, :, :], True)  # -x
        face(index[-1, :, :], False)  # +x
        q = np.concatenate(quads)
        return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])

    def bottom_nodes(self) -> np.ndarray:
        """Indices of the nodes of the bottom face (iz = 0)."""
        return np.arange(int(np.prod(self.count)))[:: self.count[2]]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "SpongeSpec":
        """Inverse of ``to_dict`` (JSON turns the tuples into lists)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
