"""How the slides of one benchmark plan go: reached cleanly, stopped, or re-pressed, per turn limit.

Usage: python benchmarks/slides.py [--dish ../shared/objects/bowl_ycb.obj] [--up-axis y] [--seed 1]
       [--placement 0] [--max-turn none,0.5] [--pairs N]

The plan is the goal benchmark's (`sponge benchmark ... --target 0.975 --confidence 0.9
--out-of-reach scale`, bundled model) for that placement. For every pair of consecutive presses
whose slide would not lift, the first is pressed afresh and the sponge slid to the second with
``slide(max_turn_deg=...)``: the outcome of each slide, and the share of the cloud all slides touch.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np
import torch

from sponge.check.benchmark import (BenchmarkSpec, _learned_models, _model, benchmark_spacing, benchmark_sponge,
                                    placed_cloud)
from sponge.geometry.mesh_io import resolve_dish
from sponge.plan.planner import PlanSettings, plan_coverage
from sponge.sim.press import press
from sponge.sim.scene import PressScene
from sponge.sim.slide import SurfaceGraph, slide, slide_lifts


def outcome(result) -> str:
    if not result.failure:
        return "clean"
    if result.failure.startswith("slide stopped"):
        return "stopped"
    return "re-pressed"  # arrived, but its force did not settle


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dish", default="../shared/objects/bowl_ycb.obj")
    parser.add_argument("--up-axis", default="y")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--placement", type=int, default=0)
    parser.add_argument("--max-turn", default="none,0.5", help="turn limits in degrees a step; none: no limit")
    parser.add_argument("--pairs", type=int, default=None, help="only the first N pairs (a quick look)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    spec = BenchmarkSpec(dishes=(args.dish,), up_axis=args.up_axis, target=0.975, confidence=0.9,
                         out_of_reach="scale", seed=args.seed)
    learned = _learned_models(spec)
    sponge = benchmark_sponge(learned)
    dish, cloud = placed_cloud(resolve_dish(args.dish, args.up_axis), args.dish, args.seed, args.placement,
                               spec.points, benchmark_spacing(learned))
    settings = PlanSettings(planner="ilp", target=spec.target, seed=args.seed + args.placement,
                            confidence=spec.confidence, out_of_reach=spec.out_of_reach)
    plan = plan_coverage(cloud, _model("local", dish, learned, sponge), settings, sponge=sponge)
    graph = SurfaceGraph(cloud)
    scene = PressScene(dish, sponge)
    pairs = list(zip(plan.indices[:-1], plan.yaws[:-1], plan.indices[1:], plan.yaws[1:]))[:args.pairs]
    print(f"{args.dish} seed {args.seed} #{args.placement}: {len(plan)} presses, {len(pairs)} pairs")
    for limit in args.max_turn.split(","):
        turn = None if limit == "none" else float(limit)
        counts, swept, began = collections.Counter(), np.zeros(len(cloud), dtype=bool), time.perf_counter()
        for a, ya, b, yb in pairs:
            if slide_lifts(scene, graph, a, ya, b, yb):
                counts["lifted"] += 1
            elif not press(scene, cloud, a, ya).converged:
                counts["start failed"] += 1
            else:
                result = slide(scene, cloud, a, ya, b, yb, max_turn_deg=turn, graph=graph)
                counts[outcome(result)] += 1
                swept |= result.swept
        slid = sum(counts[k] for k in ("clean", "stopped", "re-pressed"))
        print(f"max turn {limit:>5} deg a step: clean {counts['clean']} of {slid} slides, stopped "
              f"{counts['stopped']}, re-pressed {counts['re-pressed']} (lifted {counts['lifted']}, start failed "
              f"{counts['start failed']}); slides touch {swept.mean():.1%} of the cloud; "
              f"{time.perf_counter() - began:.0f} s")


if __name__ == "__main__":
    main()
