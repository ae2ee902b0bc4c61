"""What `--cover-search N` buys: ILP plans with several search budgets on the same clouds, side by side.

Usage: python benchmarks/cover_search.py [--dishes bowl,plate] [--ycb] [--unseen] [--steps 0,100,200]
                                         [--threshold] [--json FILE]

Each dish is seen by the built-in camera at the model's density (as `sponge plan` sees it) and
planned with the ILP planner at the goal benchmark's settings (`--confidence 0.9 --target 0.975
--out-of-reach scale`; `--threshold`: at the model's threshold, target 0.98, `--out-of-reach max`)
once per search budget. Prints presses, the LP bound (the search stops there), predicted coverage,
path and the cover's and the plan's time (the cover's includes the search). ``--unseen`` adds the
dishes of ``unseen_dishes.py``, from their files in the cache folder (written where missing).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from unseen_dishes import unseen_mesh_files

from sponge.exceptions import InputError
from sponge.geometry.mesh_io import load_dish, resolve_dish
from sponge.model.nets import load_model
from sponge.perception.camera import look
from sponge.perception.density import at_density
from sponge.plan.planner import PlanSettings, plan_coverage

SHARED = Path(os.environ.get("SPONGE_OBJECTS", Path(__file__).resolve().parents[2] / "shared" / "objects"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dishes", default="bowl,plate", help="built-in names and/or mesh files (Z up)")
    parser.add_argument("--ycb", action="store_true", help="also the YCB bowl and plate from ../shared/objects")
    parser.add_argument("--unseen", action="store_true", help="also the dishes of no training family")
    parser.add_argument("--steps", default="0,100,200", help="search budgets to compare, comma-separated")
    parser.add_argument("--threshold", action="store_true", help="plan at the model's threshold, target 0.98")
    parser.add_argument("--json", help="also write the rows here")
    args = parser.parse_args()
    model = load_model("default")
    try:
        budgets = [int(v) for v in args.steps.split(",")]
    except ValueError:
        print(f"cover_search.py: --steps takes whole numbers, comma-separated; got {args.steps!r}", file=sys.stderr)
        sys.exit(2)
    try:
        dishes = [resolve_dish(name, "z") for name in args.dishes.split(",") if name]
        if args.ycb:
            dishes += [load_dish(SHARED / f"{n}_ycb.obj", up_axis="y") for n in ("bowl", "plate")]
        if args.unseen:
            dishes += [load_dish(path, up_axis="z") for path in unseen_mesh_files()]
        settings = [PlanSettings(target=0.98, out_of_reach="max", cover_search=b) if args.threshold else
                    PlanSettings(confidence=0.9, target=0.975, out_of_reach="scale", cover_search=b) for b in budgets]
    except InputError as error:
        print(f"cover_search.py: {error}", file=sys.stderr)
        sys.exit(2)
    rows = []
    print(f"{'dish':14s} {'steps':>5s} {'presses':>7s} {'bound':>5s} {'covered':>8s} {'path m':>7s} "
          f"{'cover s':>7s} {'plan s':>6s}")
    for dish in dishes:
        cloud = at_density(look(dish).cloud, 2048, model.spacing_range)
        for setting in settings:
            plan = plan_coverage(cloud, model, setting)
            row = dict(dish=dish.name, steps=setting.cover_search, presses=len(plan), lower_bound=plan.lower_bound,
                       coverage=plan.coverage, path_length_m=plan.path_length, cover_s=plan.timings["cover"],
                       plan_s=plan.timings["total"])
            rows.append(row)
            print(f"{dish.name:14s} {row['steps']:5d} {row['presses']:7d} {row['lower_bound']:5d} "
                  f"{row['coverage']:8.4f} {row['path_length_m']:7.3f} {row['cover_s']:7.2f} {row['plan_s']:6.2f}",
                  flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
