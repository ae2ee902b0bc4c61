"""Contact models and plans on dishes larger than any the model trained on: 2048 points, or as dense as its training.

Usage: python benchmarks/large_dishes.py [--presses 40] [--workers 2] [--model default] [--execute]
                                         [--out out/large_dishes]

The training dishes are 12-27 cm across; these three are 38-42 cm (a baking tray, a platter, a wash
basin). At 2048 points their clouds are sparser than any training cloud, which is what `sponge plan`
now corrects (`perception.density.at_density`: more points, until they lie as close as the model's
sparsest training cloud's). For each dish, at 2048 points and at the count `at_density` gives:
presses simulated on that cloud (`sponge generate`, resumable; a file with every press is only
scored) and the model scored on every converged press; the ILP plan at the goal settings
(`--confidence 0.9 --target 0.975 --out-of-reach scale`); with `--execute` the plan executed in the
physics (presses alone, 2 retries; coverage counted on that plan's own cloud). Mesh files (OBJ, Z up)
go to the cache folder and are printed, for `sponge plan --dish PATH` on them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import trimesh

from sponge.check.execute import execute
from sponge.data import dataset_file
from sponge.data.generate import GenerateConfig, generate
from sponge.data.jobs import TRAIN, parse_dish_spec
from sponge.geometry.convex import cache_dir
from sponge.geometry.dishes import bowl, plate, square_dish
from sponge.geometry.mesh_io import load_dish, write_obj
from sponge.model.evaluate import evaluate
from sponge.model.nets import load_model
from sponge.perception.camera import look
from sponge.perception.density import at_density, spacing
from sponge.plan.planner import PlanSettings, plan_coverage

SPARSE = 2048


def large_meshes() -> dict[str, trimesh.Trimesh]:
    """The three dishes, Z up, in metres."""
    return {
        "tray": square_dish(half_x=0.21, half_y=0.15, depth=0.04, corner_radius=0.04).mesh,  # 42 x 30 cm
        "platter": plate(radius=0.2, rim_height=0.025, rim_width=0.05, floor_radius=0.12).mesh,  # 40 cm
        "basin": bowl(rim_radius=0.19, depth=0.1, bottom_radius=0.07).mesh,  # 38 cm, 10 cm deep
    }


def scored(path: Path, mesh: Path, points: int, presses: int, seed: int, workers: int, model) -> dict:
    """The model's metrics on ``presses`` converged presses of the dish seen as ``points`` points."""
    entries = parse_dish_spec(str(mesh), seed, TRAIN, "z")
    dataset = dataset_file.load(path) if path.is_file() else None
    if dataset is None or int(next(iter(dataset.dishes.values())).presses["converged"].sum()) < presses:
        dataset = generate(path, [(e, presses) for e in entries], seed=seed, config=GenerateConfig(n_points=points),
                           workers=workers, command=["python", "benchmarks/large_dishes.py", f"--presses={presses}"])
    return evaluate(model, dataset, use_splits=False)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=40, help="converged presses per dish and cloud")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model", default="default", help="local model folder (default: bundled)")
    parser.add_argument("--execute", action="store_true", help="execute each plan in the physics too")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="out/large_dishes", help="folder for the datasets and results.json")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meshes = {name: write_obj(mesh, cache_dir() / "large_dishes" / f"{name}.obj") for name, mesh in large_meshes().items()}
    print("meshes (Z up): " + ",".join(str(p) for p in meshes.values()), flush=True)
    model = load_model(args.model)
    low, high = model.spacing_range
    print(f"the model's training clouds: {low * 1000:.2f}-{high * 1000:.2f} mm between points", flush=True)
    settings = PlanSettings(planner="ilp", target=0.975, confidence=0.9, out_of_reach="scale", seed=args.seed)
    rows = []
    for name, mesh in meshes.items():
        dish = load_dish(mesh, up_axis="z")
        view = look(dish)
        for cloud in (view.cloud(SPARSE), at_density(view.cloud, SPARSE, model.spacing_range)):
            metrics = scored(out / f"{name}_{len(cloud)}.h5", mesh, len(cloud), args.presses, args.seed,
                             args.workers, model)
            plan = plan_coverage(cloud, model, settings, sponge=model.sponge)
            row = dict(dish=name, points=len(cloud), spacing_mm=round(spacing(cloud) * 1000, 2),
                       f1=round(metrics["f1"], 4), precision=round(metrics["precision"], 4),
                       recall=round(metrics["recall"], 4), waypoints=len(plan),
                       predicted_coverage=round(plan.coverage, 4), plan_time_s=round(plan.timings["total"], 2))
            if args.execute:
                run = execute(dish, cloud, plan.indices, plan.yaws, model.sponge, retries=2)
                row.update(executed_coverage=round(run.coverage, 4), failed_presses=int((~run.converged).sum()))
            rows.append(row)
            print(json.dumps(row), flush=True)
            (out / "results.json").write_text(json.dumps(rows, indent=1))
    print("\n| dish | points | spacing mm | F1 | precision | recall | waypoints | predicted % | executed % | plan s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        executed = f"{r['executed_coverage'] * 100:.2f}" if "executed_coverage" in r else "-"
        print(f"| {r['dish']} | {r['points']} | {r['spacing_mm']:.2f} | {r['f1']:.3f} | {r['precision']:.3f} | "
              f"{r['recall']:.3f} | {r['waypoints']} | {r['predicted_coverage'] * 100:.2f} | {executed} | "
              f"{r['plan_time_s']:.2f} |")


if __name__ == "__main__":
    main()
