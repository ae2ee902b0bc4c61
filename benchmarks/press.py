"""Presses per minute on the built-in bowl at random points and yaws, with 1 and 2 worker processes.

Usage: python benchmarks/press.py [--presses 40] [--workers 1,2] [--seed 0]

Both runs press the same (point, yaw) list; the time is end to end (process start, scene build,
all presses), so it is what a user of ``sponge generate`` would see.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import statistics
import time

import numpy as np

_scene = None
_cloud = None


def _init():
    global _scene, _cloud
    from sponge.geometry.dishes import make_dish
    from sponge.perception.camera import capture
    from sponge.sim.scene import PressScene

    dish = make_dish("bowl")
    _cloud = capture(dish)
    _scene = PressScene(dish)


def _press(job):
    from sponge.sim.press import press

    index, yaw = job
    result = press(_scene, _cloud, index, yaw)
    return result.converged, result.wall_time, result.steps


def run(jobs, workers):
    began = time.perf_counter()
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init) as pool:
        results = pool.map(_press, jobs, chunksize=1)
    elapsed = time.perf_counter() - began
    return elapsed, results


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=40)
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    jobs = [(int(i), float(y)) for i, y in zip(rng.integers(0, 2048, args.presses),
                                               rng.uniform(-np.pi / 2, np.pi / 2, args.presses))]
    print(f"# sponge press benchmark: built-in bowl, {args.presses} random presses, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus")
    rates = {}
    for workers in [int(w) for w in args.workers.split(",")]:
        elapsed, results = run(jobs, workers)
        converged = sum(r[0] for r in results)
        rates[workers] = 60 * len(jobs) / elapsed
        print(f"workers={workers}: {rates[workers]:.1f} presses/min end to end ({elapsed:.1f} s), "
              f"median press {statistics.median(r[1] for r in results):.2f} s, "
              f"median steps {statistics.median(r[2] for r in results):.0f}, converged {converged}/{len(jobs)}")
    if 1 in rates and len(rates) > 1:
        best = max(rates)
        print(f"speed-up with {best} workers: {rates[best] / rates[1]:.2f}x")


if __name__ == "__main__":
    main()
