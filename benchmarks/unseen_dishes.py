"""Contact models on dishes unlike any they were trained on: a wok, a soup plate, a divided plate, an oval platter.

Usage: python benchmarks/unseen_dishes.py [--data data/unseen_v1.h5] [--presses 120] [--workers 2] [--model default]

The bundled model's held-out dishes are new members of the families it trained on. These four are
not: the wok is twice as wide as any training bowl, the soup plate's well is deeper and narrower than
any training plate's, the divided plate has ridges on its floor (a convex bump under the sponge, a
shape no training dish has), and the oval platter is a plate stretched out of round. Each is written
as a mesh file (OBJ, Z up) into the cache folder and goes the way of a user's mesh: simulated presses
(``sponge generate``, resumable on the machine that made them; a file that already has every press
is only scored) and the bundled and rigid models scored on every converged press (the ``sponge
evaluate-model`` protocol for a file the model was not trained on), as they are and on moved copies.
The mesh paths are printed, for ``sponge benchmark --dishes ... --up-axis z`` on them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh

from sponge.data import dataset_file
from sponge.data.generate import generate
from sponge.data.jobs import TRAIN, parse_dish_spec
from sponge.geometry.convex import cache_dir
from sponge.geometry.dishes import bowl, plate, stretch_dish
from sponge.geometry.mesh_io import write_obj
from sponge.model.evaluate import evaluate
from sponge.model.nets import load_model
from sponge.model.rigid import RigidFootprint

RIDGE_RADIUS = 0.007  # m: the divided plate's ridges stand 7 mm over its floor and are 14 mm wide


def _ridge(start, end, floor_z: float) -> trimesh.Trimesh:
    """A capsule lying on the floor from ``start`` to ``end`` (x, y), its axis at floor level."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(end - start))
    capsule = trimesh.creation.capsule(height=length, radius=RIDGE_RADIUS, count=[24, 24])  # centred, along z
    direction = np.r_[(end - start) / length, 0.0]
    capsule.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], direction))
    capsule.apply_translation(np.r_[(start + end) / 2, floor_z])
    return capsule


def unseen_meshes() -> dict[str, trimesh.Trimesh]:
    """The four dishes, Z up, in metres."""
    divided = plate(radius=0.13, floor_radius=0.075)
    floor_z = float(divided.source["params"]["thickness"])
    ridges = [_ridge([-0.07, 0.015], [0.07, 0.015], floor_z), _ridge([0.0, 0.015], [0.0, -0.07], floor_z)]
    return {
        # Training bowls are 12-20 cm across; this one is 30 cm, its wall rising almost as a cone.
        "wok": bowl(rim_radius=0.15, depth=0.07, bottom_radius=0.035, wall_exponent=1.8, stations=24).mesh,
        # Training plates' wells are 1.2-3 cm deep with floors 45-60% of the radius: 4 cm and 38% here.
        "soup_plate": plate(radius=0.12, rim_height=0.04, rim_width=0.035, floor_radius=0.045).mesh,
        "divided_plate": trimesh.util.concatenate([divided.mesh, *ridges]),
        "oval_platter": stretch_dish(plate(radius=0.14, floor_radius=0.08), [1.3, 0.85, 1.0]).mesh,
    }


def unseen_mesh_files() -> list[Path]:
    """The four dishes as OBJ files (Z up) in the cache folder, written where missing or changed."""
    return [write_obj(mesh, cache_dir() / "unseen_dishes" / f"{name}.obj") for name, mesh in unseen_meshes().items()]


def _complete(dataset, entries, presses: int) -> bool:
    """Whether ``dataset`` holds ``presses`` converged presses of every dish already (then nothing is simulated)."""
    dishes = dataset.dishes
    return all(e.key in dishes and int(dishes[e.key].presses["converged"].sum()) >= presses for e in entries)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=120, help="converged presses per dish")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--data", default="data/unseen_v1.h5", help="the dataset (made or resumed here)")
    parser.add_argument("--model", default="default", help="local model folder (default: bundled)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    paths = unseen_mesh_files()
    print("meshes (Z up): " + ",".join(str(p) for p in paths), flush=True)
    data = Path(args.data)
    entries = parse_dish_spec(",".join(str(p) for p in paths), args.seed, TRAIN, "z")
    dataset = dataset_file.load(data) if data.is_file() else None
    if dataset is None or not _complete(dataset, entries, args.presses):
        data.parent.mkdir(parents=True, exist_ok=True)
        dataset = generate(data, [(e, args.presses) for e in entries], seed=args.seed, workers=args.workers,
                           command=["python", "benchmarks/unseen_dishes.py", f"--presses={args.presses}",
                                    f"--seed={args.seed}"])
    models = {"local": load_model(args.model), "rigid": RigidFootprint()}
    results = {name: evaluate(model, dataset, use_splits=False) for name, model in models.items()}
    print(f"\nevery converged press of {data} (the models never trained on it)")
    print("| dish | presses | local F1 | IoU | precision | recall | moved copies F1 | rigid F1 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for key, dish in dataset.dishes.items():
        local, rigid = results["local"]["per_dish"].get(key), results["rigid"]["per_dish"].get(key)
        if local is None:
            continue
        print(f"| {key} | {int(dish.presses['converged'].sum())} | {local['f1']:.3f} | {local['iou']:.3f} | "
              f"{local['precision']:.3f} | {local['recall']:.3f} | {local['posed_f1']:.3f} | {rigid['f1']:.3f} |")
    local, rigid = results["local"], results["rigid"]
    print(f"| all | {sum(int(d.presses['converged'].sum()) for d in dataset.dishes.values())} | {local['f1']:.3f} | "
          f"{local['iou']:.3f} | {local['precision']:.3f} | {local['recall']:.3f} | {local['posed']['f1']:.3f} | "
          f"{rigid['f1']:.3f} |")


if __name__ == "__main__":
    main()
