"""Contact maps per second, batched, for the local and the paper model on a 2048-point cloud.

Usage: python benchmarks/predict.py [--maps 512] [--repeats 3] [--model default] [--batches 1,2,4,8,16,32,64]

The nets run in one process on the same candidates (random points and yaws on the built-in bowl):
the local model (``--model``), untrained nets of the local model's other shapes (the height map with
either symmetry, the PointNet backbone it had before the height map), the paper's PointNet (Qi et
al.'s segmentation network) and the compact PointNet that stood for it until 2026-12-25. Each
net is timed at every batch size (maps per forward pass) and compared at its fastest, the way
``predict`` runs it by default (``NetConfig.predict_batch``); the figure is the median over repeats,
and the ratios are what to compare. Each repeat is a round that times every net at every batch
once, so that the shared host's changing load falls on all nets alike.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from sponge.geometry.dishes import make_dish
from sponge.model.nets import LearnedContact, NetConfig, build_net, load_model, native_bf16
from sponge.model.rigid import RigidFootprint
from sponge.perception.camera import capture


def maps_per_second(model, cloud, indices, yaws, repeats):
    """Maps per second of a model without batches (the rigid footprint), median over ``repeats``."""
    model.predict(cloud, indices[:8], yaws[:8])  # warm up
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        model.predict(cloud, indices, yaws)
        times.append(time.perf_counter() - began)
    return len(indices) / statistics.median(times)


def interleaved_rates(models, cloud, indices, yaws, repeats, batches):
    """{(name, batch): maps/s}, median over ``repeats`` rounds; each round times every net at every batch once.

    Round by round rather than net by net, so that a change of the shared host's load over the run
    (minutes) falls on every net alike instead of on whichever was being timed.
    """
    times = {(name, b): [] for name in models for b in batches}
    for name, model in models.items():
        for b in batches:
            model.predict(cloud, indices[:8], yaws[:8], batch=b)  # warm up
    for _ in range(repeats):
        for name, model in models.items():
            for b in batches:
                began = time.perf_counter()
                model.predict(cloud, indices, yaws, batch=b)
                times[name, b].append(time.perf_counter() - began)
    return {key: len(indices) / statistics.median(t) for key, t in times.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--model", default="default", help="local model folder (default: bundled)")
    parser.add_argument("--batches", default="1,2,4,8,16,32,64", help="batch sizes to time each net at")
    args = parser.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    cloud = capture(make_dish("bowl"))
    rng = np.random.default_rng(0)
    indices = rng.integers(0, len(cloud), args.maps)
    yaws = rng.uniform(-np.pi / 2, np.pi / 2, args.maps)
    local = load_model(args.model)
    models = {"local": local}
    for name, config in (("heightmap-average", NetConfig(symmetry="average")),
                         ("heightmap-canonical", NetConfig(symmetry="canonical")),
                         ("local-pointnet", NetConfig(arch="local", backbone="pointnet")),
                         ("paper-compact", NetConfig(arch="paper", paper_net="compact")),
                         ("paper", NetConfig(arch="paper"))):
        models[name] = LearnedContact(build_net(config), config)
    print(f"# predict benchmark: built-in bowl, {len(cloud)} points, {args.maps} maps, "
          f"torch {torch.__version__}, {torch.get_num_threads()} threads, native bf16: {native_bf16()}, "
          f"local backbone: {local.config.backbone}, symmetry: {local.config.symmetry}")
    rates = {}
    precisions = ("fp32", "bf16") if native_bf16() else ("fp32",)  # emulated bfloat16 is slow and never used
    for precision in precisions:
        for model in models.values():
            model.bf16 = precision == "bf16"
        by_key = interleaved_rates(models, cloud, indices, yaws, args.repeats, batches)
        for name, model in models.items():
            by_batch = {b: by_key[name, b] for b in batches}
            best = max(by_batch, key=by_batch.get)
            rates[name, precision] = by_batch[best]
            print(f"{name} {precision}: {by_batch[best]:.0f} maps/s at batch {best} (default "
                  f"{model.config.predict_batch}); " + ", ".join(f"{b}: {r:.0f}" for b, r in by_batch.items()))
        paper = rates["paper", precision]
        print(f"over paper ({precision}): " + ", ".join(f"{name} {rates[name, precision] / paper:.1f}x"
                                                       for name in models if name != "paper"))
    print(f"rigid: {maps_per_second(RigidFootprint(), cloud, indices, yaws, args.repeats):.0f} maps/s")
    if "bf16" in precisions:
        print(f"local bf16 / fp32: {rates['local', 'bf16'] / rates['local', 'fp32']:.2f}x")


if __name__ == "__main__":
    main()
