"""How well the planner's strokes predict what a slide wipes: the physics' slides of one plan against them.

Usage: python benchmarks/slide_wipe.py [--dish plate] [--up-axis y] [--seed 0] [--placement 0]
                                       [--slides 14] [--spacings 0.015]

The plan is the goal benchmark's for that placement, without strokes (`sponge benchmark ... --planners
ilp --confidence 0.9 --target 0.985 --out-of-reach scale`, bundled model). For the first ``--slides``
pairs of consecutive presses whose slide would not lift, the first is pressed afresh and the sponge
slid to the second (``sim.slide.slide``, as ``execute --slide`` does). What the slide touched beyond
both presses' predicted footprints (the model's maps at its threshold) is compared with the stroke
``plan/strokes.py`` predicts there (the probability trusted fully, at the threshold), per course
spacing: precision and recall over the slides that reached their end.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from sponge.check.benchmark import placed_cloud
from sponge.geometry.mesh_io import resolve_dish
from sponge.model.nets import load_model
from sponge.plan.planner import PlanSettings, plan_coverage
from sponge.plan.strokes import StrokePredictor
from sponge.sim.press import press
from sponge.sim.scene import PressScene
from sponge.sim.slide import SurfaceGraph, slide, slide_lifts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dish", default="plate")
    parser.add_argument("--up-axis", default="y")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--placement", type=int, default=0)
    parser.add_argument("--slides", type=int, default=14)
    parser.add_argument("--spacings", default="0.015", help="course spacings of the predicted strokes (m)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_model("default")
    dish, cloud = placed_cloud(resolve_dish(args.dish, args.up_axis), args.dish, args.seed, args.placement, 2048,
                               model.spacing_range)
    settings = PlanSettings(planner="ilp", target=0.985, seed=args.seed + args.placement, confidence=0.9,
                            out_of_reach="scale")
    plan = plan_coverage(cloud, model, settings, sponge=model.sponge)

    def probabilities(indices, yaws):
        return model.predict(cloud, np.asarray(indices), np.asarray(yaws, dtype=float))

    footprints = probabilities(plan.indices, plan.yaws) >= model.threshold
    spacings = [float(s) for s in args.spacings.split(",")]
    strokes = {s: StrokePredictor(cloud, probabilities, lambda p: p, spacing=s, trust=1.0) for s in spacings}
    graph, scene = SurfaceGraph(cloud), PressScene(dish, model.sponge)
    totals = {s: np.zeros(2, dtype=int) for s in spacings}  # predicted, predicted and wiped
    wiped_total, slides = 0, 0
    print(f"{args.dish} seed {args.seed} #{args.placement}: {len(plan)} presses")
    print(f"{'slide':>5s} {'length cm':>9s} {'outcome':>8s} {'wiped':>6s} " + " ".join(
        f"{'pred@' + str(s):>11s} {'hit':>5s}" for s in spacings))
    for n in range(len(plan) - 1):
        if slides == args.slides:
            break
        a, ya, b, yb = plan.indices[n], plan.yaws[n], plan.indices[n + 1], plan.yaws[n + 1]
        if slide_lifts(scene, graph, a, ya, b, yb) or not press(scene, cloud, a, ya).converged:
            continue
        result = slide(scene, cloud, a, ya, b, yb, graph=graph)
        slides += 1
        beyond = ~(footprints[n] | footprints[n + 1])
        wiped = result.swept & beyond
        line = f"{n:5d} {100 * result.length:9.1f} {'reached' if not result.failure else 'stopped':>8s} {wiped.sum():6d}"
        for s in spacings:
            predicted = (strokes[s](a, ya, b, yb) >= model.threshold) & beyond
            line += f" {predicted.sum():11d} {(predicted & wiped).sum():5d}"
            if not result.failure:
                totals[s] += [predicted.sum(), (predicted & wiped).sum()]
        wiped_total += int(wiped.sum()) if not result.failure else 0
        print(line, flush=True)
    for s in spacings:
        predicted, hit = totals[s]
        print(f"spacing {s}: over the slides that reached their end, beyond both presses' footprints: "
              f"precision {hit / max(predicted, 1):.3f}, recall {hit / max(wiped_total, 1):.3f} "
              f"({predicted} predicted, {wiped_total} wiped)")


if __name__ == "__main__":
    main()
