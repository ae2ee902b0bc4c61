"""How far the plan's set cover is from the best cover of its candidates, and what can be proven.

Usage: python benchmarks/cover_gap.py [--dish bowl|MESH [--up-axis z]] [--target 0.98] [--seconds 600]
                                      [--integral-points]

Builds the planner's candidates and coverage matrix for a built-in dish or a mesh file, on the
cloud ``sponge plan`` sees (bundled model at its threshold), then prints the LP bound, the cover the
ILP planner picks (``ilp_cover`` with the planner's default branch-and-bound time, 0 s: the smaller
of greedy's and the LP rounding's), and what HiGHS reaches with ``--seconds``: its best cover and
its proven lower (dual) bound. Where the dual bound exceeds 1.05 x the LP bound, no cover is within
5% of the LP bound.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from scipy import optimize

from sponge.exceptions import InputError
from sponge.geometry.mesh_io import resolve_dish
from sponge.model.nets import load_model
from sponge.perception.camera import look
from sponge.perception.density import at_density
from sponge.plan.candidates import make_candidates
from sponge.plan.cover import cover_program, ilp_cover, lp_relaxation
from sponge.plan.planner import PlanSettings
from sponge.sim.press import PressSpec
from sponge.sim.sponge_body import SpongeSpec


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dish", default="bowl", help="a built-in dish's name or a mesh file")
    parser.add_argument("--up-axis", default="z", choices=["x", "y", "z"], help="the mesh file's up axis")
    parser.add_argument("--target", type=float, default=0.98)
    parser.add_argument("--seconds", type=float, default=600.0, help="HiGHS time limit")
    parser.add_argument("--integral-points", action="store_true", help="declare the point variables integral too")
    args = parser.parse_args()
    model = load_model("default")
    try:
        dish = resolve_dish(args.dish, args.up_axis)
    except InputError as error:
        print(f"cover_gap.py: {error}", file=sys.stderr)
        sys.exit(2)
    cloud = at_density(look(dish).cloud, 2048, model.spacing_range)
    settings = PlanSettings()
    candidates = make_candidates(cloud, settings.centres, settings.yaws_deg, SpongeSpec(), PressSpec(), settings.seed)
    matrix = (model.predict(cloud, candidates.indices, candidates.yaws) >= model.threshold).astype(float)
    program = cover_program(matrix, args.target, 1.0)
    bound = lp_relaxation(matrix, args.target, 1.0, program).bound
    quick = ilp_cover(matrix, args.target, settings.time_limit, program=program)
    print(f"# {args.dish}: {matrix.shape[0]} candidates x {matrix.shape[1]} points, target {args.target}")
    print(f"LP bound {bound}, the ILP planner's cover ({settings.time_limit:g} s of branch and bound) {len(quick.rows)} presses")
    if args.integral_points:
        program = {**program, "integrality": np.ones_like(program["integrality"])}
    began = time.perf_counter()
    result = optimize.milp(**program, options={"time_limit": args.seconds, "disp": False})
    best = None if result.x is None else round(result.fun)
    dual = getattr(result, "mip_dual_bound", None)
    print(f"HiGHS {time.perf_counter() - began:.0f} s: best cover {best}, proven lower bound {dual}")
    if dual is not None and dual > 1.05 * bound:
        print(f"every cover has at least {dual:.0f} presses > 1.05 x the LP bound ({1.05 * bound:.1f})")


if __name__ == "__main__":
    main()
