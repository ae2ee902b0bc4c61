"""Planners side by side: waypoints, lower bound, path length and plan time per dish.

Usage: python benchmarks/plan.py [--dishes bowl,plate,pan,square] [--up-axis z] [--ycb] [--target 0.98]
                                 [--confidence P] [--model default] [--repeats 1] [--strokes]
                                 [--cover-search N]

Every planner gets the same model and cloud (2048 points) and the ILP/greedy planners the same
candidates. Plan time includes inference. Ratios (ilp / paper, greedy / paper) are what to compare
on a noisy machine; times are medians over --repeats, planned in rounds (every planner once a
round). Where no candidate set reaches the target, every reachable point is planned instead (target
"max" in the table). ``--strokes`` adds the ILP plan for sliding between presses (``ilp+strokes``:
the ILP plan pruned by the slides' predicted wipe), whose time includes predicting the strokes.
``--cover-search N``: the ILP plans with N steps of the search for a smaller cover (``sponge plan
--cover-search``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
from pathlib import Path

from sponge.exceptions import InputError
from sponge.geometry.mesh_io import load_dish, resolve_dish
from sponge.model.nets import load_model
from sponge.perception.camera import look
from sponge.perception.density import at_density
from sponge.plan.planner import PlanSettings, plan_coverage

SHARED = Path(os.environ.get("SPONGE_OBJECTS", Path(__file__).resolve().parents[2] / "shared" / "objects"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dishes", default="bowl,plate,pan,square", help="built-in names and/or mesh files")
    parser.add_argument("--up-axis", default="z", choices=["x", "y", "z"], help="up axis of mesh files in --dishes")
    parser.add_argument("--ycb", action="store_true", help="also the YCB bowl and plate from ../shared/objects")
    parser.add_argument("--target", default="0.98", help="coverage target, or max")
    parser.add_argument("--model", default="default")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--confidence", type=float, help="planning confidence (default: the model's threshold)")
    parser.add_argument("--strokes", action="store_true", help="also the ILP plan for sliding between presses")
    parser.add_argument("--cover-search", type=int, default=0, help="steps of the ILP planner's cover search")
    parser.add_argument("--json", help="also write the rows here")
    args = parser.parse_args()
    target = None if args.target == "max" else float(args.target)
    model = load_model(args.model)
    dishes = [resolve_dish(name, args.up_axis) for name in args.dishes.split(",") if name]
    if args.ycb:
        dishes += [load_dish(SHARED / f"{n}_ycb.obj", up_axis="y") for n in ("bowl", "plate")]
    planners = ["paper", "greedy", "ilp"] + (["ilp+strokes"] if args.strokes else [])
    rows = []
    print(f"target {args.target}, model {args.model}, cover search {args.cover_search} steps")
    print(f"{'dish':10s} {'planner':11s} {'target':>6s} {'waypoints':>9s} {'bound':>5s} {'covered':>8s} {'path m':>7s} {'time s':>7s}")
    for dish in dishes:
        cloud = at_density(look(dish).cloud, 2048, model.spacing_range)  # as `sponge plan` sees it
        settings_of = {}
        for name in planners:
            planner = name.removesuffix("+strokes")
            settings = PlanSettings(planner=planner, target=target, confidence=args.confidence,
                                    strokes=name.endswith("+strokes"), cover_search=args.cover_search)
            try:  # also the warm-up
                plan_coverage(cloud, model, settings, sponge=model.sponge)
            except InputError:  # out of reach on this dish: every reachable point, as the benchmark does
                settings = dataclasses.replace(settings, target=None)
            settings_of[name] = settings
        # In rounds, every planner once a round, so that the host's changing load falls on all alike.
        plans = {name: [] for name in planners}
        for _ in range(args.repeats):
            for name in planners:
                plans[name].append(plan_coverage(cloud, model, settings_of[name], sponge=model.sponge))
        results = {}
        for name in planners:
            plan, settings = plans[name][0], settings_of[name]
            time_s = statistics.median(p.timings["total"] for p in plans[name])
            results[name] = dict(dish=dish.name, planner=name, target="max" if settings.target is None else target, waypoints=len(plan), lower_bound=plan.lower_bound,
                                 predicted_coverage=round(plan.coverage, 4), path_length_m=round(plan.path_length, 3),
                                 plan_time_s=round(time_s, 2), candidates=plan.candidates)
            r = results[name]
            print(f"{r['dish']:10s} {name:11s} {str(r['target']):>6s} {r['waypoints']:9d} {str(r['lower_bound'] or '-'):>5s} "
                  f"{r['predicted_coverage']:8.4f} {r['path_length_m']:7.3f} {r['plan_time_s']:7.2f}", flush=True)
        paper = results["paper"]
        for planner in planners[1:]:
            r = results[planner]
            r["waypoints_vs_paper"] = round(r["waypoints"] / paper["waypoints"], 3)
            r["path_vs_paper"] = round(r["path_length_m"] / paper["path_length_m"], 3)
            r["speedup_vs_paper"] = round(paper["plan_time_s"] / r["plan_time_s"], 2)
            if planner == "ilp" and r["lower_bound"]:  # the bound is for presses alone, not strokes
                r["gap_to_bound"] = round(r["waypoints"] / r["lower_bound"] - 1, 3)
            print(f"  {planner}/paper: waypoints {r['waypoints_vs_paper']:.2f}x, path {r['path_vs_paper']:.2f}x, "
                  f"{r['speedup_vs_paper']:.1f}x faster" +
                  (f", {r['gap_to_bound']:.1%} above the lower bound" if "gap_to_bound" in r else ""))
        rows += results.values()
    for planner in planners[1:]:
        mine = [r for r in rows if r["planner"] == planner]
        print(f"median over dishes, {planner}/paper: waypoints "
              f"{statistics.median(r['waypoints_vs_paper'] for r in mine):.2f}x, path "
              f"{statistics.median(r['path_vs_paper'] for r in mine):.2f}x, "
              f"{statistics.median(r['speedup_vs_paper'] for r in mine):.1f}x faster, plan time "
              f"{statistics.median(r['plan_time_s'] for r in mine):.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
