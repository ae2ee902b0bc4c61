"""How repeatable the physics' contact labels are: a press against the same press nudged a little.

Usage: python benchmarks/labels.py [--presses 30] [--ycb] [--seed 0]

For random (point, yaw) presses on each dish, the press is repeated with the yaw turned by 1 and
3 degrees, the contact point moved 1 mm along the surface, and the press direction tilted by
1 degree. F1 between the nudged and the original labels (micro over the converged pairs) says how
much a label depends on things no model can see in a point cloud; the bundled model's F1 against
the original labels of the same presses is printed beside it. MuJoCo is deterministic: an
unchanged press gives the same labels, so every disagreement comes from the nudge.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

import numpy as np

from sponge.geometry.mesh_io import resolve_dish
from sponge.model.base import contact_metrics
from sponge.model.nets import load_model
from sponge.perception.camera import PointCloud, capture
from sponge.sim.frames import tool_rotation
from sponge.sim.press import press
from sponge.sim.scene import PressScene

YCB = Path(__file__).resolve().parents[2] / "shared" / "objects"


def nudged(cloud: PointCloud, index: int, shift: float = 0.0, tilt_deg: float = 0.0, seed: int = 0) -> PointCloud:
    """The cloud with point ``index`` moved ``shift`` m along its tangent plane and its normal tilted."""
    rng = np.random.default_rng(seed)
    axes = tool_rotation(cloud.normals[index], rng.uniform(-np.pi, np.pi))
    points, normals = cloud.points.copy(), cloud.normals.copy()
    points[index] += shift * axes[:, 0]
    normal = np.cos(np.radians(tilt_deg)) * axes[:, 2] + np.sin(np.radians(tilt_deg)) * axes[:, 1]
    normals[index] = normal / np.linalg.norm(normal)
    return dataclasses.replace(cloud, points=points, normals=normals)


NUDGES = {
    "yaw +1 deg": dict(yaw=np.radians(1.0)),
    "yaw +3 deg": dict(yaw=np.radians(3.0)),
    "point moved 1 mm": dict(shift=0.001),
    "normal tilted 1 deg": dict(tilt_deg=1.0),
}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=30)
    parser.add_argument("--ycb", action="store_true", help="also the YCB bowl and plate from ../shared/objects")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    names = ["bowl", "plate"] + ([str(YCB / "bowl_ycb.obj"), str(YCB / "plate_ycb.obj")] if args.ycb else [])
    model = load_model("default")
    print(f"# label repeatability: {args.presses} presses per dish, {os.cpu_count()} cpus")
    pairs = {name: ([], []) for name in NUDGES}
    scored = ([], [])
    for name in names:
        dish = resolve_dish(name, "y" if name.endswith(".obj") else "z")
        cloud = capture(dish)
        scene = PressScene(dish)
        rng = np.random.default_rng(args.seed)
        dish_pairs = {n: ([], []) for n in NUDGES}
        for k in range(args.presses):
            index, yaw = int(rng.integers(len(cloud))), float(rng.uniform(-np.pi / 2, np.pi / 2))
            base = press(scene, cloud, index, yaw)
            if not base.converged:
                continue
            scored[0].append(model.predict(cloud, [index], [yaw])[0] >= model.threshold)
            scored[1].append(base.contact)
            for nudge, change in NUDGES.items():
                moved = nudged(cloud, index, change.get("shift", 0.0), change.get("tilt_deg", 0.0), seed=k)
                other = press(scene, moved, index, yaw + change.get("yaw", 0.0))
                if other.converged:
                    for store in (pairs[nudge], dish_pairs[nudge]):
                        store[0].append(other.contact)
                        store[1].append(base.contact)
        short = Path(name).stem
        figures = ", ".join(f"{n} {contact_metrics(np.array(a), np.array(b))['f1']:.3f}"
                            for n, (a, b) in dish_pairs.items() if a)
        print(f"{short}: F1 nudged vs original: {figures}", flush=True)
    for nudge, (a, b) in pairs.items():
        m = contact_metrics(np.array(a), np.array(b))
        print(f"all dishes, {nudge}: F1 {m['f1']:.3f}, IoU {m['iou']:.3f} over {m['maps']} pairs")
    m = contact_metrics(np.array(scored[0]), np.array(scored[1]))
    print(f"bundled model against the original labels of the same presses: F1 {m['f1']:.3f} over {m['maps']} maps")


if __name__ == "__main__":
    main()
