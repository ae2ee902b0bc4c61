"""What to simulate: the dishes named by a spec, and deterministic draws of presses on them.

Every draw comes from its own seed sequence keyed by (master seed, dish key, job number), so the
same seed gives the same dishes, points, yaws, forces and moduli whatever the number of workers or
the order in which presses finish.
"""

from __future__ import annotations

import dataclasses
import zlib
from pathlib import Path

import numpy as np

from sponge.exceptions import InputError
from sponge.geometry.dishes import FAMILIES, Dish, sample_dish
from sponge.geometry.mesh_io import load_dish

TRAIN, HELDOUT = "train", "heldout"
SPLIT_NAMES = ("train", "val", "test", "heldout")
SPLIT_FRACTIONS = (0.70, 0.15, 0.15)


def _key_hash(text: str) -> int:
    return zlib.crc32(text.encode())


@dataclasses.dataclass(frozen=True)
class DishEntry:
    """One dish of a generation run.

    Attributes:
        key: Unique name inside the dataset file (e.g. "bowl_00", "heldout_pan_01", "mesh_bowl_ycb").
        role: "train" or "heldout".
        family: Family name, or None for a mesh file.
        seed: Seed of the family sampler (procedural dishes).
        path: Mesh path (mesh files).
        up_axis: Up axis of the mesh file.
    """

    key: str
    role: str
    family: str | None = None
    seed: int | None = None
    path: str | None = None
    up_axis: str = "z"

    def build(self) -> Dish:
        if self.family is not None:
            return sample_dish(self.family, self.seed)
        return load_dish(self.path, up_axis=self.up_axis)


def parse_dish_spec(spec: str, master_seed: int, role: str = TRAIN, up_axis: str = "z") -> list[DishEntry]:
    """Parse ``bowl:4,plate:3,/path/to/mesh.obj`` into dish entries.

    Family counts draw that many random members (seeded from the master seed, the family and the
    member number, and the role, so held-out dishes never repeat training dishes); other items are
    mesh paths.
    """
    entries = []
    prefix = "" if role == TRAIN else "heldout_"
    for item in [s.strip() for s in spec.split(",") if s.strip()]:
        name, _, count = item.partition(":")
        if name in FAMILIES:
            try:
                n = int(count) if count else 1
            except ValueError:
                raise InputError(f"dish count in {item!r} must be an integer, e.g. bowl:4") from None
            if n < 1:
                raise InputError(f"dish count in {item!r} must be at least 1")
            for k in range(n):
                seed = int(np.random.SeedSequence([master_seed, _key_hash(name), k, role == HELDOUT]).generate_state(1)[0])
                entries.append(DishEntry(f"{prefix}{name}_{k:02d}", role, family=name, seed=seed))
        elif Path(item).suffix.lower() in {".obj", ".stl", ".ply", ".off"} or Path(item).exists():
            if not Path(item).is_file():
                raise InputError(f"mesh file {item!r} in the dish spec does not exist")
            entries.append(DishEntry(f"{prefix}mesh_{Path(item).stem}", role, path=str(Path(item).resolve()),
                                     up_axis=up_axis))
        else:
            raise InputError(
                f"dish spec item {item!r} is neither a family ({', '.join(FAMILIES)}, e.g. bowl:4) nor a mesh file"
            )
    keys = [e.key for e in entries]
    if len(set(keys)) != len(keys):
        raise InputError(f"the dish spec names the same dish twice: {spec!r}")
    if not entries:
        raise InputError("the dish spec is empty; name families with counts (bowl:4,plate:3) or mesh files")
    return entries


@dataclasses.dataclass(frozen=True)
class PressDraw:
    """One drawn press: cloud index, yaw (rad), target force (N), Young's modulus (Pa), split."""

    job: int
    index: int
    yaw: float
    force: float
    young: float
    split: int


def draw_press(master_seed: int, dish_key: str, role: str, job: int, n_points: int,
               force_range: tuple[float, float] | None, young_range: tuple[float, float] | None,
               default_force: float, default_young: float) -> PressDraw:
    """The deterministic draw of job ``job`` on dish ``dish_key``.

    Points are uniform over the cloud, yaws uniform in [-90, 90] degrees (the sponge is symmetric
    under a half turn), forces uniform in ``force_range``, moduli log-uniform in ``young_range``.
    """
    rng = np.random.default_rng(np.random.SeedSequence([master_seed, _key_hash(dish_key), job]))
    index = int(rng.integers(0, n_points))
    yaw = float(rng.uniform(-np.pi / 2, np.pi / 2))
    force = float(rng.uniform(*force_range)) if force_range else default_force
    young = float(np.exp(rng.uniform(*np.log(young_range)))) if young_range else default_young
    if role == HELDOUT:
        split = 3
    else:
        u = rng.uniform()
        split = 0 if u < SPLIT_FRACTIONS[0] else 1 if u < SPLIT_FRACTIONS[0] + SPLIT_FRACTIONS[1] else 2
    return PressDraw(job, index, yaw, force, young, split)
