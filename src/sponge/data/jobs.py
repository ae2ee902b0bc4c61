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
from sponge.geometry.dishes import SAMPLED_FAMILIES, Dish, sample_dish, sample_stretch, stretch_dish
from sponge.geometry.mesh_io import is_mesh_path, load_dish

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
        stretch: Scale factors (x, y, z) applied to the mesh (stretched copies), or None.
    """

    key: str
    role: str
    family: str | None = None
    seed: int | None = None
    path: str | None = None
    up_axis: str = "z"
    stretch: tuple[float, float, float] | None = None

    def build(self) -> Dish:
        if self.family is not None:
            return sample_dish(self.family, self.seed)
        dish = load_dish(self.path, up_axis=self.up_axis)
        return dish if self.stretch is None else stretch_dish(dish, self.stretch)


def parse_dish_spec(spec: str, master_seed: int, role: str = TRAIN, up_axis: str = "z") -> list[DishEntry]:
    """Parse ``bowl:4,plate:3,/path/to/mesh.obj,/path/to/other.obj:3`` into dish entries.

    Family counts draw that many random members (seeded from the master seed, the family and the
    member number, and the role, so held-out dishes never repeat training dishes); other items are
    mesh paths. A count after a mesh path asks for the mesh and randomly stretched copies of it
    (``sample_stretch``, seeded the same way) up to that many dishes.
    """
    entries = []
    prefix = "" if role == TRAIN else "heldout_"
    for item in [s.strip() for s in spec.split(",") if s.strip()]:
        name, _, count = item.rpartition(":") if ":" in item else (item, "", "")
        if name in SAMPLED_FAMILIES or is_mesh_path(name):
            try:
                n = int(count) if count else 1
            except ValueError:
                raise InputError(f"dish count in {item!r} must be an integer, e.g. bowl:4") from None
            if n < 1:
                raise InputError(f"dish count in {item!r} must be at least 1")
        if name in SAMPLED_FAMILIES:
            for k in range(n):
                entries.append(DishEntry(f"{prefix}{name}_{k:02d}", role, family=name,
                                         seed=_member_seed(master_seed, name, k, role)))
        elif is_mesh_path(name):
            if not Path(name).is_file():
                raise InputError(f"mesh file {name!r} in the dish spec does not exist")
            key, path = f"{prefix}mesh_{Path(name).stem}", str(Path(name).resolve())
            entries.append(DishEntry(key, role, path=path, up_axis=up_axis))
            for k in range(1, n):
                stretch = tuple(sample_stretch(_member_seed(master_seed, Path(name).stem, k, role)))
                entries.append(DishEntry(f"{key}_{k:02d}", role, path=path, up_axis=up_axis, stretch=stretch))
        else:
            raise InputError(
                f"dish spec item {item!r} is neither a family ({', '.join(SAMPLED_FAMILIES)}, e.g. bowl:4) nor a mesh file"
            )
    keys = [e.key for e in entries]
    if len(set(keys)) != len(keys):
        raise InputError(f"the dish spec names the same dish twice: {spec!r}")
    if not entries:
        raise InputError("the dish spec is empty; name families with counts (bowl:4,plate:3) or mesh files")
    return entries


def _member_seed(master_seed: int, name: str, k: int, role: str) -> int:
    return int(np.random.SeedSequence([master_seed, _key_hash(name), k, role == HELDOUT]).generate_state(1)[0])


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
