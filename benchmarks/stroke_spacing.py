"""Stroke plans at several course spacings: presses, predicted coverage and plan time, per placement.

Usage: python benchmarks/stroke_spacing.py [--spacings 0.015,0.0225,0.03] [--seed 0] [--placements 3]
                                           [--dishes DISHES] [--target 0.985] [--json FILE]

The plans are those of the goal benchmark with ``--strokes`` (``sponge benchmark ... --planners ilp
--confidence 0.9 --target 0.985 --out-of-reach scale --strokes``, bundled model, the benchmark's own
placements and clouds: a placement is drawn from the dish's name as written, so the default
``--dishes`` are the goal command's, run from the repository's root), made once per spacing (``PlanSettings.stroke_spacing``): a slide's wipe is
predicted as presses that far apart along its course. Plan time is the whole plan's, inference
included, on this process's threads; "strokes s" is the part spent predicting the slides.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from sponge.check.benchmark import placed_cloud
from sponge.geometry.mesh_io import resolve_dish
from sponge.model.nets import load_model
from sponge.plan.planner import PlanSettings, plan_coverage

GOAL_DISHES = "bowl,plate,../shared/objects/bowl_ycb.obj,../shared/objects/plate_ycb.obj"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spacings", default="0.015,0.0225,0.03", help="course spacings to compare (m)")
    parser.add_argument("--dishes", default=GOAL_DISHES, help="built-in names and/or mesh files (Y up)")
    parser.add_argument("--seed", type=int, default=0, help="the benchmark's seed (its placements)")
    parser.add_argument("--placements", type=int, default=3)
    parser.add_argument("--target", type=float, default=0.985)
    parser.add_argument("--json", help="also write the rows here")
    args = parser.parse_args()
    spacings = [float(s) for s in args.spacings.split(",")]
    names = [n for n in args.dishes.split(",") if n]
    model = load_model("default")
    rows = []
    print(f"{'dish':10s} {'#':>2s} {'spacing':>7s} {'presses':>7s} {'covered':>8s} {'strokes s':>9s} {'plan s':>7s}")
    for name in names:
        base = resolve_dish(name, "y")
        for k in range(args.placements):
            _, cloud = placed_cloud(base, name, args.seed, k, 2048, model.spacing_range)  # as `sponge benchmark`
            for spacing in spacings:
                settings = PlanSettings(planner="ilp", target=args.target, seed=args.seed + k, confidence=0.9,
                                        strokes=True, stroke_spacing=spacing, out_of_reach="scale")
                plan = plan_coverage(cloud, model, settings, sponge=model.sponge)
                row = dict(dish=base.name, placement=k, spacing=spacing, presses=len(plan),
                           covered=round(plan.coverage, 5), strokes_s=plan.timings["strokes"],
                           plan_s=plan.timings["total"])
                rows.append(row)
                print(f"{row['dish']:10s} {k:2d} {spacing:7.4f} {row['presses']:7d} {row['covered']:8.2%} "
                      f"{row['strokes_s']:9.2f} {row['plan_s']:7.2f}", flush=True)
    print("\nper spacing: mean presses, median strokes s, median plan s (and on the plates alone)")
    for spacing in spacings:
        mine = [r for r in rows if r["spacing"] == spacing]
        plates = [r for r in mine if "plate" in r["dish"]]
        line = (f"{spacing:.4f}: {statistics.mean(r['presses'] for r in mine):.1f} presses, "
                f"{statistics.median(r['strokes_s'] for r in mine):.2f} s, {statistics.median(r['plan_s'] for r in mine):.2f} s")
        if plates:
            line += (f" (plates {statistics.mean(r['presses'] for r in plates):.1f}, "
                     f"{statistics.median(r['strokes_s'] for r in plates):.2f} s, "
                     f"{statistics.median(r['plan_s'] for r in plates):.2f} s)")
        print(line)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
