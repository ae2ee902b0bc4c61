"""Robot export side by side: how many of a plan's waypoints each arm reaches, and the IK's time.

Usage: python benchmarks/export.py [--dishes bowl,plate] [--ycb] [--robots panda,ur3,ur5,ur10,xarm7]
                                   [--distances 0.3,0.45,0.6,0.75] [--tool-offsets 0.018,0.1]

Each dish is planned as `sponge plan --dish D --confidence 0.9 --target 0.975 --out-of-reach scale`
plans it (bundled model); the plan is exported (`sponge export`) with the dish standing on the
robot's base plane, `--distances` metres in front of the base (along its x), unturned. Per arm and
distance and sponge holder (``--tool-offsets``: the tool frame to the sponge's face, 0.018 m a sponge
held by its top): waypoints reached (all three phases, the sponge half turned where needed) over
all dishes, how many of them keep the arm 5 mm clear of the dish and the table (``sponge export``'s
collision check), how many are half turned, the largest joint turn within a waypoint (approach ->
press -> retreat) and between waypoints, and the median export time per waypoint (IK and checks).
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
from sponge.robot.collision import CollisionChecker, plan_obstacles
from sponge.robot.export import export_plan

SHARED = Path(os.environ.get("SPONGE_OBJECTS", Path(__file__).resolve().parents[2] / "shared" / "objects"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dishes", default="bowl,plate")
    parser.add_argument("--ycb", action="store_true", help="also the YCB bowl and plate from ../shared/objects")
    parser.add_argument("--robots", default="panda,ur3,ur5,ur10,xarm7")
    parser.add_argument("--distances", default="0.3,0.45,0.6,0.75")
    parser.add_argument("--tool-offsets", default="0.018,0.1", help="tool frame to the sponge's face (m)")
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
    print(f"{'arm':7s} {'holder m':>8s} {'distance m':>10s} {'reached':>9s} {'clear':>5s} {'half turned':>11s} "
          f"{'within rad':>10s} {'between rad':>11s} {'ms / waypoint':>13s}")
    obstacles = {name: plan_obstacles(record) for name, record in plans.items()}
    rows = []
    for robot in args.robots.split(","):
        for offset in (float(o) for o in args.tool_offsets.split(",")):
            arm = Arm(robot, tool_offset=offset)
            for distance in (float(d) for d in args.distances.split(",")):
                pose = np.eye(4)
                pose[0, 3] = distance
                reached = clear = flipped = 0
                within = between = 0.0
                times = []
                for name, record in plans.items():
                    tic = time.perf_counter()
                    summary = export_plan(record, pose, arm, CollisionChecker(arm, obstacles[name], pose,
                                                                            sponge_size=record["sponge"]["size"]))["summary"]
                    times.append(1000 * (time.perf_counter() - tic) / max(1, summary["waypoints"]))
                    reached += summary["reachable"]
                    clear += summary["reachable"] - summary["colliding"]
                    flipped += summary["yaw_flipped"]
                    between = max(between, summary["max_joint_step_between_rad"])
                    within = max(within, summary["max_joint_step_within_rad"])
                row = dict(arm=robot, tool_offset_m=offset, distance_m=distance, reached=reached, clear=clear,
                           waypoints=total, half_turned=flipped, max_step_within_rad=round(within, 3),
                           max_step_between_rad=round(between, 3), ms_per_waypoint=round(statistics.median(times), 2))
                rows.append(row)
                print(f"{robot:7s} {offset:8.3f} {distance:10.2f} {reached:4d}/{total:<4d} {clear:5d} {flipped:11d} "
                      f"{within:10.2f} {between:11.2f} {row['ms_per_waypoint']:13.1f}", flush=True)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
