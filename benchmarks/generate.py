"""End-to-end presses per minute of `sponge generate` with 1 and 2 workers.

Usage: python benchmarks/generate.py [--presses 12] [--dishes bowl:1,plate:1]

Runs the real command (new process, dish sampling, camera, scene builds, saves) into a temporary
file and divides the presses it simulated by the wall time, next to the median physics time per
press, so that the pipeline's overhead on top of the physics is visible.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sponge.data import dataset_file


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presses", type=int, default=12, help="converged presses per dish")
    parser.add_argument("--dishes", default="bowl:1,plate:1")
    parser.add_argument("--workers", default="1,2")
    args = parser.parse_args()
    print(f"# sponge generate benchmark: {args.dishes}, {args.presses} converged presses per dish")
    rates = {}
    for workers in [int(w) for w in args.workers.split(",")]:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "bench.h5"
            began = time.perf_counter()
            subprocess.run([sys.executable, "-m", "sponge.cli", "generate", "--dishes", args.dishes,
                            "--presses", str(args.presses), "--workers", str(workers), "--quiet",
                            "--out", str(out)], check=True, stdout=subprocess.DEVNULL)
            elapsed = time.perf_counter() - began
            data = dataset_file.load(out)
        presses = data.totals()["presses"]
        physics = [float(t) for d in data.dishes.values() for t in d.presses["wall_time"]]
        rates[workers] = 60 * presses / elapsed
        ideal = 60 * workers / statistics.mean(physics)
        print(f"workers={workers}: {rates[workers]:.1f} presses/min end to end ({presses} presses in {elapsed:.1f} s); "
              f"physics alone {ideal:.1f}/min (mean press {statistics.mean(physics):.2f} s); "
              f"pipeline efficiency {rates[workers] / ideal:.0%}")
    if 1 in rates and len(rates) > 1:
        print(f"speed-up with {max(rates)} workers: {rates[max(rates)] / rates[1]:.2f}x")


if __name__ == "__main__":
    main()
