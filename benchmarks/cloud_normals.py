"""Plans from point clouds without normals, executed in the physics: how much the estimated normals cost.

Usage: python benchmarks/cloud_normals.py [--dishes bowl,plate,PATH] [--up-axis y] [--points 4096,2048]
       [--scan-noise 0,1] [--scan-seeds 1] [--scan-dishes bowl,PATH] [--smoothing 30,0] [--rules file,30]
       [--onto-dish nearest|ray] [--retries 0..3] [--passes 1..5] [--confidence 0.9]

A dish's cloud saved without normals (the camera's points thinned to each of ``--points``, or every
point it saw with 0) is read back as ``sponge plan --cloud FILE --segmented`` reads it (smoothed
onto quadrics of each of ``--smoothing`` neighbours where it is dense enough), planned with the
bundled model (ILP, ``--confidence``, 0.9 by default, every reachable point) and executed on the dish
(``--retries``, 2 by default; with ``--passes`` more than 1, closed loop as ``sponge execute
--passes``: planned again for what the physics says was missed); the camera's own cloud, normals
included, is the reference. ``--scan-noise`` adds ``--scan-dishes`` (the built-in bowl by default)
seen by a synthetic depth sensor (640 x 480, on a table, 2% outliers, that much depth noise in mm,
at each of ``--scan-seeds``) and cut out of the scan as ``sponge plan --cloud SCAN`` does, its
points smoothed in the same way (0: left as they are). Smoothed points are moved back onto the dish
for the execution (pressed along the planned normals), so the coverage measures the plan, not the
noise: to the nearest surface point, or with ``--onto-dish ray`` along the sensor's ray (right for
thin walls, where the nearest point may lie on the wall's far side). Rules: ``file`` (what cloud
files get: ``cloud_io.estimate_normals``) and ``30`` (30 nearest within 12 mm, the rule before
2026-12-20). About a minute per plan and pass; one thread.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import open3d as o3d
import torch
import trimesh

from sponge.check.passes import replanner, wipe_in_passes
from sponge.geometry.dishes import place_dish
from sponge.geometry.mesh_io import resolve_dish
from sponge.model.nets import load_model
from sponge.perception import cloud_io
from sponge.perception.camera import View, look
from sponge.perception.density import at_density
from sponge.perception.scan import ScanSpec, segment_scan
from sponge.perception.smoothing import smoothed_if_dense
from sponge.perception.synthetic import render_scan
from sponge.plan.planner import PlanSettings, plan_coverage


def thirty_nearest(points, *_, **__):
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(0.012, 30))
    return np.asarray(cloud.normals).copy()


RULES = {"file": cloud_io.estimate_normals, "30": thirty_nearest}


def standing_on_the_table(dish):
    """The dish with its lowest point at z = 0, where the synthetic scan's table top is (a mesh
    file's origin may be its centre: the YCB bowl's lower half would sink into the table)."""
    return place_dish(dish, 0.0, (0.0, 0.0, -float(dish.mesh.bounds[0, 2])))


def along_the_rays(dish, points: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """Each point moved to where the ray from ``eye`` through it first meets the dish (the surface the
    sensor saw there; the nearest surface point may lie behind a thin wall), else to the nearest."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(dish.mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(dish.mesh.faces, np.uint32)))
    rays = points - eye
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    origins = np.broadcast_to(eye, rays.shape)
    t = scene.cast_rays(o3d.core.Tensor(np.concatenate([origins, rays], axis=1).astype(np.float32)))["t_hit"].numpy()
    moved = np.asarray(trimesh.proximity.closest_point(dish.mesh, points)[0])
    hit = np.isfinite(t)
    moved[hit] = eye + rays[hit] * t[hit, None]
    return moved


def planned_and_executed(dish, view: View, model, onto_dish: str | None = None, retries: int = 2,
                         passes: int = 1, confidence: float = 0.9) -> str:
    """Plan ``view`` and execute it on ``dish`` in up to ``passes`` passes; ``onto_dish`` ("nearest"
    or "ray") first moves the plan's points back onto the dish, None presses them where they are
    (later passes are planned on the cloud as seen)."""
    seen = at_density(view.cloud, 2048, model.spacing_range)
    settings = PlanSettings(planner="ilp", confidence=confidence, target=None)
    plan = plan_coverage(seen, model, settings, sponge=model.sponge)
    cloud = seen
    if onto_dish == "ray":
        cloud = dataclasses.replace(seen, points=along_the_rays(dish, seen.points, view.camera_position))
    elif onto_dish == "nearest":
        cloud = dataclasses.replace(seen, points=np.asarray(trimesh.proximity.closest_point(dish.mesh, seen.points)[0]))
    wiped = wipe_in_passes(dish, cloud, plan.indices, plan.yaws, replanner(seen, model, settings, model.sponge),
                           target=None, passes=passes, retries=retries, sponge=model.sponge)
    done = wiped.summary()  # the report sponge execute --passes writes
    after = (f" ({', '.join(f'{c:.2%}' for c in done['coverage_after_pass'])} after each pass, "
             f"{'+'.join(str(n) for n in done['waypoints_per_pass'])} presses)" if passes > 1 else "")
    return (f"{len(plan):4d} presses, predicted {plan.coverage:.2%}, executed {done['coverage']:.2%}{after}, "
            f"{done['failed_presses']} failed, {done['moved_presses']} moved down the wall")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dishes", default="bowl")
    parser.add_argument("--up-axis", default="z")
    parser.add_argument("--points", default="4096,2048", help="points in each file; 0: every point the camera saw")
    parser.add_argument("--scan-noise", default="", help="depth noise of synthetic scans (mm), e.g. 0,1")
    parser.add_argument("--scan-seeds", default="1", help="noise seeds of the scans")
    parser.add_argument("--scan-dishes", default="bowl", help="dishes scanned: built-in names or mesh paths")
    parser.add_argument("--smoothing", default="30,0",
                        help="neighbours of the quadric smoothing of files and scans; 0: none")
    parser.add_argument("--rules", default="file,30")
    parser.add_argument("--onto-dish", choices=("nearest", "ray"), default="nearest",
                        help="how smoothed or scanned points go back onto the dish for the execution")
    parser.add_argument("--retries", type=int, default=2, choices=[0, 1, 2, 3],
                        help="the execution's retries of failed presses (sponge execute --retries)")
    parser.add_argument("--passes", type=int, default=1, choices=range(1, 6), metavar="1..5",
                        help="closed loop: plan again for what a pass missed, up to this many passes in all")
    parser.add_argument("--confidence", type=float, default=0.9, help="the plans' --confidence")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_model("default")
    rules = [r for r in args.rules.split(",") if r]
    smoothing = [int(k) for k in args.smoothing.split(",") if k]
    for name in [d for d in args.dishes.split(",") if d]:
        dish = resolve_dish(name, "z" if "." not in name else args.up_axis)
        view = look(dish)
        result = planned_and_executed(dish, view, model, retries=args.retries, passes=args.passes,
                                      confidence=args.confidence)
        print(f"{dish.name}, the camera's cloud: {result}", flush=True)
        for count in [int(c) for c in args.points.split(",") if c]:
            points = view.points if count == 0 else view.cloud(count).points
            for rule in rules:
                for neighbours in smoothing:
                    smoothed, how = smoothed_if_dense(points, neighbours)
                    cloud_io.estimate_normals = RULES[rule]
                    read = cloud_io.view_from_points(smoothed, camera_position=view.camera_position)
                    cloud_io.estimate_normals = RULES["file"]
                    onto_dish = args.onto_dish if how.startswith("local") else None  # unsmoothed: on the dish
                    result = planned_and_executed(dish, read, model, onto_dish, args.retries, args.passes,
                                                  args.confidence)
                    print(f"{dish.name}, {len(points)} points without normals, rule {rule}, smoothing {how}: "
                          f"{result}", flush=True)
    scanned = [standing_on_the_table(resolve_dish(name, "z" if "." not in name else args.up_axis))
               for name in args.scan_dishes.split(",") if name and args.scan_noise]
    for dish, noise in [(d, float(n)) for d in scanned for n in args.scan_noise.split(",") if n]:
        for seed in [int(s) for s in args.scan_seeds.split(",") if s]:
            points, pose = render_scan(dish, eye=(0.15, -0.3, 0.5), width=640, height=480, noise=noise / 1000,
                                       outliers=0.02, seed=seed)
            for rule in rules:
                for neighbours in smoothing:
                    cloud_io.estimate_normals = RULES[rule]
                    segmented = segment_scan(points, spec=ScanSpec(smoothing_neighbours=neighbours))
                    cloud_io.estimate_normals = RULES["file"]
                    to_world = pose @ np.linalg.inv(segmented.scan_to_table)
                    rotation, shift = to_world[:3, :3], to_world[:3, 3]
                    v = segmented.view
                    world = View(v.points @ rotation.T + shift, v.normals @ rotation.T,
                                 rotation @ v.camera_position + shift)
                    result = planned_and_executed(dish, world, model, args.onto_dish, args.retries, args.passes,
                                                  args.confidence)
                    print(f"{dish.name}, scanned with {noise:g} mm noise (seed {seed}, {len(v.points)} points, "
                          f"table spread {segmented.table_spread * 1000:.2f} mm), rule {rule}, "
                          f"smoothing {segmented.smoothing}: {result}", flush=True)


if __name__ == "__main__":
    main()
