"""Prints the physical-validation figures of the simulator (the test suite asserts them).

Usage: python benchmarks/validate_sim.py [--presses 20]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from sponge.geometry.dishes import make_dish
from sponge.perception.camera import capture
from sponge.sim.press import PressSpec, press
from sponge.sim.scene import PressScene, SimSpec
from sponge.sim.sponge_body import SpongeSpec
from sponge.sim.validation import (
    RIGID_YOUNG,
    bonded_block_stiffness,
    compression_stiffness,
    grid_cloud,
    slab,
    unconfined_stiffness,
)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=20)
    args = parser.parse_args()

    print("1. flat compression, whole top face held, E = 1e4 Pa")
    for nu in (0.0, 0.45):
        spec = SpongeSpec(holder="face", poisson=nu, young=1e4)
        k = compression_stiffness(spec)
        print(f"   nu={nu}: k = {k:.0f} N/m = {k / unconfined_stiffness(spec):.3f} x E*A/h, "
              f"{k / bonded_block_stiffness(spec):.3f} x bonded-block estimate")

    bowl = make_dish("bowl")
    cloud = capture(bowl)
    radius = np.hypot(cloud.points[:, 0], cloud.points[:, 1])
    print(f"2. conformance on the built-in bowl, default E = {SpongeSpec().young:g} vs rigid E = {RIGID_YOUNG:g}")
    for where, r in (("crease", 0.038), ("wall", 0.062)):
        index = int(np.argmin(np.abs(radius - r)))
        areas = [press(PressScene(bowl, SpongeSpec(young=e)), cloud, index, 0.0).contact_area(cloud) * 1e4
                 for e in (SpongeSpec().young, RIGID_YOUNG)]
        print(f"   {where}: {areas[0]:.1f} cm^2 vs {areas[1]:.2f} cm^2 ({areas[0] / max(areas[1], 1e-9):.0f}x)")

    print("3. labelling, whole face held, flat slab, 2 mm grid")
    flat = grid_cloud(0.01)
    for count in [(12, 9, 3), (16, 12, 4), (23, 16, 5)]:
        spec = SpongeSpec(holder="face", count=count)
        result = press(PressScene(slab(), spec), flat, flat.nearest([0, 0, 0.01]), 0.0)
        inside = (np.abs(flat.points[:, 0]) <= spec.size[0] / 2) & (np.abs(flat.points[:, 1]) <= spec.size[1] / 2)
        print(f"   grid {count}: {result.contact_area(flat) * 1e4:.1f} cm^2, footprint labelled "
              f"{result.contact[inside].mean():.1%}")
    for count in [(12, 9, 3), (12, 9, 4), (16, 12, 4)]:
        result = press(PressScene(slab(), SpongeSpec(count=count)), flat, flat.nearest([0, 0, 0.01]), 0.0)
        print(f"   pad holder, grid {count}: {result.contact_area(flat) * 1e4:.1f} cm^2")

    rng = np.random.default_rng(3)
    inner = np.flatnonzero(radius < 0.078)
    indices = rng.choice(inner, args.presses, replace=False)
    yaws = rng.uniform(-np.pi / 2, np.pi / 2, args.presses)
    coarse, fine = PressScene(bowl, sim=SimSpec(timestep=0.004)), PressScene(bowl, sim=SimSpec(timestep=0.002))
    results, changes, sums = [], [], []
    for index, yaw in zip(indices, yaws):
        a = press(coarse, cloud, int(index), yaw)
        results.append(a)
        if a.converged:
            sums.append(abs(a.node_forces.sum(axis=0) @ a.tool_rotation[:, 2] - a.net_force) / a.net_force)
            b = press(fine, cloud, int(index), yaw)
            if b.converged:
                union = (a.contact | b.contact).sum()
                changes.append(1 - (a.contact & b.contact).sum() / union if union else 0.0)
    converged = [r for r in results if r.converged]
    print(f"4. node forces vs net force: max relative error {max(sums):.2e} over {len(sums)} presses")
    thin = grid_cloud(0.003, step=0.01)
    result = press(PressScene(slab(0.003)), thin, thin.nearest([0, 0, 0.003]), 0.3, PressSpec(force=15.0))
    print(f"5. 3 mm plate at 15 N: converged {result.converged}, lowest node {result.node_positions[:, 2].min() * 1e3:.2f} mm "
          f"(plate top 3 mm, flex radius 1 mm), penetration {result.max_penetration * 1e3:.2f} mm")
    print(f"6. dt 4 ms vs 2 ms: mean label change (1 - IoU) {np.mean(changes):.3f} over {len(changes)} presses, "
          f"max {max(changes):.3f}")
    print(f"7. random presses on the bowl's inner surface: {len(converged)}/{len(results)} converged; "
          f"median {statistics.median(r.wall_time for r in results):.2f} s, "
          f"median patch {statistics.median(r.contact_area(cloud) * 1e4 for r in converged):.1f} cm^2; "
          f"failures: {[r.failure.split(':')[0] for r in results if not r.converged]}")


if __name__ == "__main__":
    main()
