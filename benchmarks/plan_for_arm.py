"""Plans made for an arm against plans made without one and exported to it.

Usage: python benchmarks/plan_for_arm.py [--dishes bowl,plate] [--ycb] [--robots panda,ur5]
                                         [--distance 0.45] [--tool-offsets 0.018,0.1]

Each dish is planned as `sponge plan --dish D --confidence 0.9 --target 0.975 --out-of-reach scale`
plans it (bundled model), once as it is and once per arm and sponge holder with `--robot ARM
--object-pose X,0,0,... [--tool-offset M]` (the dish on the robot's base plane, --distance metres in
front of it). Both are exported to the arm (`sponge export`, 5 mm clearance), and what the arm can
play of each is measured by the points its played waypoints' predicted maps cover (the union of
`predicted_points`), as a share of the cloud: the free plan loses its colliding waypoints, the plan
for the arm should lose none. Also: presses, and the plan's time (the arm's press filter included).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from sponge.cli import main as sponge
from sponge.plan.plan_file import read_plan
from sponge.robot.arm import Arm
from sponge.robot.collision import CollisionChecker, plan_obstacles
from sponge.robot.export import export_plan, played

SHARED = Path(os.environ.get("SPONGE_OBJECTS", Path(__file__).resolve().parents[2] / "shared" / "objects"))
PLAN = ["--confidence", "0.9", "--target", "0.975", "--out-of-reach", "scale"]


def playable(record: dict, arm: Arm, pose: np.ndarray) -> tuple[int, int, float]:
    """Waypoints, waypoints the arm plays (reached, clear) and the share of points their maps cover."""
    checker = CollisionChecker(arm, plan_obstacles(record), pose, sponge_size=record["sponge"]["size"])
    trajectory = export_plan(record, pose, arm, checker)
    kept = [w["order"] for w in trajectory["waypoints"] if played(w)]
    covered = np.zeros(len(record["cloud"]["points"]), dtype=bool)
    for order in kept:
        covered[record["waypoints"][order]["predicted_points"]] = True
    return len(record["waypoints"]), len(kept), float(covered.mean())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dishes", default="bowl,plate")
    parser.add_argument("--ycb", action="store_true", help="also the YCB bowl and plate from ../shared/objects")
    parser.add_argument("--robots", default="panda,ur5")
    parser.add_argument("--distance", type=float, default=0.45)
    parser.add_argument("--tool-offsets", default="0.018,0.1", help="tool frame to the sponge's face (m)")
    args = parser.parse_args()
    dishes = [(name, []) for name in args.dishes.split(",") if name]
    if args.ycb:
        dishes += [(str(SHARED / f"{n}_ycb.obj"), ["--up-axis", "y"]) for n in ("bowl", "plate")]
    pose = np.eye(4)
    pose[0, 3] = args.distance
    pose_text = f"{args.distance},0,0,0,0,0,1"
    print(f"{'dish':10s} {'arm':6s} {'holder m':>8s} | free plan: {'played':>9s} {'covered':>7s} | "
          f"plan for the arm: {'played':>9s} {'covered':>7s} {'plan s':>6s}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (dish, extra) in enumerate(dishes):
            free_dir = Path(tmp) / f"{k}-free"
            assert sponge(["plan", "--dish", dish, *extra, *PLAN, "--out", str(free_dir)]) == 0
            free = read_plan(free_dir / "plan.json")
            for robot in args.robots.split(","):
                for offset in (float(o) for o in args.tool_offsets.split(",")):
                    arm = Arm(robot, tool_offset=offset)
                    out = Path(tmp) / f"{k}-{robot}-{offset}"
                    tic = time.perf_counter()
                    code = sponge(["plan", "--dish", dish, *extra, *PLAN, "--robot", robot, "--object-pose", pose_text,
                                   "--tool-offset", str(offset), "--out", str(out)])
                    seconds = time.perf_counter() - tic
                    row = dict(dish=Path(dish).stem, arm=robot, tool_offset_m=offset)
                    row["free_waypoints"], row["free_played"], row["free_covered"] = playable(free, arm, pose)
                    if code == 0:
                        record = read_plan(out / "plan.json")
                        row["arm_waypoints"], row["arm_played"], row["arm_covered"] = playable(record, arm, pose)
                        row["arm_plan_s"] = round(seconds, 1)
                        row["candidates_kept"] = record["robot"]["candidates_kept"]
                    rows.append(row)
                    arm_part = (f"{row['arm_played']:4d}/{row['arm_waypoints']:<4d} {100 * row['arm_covered']:6.2f}% "
                                f"{row['arm_plan_s']:6.1f}" if code == 0 else "  (no plan)")
                    print(f"{row['dish']:10s} {robot:6s} {offset:8.3f} | {'':11s}{row['free_played']:4d}/"
                          f"{row['free_waypoints']:<4d} {100 * row['free_covered']:6.2f}% | {'':17s}{arm_part}",
                          flush=True)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
