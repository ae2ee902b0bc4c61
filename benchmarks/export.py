"""Robot export side by side: how many of a plan's waypoints each arm reaches, and the IK's time.

Usage: python benchmarks/export.py [--dishes bowl,plate] [--ycb] [--robots panda,ur3,ur5,ur10,xarm7]
                                   [--distances 0.3,0.45,0.6,0.75]

Each dish is planned as `sponge plan --dish D --confidence 0.9 --target 0.975 --out-of-reach scale`
plans it (bundled model); the plan is exported (`sponge export`) with the dish standing on the
robot's base plane, `--distances` metres in front of the base (along its x), unturned. Per arm and
distance: waypoints reached (all three phases, the sponge half turned where needed) over all dishes,
how many are half turned, the largest joint turn within a waypoint (approach -> press -> retreat)
and between waypoints, and the median IK time per waypoint.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from sponge.cli import main as sponge
from sponge.plan.plan_file import read_plan
from sponge.robot.arm import Arm
from sponge.robot.export import export_plan

SHARED = Path(os.environ.get("SPONGE_OBJECTS", Path(__file__).resolve().parents[2] / "shared" / "objects"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dishes", default="bowl,plate")
    parser.add_argument("--ycb", action="store_true", help="also the YCB bowl and plate from ../shared/objects")
    parser.add_argument("--robots", default="panda,ur3,ur5,ur10,xarm7")
    parser.add_argument("--distances", default="0.3,0.45,0.6,0.75")
    args = parser.parse_args()
    dishes = [(name, []) for name in args.dishes.split(",") if name]
    if args.ycb:
        dishes += [(str(SHARED / f"{n}_ycb.obj"), ["--up-axis", "y"]) for n in ("bowl", "plate")]
    plans = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k, (dish, extra) in enumerate(dishes):
            out = Path(tmp) / str(k)
            assert sponge(["plan", "--dish", dish, *extra, "--confidence", "0.9", "--target", "0.975",
                           "--out-of-reach", "scale", "--out", str(out)]) == 0
            plans[Path(dish).stem] = read_plan(out / "plan.json")
    total = sum(len(r["waypoints"]) for r in plans.values())
    print(f"{total} waypoints on {', '.join(plans)}")
    print(f"{'arm':7s} {'distance m':>10s} {'reached':>9s} {'half turned':>11s} {'within rad':>10s} "
          f"{'between rad':>11s} {'ms / waypoint':>13s}")
    rows = []
    for robot in args.robots.split(","):
        arm = Arm(robot)
        for distance in (float(d) for d in args.distances.split(",")):
            pose = np.eye(4)
            pose[0, 3] = distance
            reached = flipped = 0
            within = between = 0.0
            times = []
            for record in plans.values():
                tic = time.perf_counter()
                summary = export_plan(record, pose, arm)["summary"]
                times.append(1000 * (time.perf_counter() - tic) / max(1, summary["waypoints"]))
                reached += summary["reachable"]
                flipped += summary["yaw_flipped"]
                between = max(between, summary["max_joint_step_between_rad"])
                within = max(within, summary["max_joint_step_within_rad"])
            row = dict(arm=robot, distance_m=distance, reached=reached, waypoints=total, half_turned=flipped,
                       max_step_within_rad=round(within, 3), max_step_between_rad=round(between, 3),
                       ms_per_waypoint=round(statistics.median(times), 2))
            rows.append(row)
            print(f"{robot:7s} {distance:10.2f} {reached:4d}/{total:<4d} {flipped:11d} {within:10.2f} {between:11.2f} "
                  f"{row['ms_per_waypoint']:13.1f}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
