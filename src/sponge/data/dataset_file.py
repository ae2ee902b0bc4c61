"""The contact dataset file (HDF5): layout, atomic saving, loading, checks and a summary.

Layout (``h5py``; every dataset gzip-compressed)::

    /                           attrs: format, format_version, package_version, created, seed,
                                       command (JSON list), extensions (JSON list of {at, command,
                                       added}: reruns that added dishes), settings (JSON: sponge,
                                       sim, press, label rule, camera, points, force/young ranges),
                                       failure_codes
    /dishes/<key>/              attrs: role ("train"/"heldout"), source (JSON), name, target_presses,
                                       point_area, camera_position
        points   (N, 3) f4      the cloud, dish frame, metres
        normals  (N, 3) f4      estimated normals, toward the camera
        presses/                one row per simulated press, ordered by job number
            job (P,) i4, index (P,) i4, yaw (P,) f4 [rad], target_force (P,) f4, net_force (P,) f4,
            young (P,) f4, converged (P,) bool, failure (P,) i1 [code, see failure_codes],
            split (P,) i1 [0 train, 1 val, 2 test, 3 heldout], max_penetration (P,) f4 [m],
            steps (P,) i4, wall_time (P,) f4 [s],
            contact (P, ceil(N/8)) u1   bit-packed contact map (np.packbits, big-endian bits)
            node_positions (P, n, 3) f4 deformed sponge nodes, dish frame (stored to 1e-5 m)
            node_force (P, n) f2        |contact force| per node (N): with the positions, enough to
                                        relabel with another rule without rerunning the physics
            tool_rotation (P, 3, 3) f4  tool axes in the dish frame

The file is only ever replaced whole: written to ``FILE.tmp``, flushed to disk, then renamed over
``FILE``. A generation killed at any moment leaves the last complete file behind, never half of one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from pathlib import Path

import h5py
import numpy as np

from sponge.exceptions import InputError

FORMAT = "sponge-contact-dataset"
FORMAT_VERSION = 1
POSITION_DECIMALS = 5
FAILURE_CODES = ("", "timeout", "unstable", "no contact", "blocked", "penetration")
PRESS_FIELDS = {
    "job": np.int32, "index": np.int32, "yaw": np.float32, "target_force": np.float32,
    "net_force": np.float32, "young": np.float32, "converged": np.bool_, "failure": np.int8,
    "split": np.int8, "max_penetration": np.float32, "steps": np.int32, "wall_time": np.float32,
}


def failure_code(message: str) -> int:
    """Code of a press failure message (0 for converged)."""
    if not message:
        return 0
    head = message.split(":")[0].split(" ")[0]
    for code, name in enumerate(FAILURE_CODES):
        if name and name.split(" ")[0] == head:
            return code
    return FAILURE_CODES.index("unstable")


@dataclasses.dataclass
class DishRecord:
    """A dish in a dataset, with its presses as column arrays (``PRESS_FIELDS`` plus the arrays)."""

    key: str
    role: str
    source: dict
    name: str
    target_presses: int
    points: np.ndarray
    normals: np.ndarray
    point_area: float
    camera_position: np.ndarray
    presses: dict[str, np.ndarray]

    @property
    def count(self) -> int:
        return len(self.presses["job"])

    def contact_maps(self) -> np.ndarray:
        """(P, N) bool contact maps."""
        return np.unpackbits(self.presses["contact"], axis=1, count=len(self.points)).astype(bool)


def empty_presses(n_points: int, n_nodes: int) -> dict[str, np.ndarray]:
    presses = {name: np.zeros(0, dtype) for name, dtype in PRESS_FIELDS.items()}
    presses["contact"] = np.zeros((0, (n_points + 7) // 8), np.uint8)
    presses["node_positions"] = np.zeros((0, n_nodes, 3), np.float32)
    presses["node_force"] = np.zeros((0, n_nodes), np.float16)
    presses["tool_rotation"] = np.zeros((0, 3, 3), np.float32)
    return presses


@dataclasses.dataclass
class ContactDataset:
    """Everything in a dataset file, in memory."""

    attrs: dict
    dishes: dict[str, DishRecord]

    @property
    def settings(self) -> dict:
        return json.loads(self.attrs["settings"])

    @property
    def identity(self) -> str:
        """Names one generation run: the same before and after it is resumed or extended.

        A model trained on a file with this identity knows its splits, whatever was added later.
        """
        text = json.dumps([self.attrs["created"], int(self.attrs["seed"]), self.settings], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def totals(self) -> dict:
        converged = sum(int(d.presses["converged"].sum()) for d in self.dishes.values())
        presses = sum(d.count for d in self.dishes.values())
        return {"dishes": len(self.dishes), "presses": presses, "converged": converged, "failed": presses - converged}


def _compress(**kwargs):
    return dict(compression="gzip", compression_opts=6, shuffle=True, **kwargs)


def save(dataset: ContactDataset, path: str | Path) -> None:
    """Write the whole dataset atomically (temporary file, fsync, rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        for key, value in dataset.attrs.items():
            f.attrs[key] = value
        f.attrs["failure_codes"] = json.dumps(FAILURE_CODES)
        root = f.create_group("dishes")
        for key, dish in dataset.dishes.items():
            g = root.create_group(key)
            g.attrs.update(role=dish.role, source=json.dumps(dish.source, sort_keys=True), name=dish.name,
                           target_presses=dish.target_presses, point_area=dish.point_area,
                           camera_position=dish.camera_position)
            g.create_dataset("points", data=dish.points.astype(np.float32), **_compress())
            g.create_dataset("normals", data=dish.normals.astype(np.float32), **_compress())
            p = g.create_group("presses")
            for name, values in dish.presses.items():
                chunks = (max(1, min(len(values), 64)),) + values.shape[1:] if len(values) else None
                options = _compress(chunks=chunks)
                if name == "node_positions" and len(values):
                    options["scaleoffset"] = POSITION_DECIMALS  # lossy: 10 micrometres, 40% smaller
                p.create_dataset(name, data=values, **options)
        f.flush()
    with open(tmp, "rb+") as handle:
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def load(path: str | Path) -> ContactDataset:
    """Read a dataset file; refuse foreign, corrupt or future-version files with an ``InputError``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"dataset {str(path)!r} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise InputError(f"{str(path)!r} is not a readable HDF5 file (corrupt or not a dataset); "
                         "choose another file") from None
    with f:
        if f.attrs.get("format") != FORMAT:
            raise InputError(f"{str(path)!r} is not a sponge contact dataset; choose another file")
        if int(f.attrs.get("format_version", 0)) > FORMAT_VERSION:
            raise InputError(f"{str(path)!r} was written by a newer sponge (format "
                             f"{int(f.attrs['format_version'])}); upgrade sponge to read it")
        try:
            attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items() if k != "failure_codes"}
            dishes = {}
            for key, g in f["dishes"].items():
                presses = {name: g["presses"][name][()] for name in g["presses"]}
                dishes[key] = DishRecord(
                    key=key, role=str(g.attrs["role"]), source=json.loads(g.attrs["source"]),
                    name=str(g.attrs["name"]), target_presses=int(g.attrs["target_presses"]),
                    points=g["points"][()].astype(np.float64), normals=g["normals"][()].astype(np.float64),
                    point_area=float(g.attrs["point_area"]), camera_position=np.asarray(g.attrs["camera_position"]),
                    presses=presses,
                )
        except (KeyError, OSError, ValueError) as exc:
            raise InputError(f"{str(path)!r} is a damaged sponge dataset ({exc}); regenerate it") from None
    return ContactDataset(attrs=attrs, dishes=dishes)


def new_attrs(settings: dict, seed: int, command: list[str]) -> dict:
    from sponge import __version__

    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "seed": int(seed),
        "command": json.dumps(command),
        "settings": json.dumps(settings, sort_keys=True),
    }


def summary(dataset: ContactDataset) -> dict:
    """Counts per dish, failure rate, label balance and the settings, as a JSON-ready dict."""
    per_dish = {}
    positives = cells = 0
    for key, dish in dataset.dishes.items():
        ok = dish.presses["converged"]
        maps = dish.contact_maps()[ok] if ok.any() else np.zeros((0, len(dish.points)), bool)
        positives += int(maps.sum())
        cells += maps.size
        failures = {FAILURE_CODES[c]: int((dish.presses["failure"] == c).sum())
                    for c in range(1, len(FAILURE_CODES)) if (dish.presses["failure"] == c).any()}
        per_dish[key] = {
            "role": dish.role,
            "source": dish.source,
            "presses": dish.count,
            "converged": int(ok.sum()),
            "failed": int((~ok).sum()),
            "failures": failures,
            "target_presses": dish.target_presses,
            "positive_fraction": round(float(maps.mean()), 5) if len(maps) else None,
            "mean_contact_points": round(float(maps.sum(axis=1).mean()), 2) if len(maps) else None,
            "splits": {name: int(((dish.presses["split"] == i) & ok).sum())
                       for i, name in enumerate(("train", "val", "test", "heldout"))},
        }
    totals = dataset.totals()
    return {
        **totals,
        "failure_rate": round(totals["failed"] / totals["presses"], 4) if totals["presses"] else 0.0,
        "positive_fraction": round(positives / cells, 5) if cells else None,
        "per_dish": per_dish,
        "settings": dataset.settings,
        "seed": int(dataset.attrs["seed"]),
        "command": json.loads(dataset.attrs["command"]),
        "extensions": json.loads(dataset.attrs.get("extensions", "[]")),
        "package_version": dataset.attrs["package_version"],
        "created": dataset.attrs["created"],
    }
