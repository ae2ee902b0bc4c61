"""Scale a height-map model's logits so that its confident mistakes are as rare as a reference model's.

`sponge plan --confidence c` counts a press as sure to touch a point where its probability is at
least c. A model whose probabilities are softer than those the confidence was set for plans more
presses at the same c (a distilled model, whose targets are means of its teachers: 18% more on the
goal benchmark's placements, BENCHMARKS.md). This finds the smallest scale T on a grid (1.00, 1.05,
...) at which the model's share of validation points the sponge did not touch but that get
p >= 0.9 reaches the reference model's, and writes the model with its last layer x T and its
threshold moved with it: the same maps up to a monotone change of each probability, so the same
F1 at the threshold (to rounding).

Usage: python data/match_confidence.py --data data/contact_v5.h5 --model DIR --like REF_DIR --out DIR
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import torch

from sponge.data import dataset_file
from sponge.model.nets import LearnedContact, build_net, load_model
from sponge.model.train import _arrays

CONFIDENCE = 0.9  # the goal benchmark's --confidence


@torch.no_grad()
def scored_logits(model, x, m):
    """Logits of the points within the sponge's reach."""
    net = model.inference_net
    z = torch.cat([net(x[i:i + 64], m[i:i + 64]).float() for i in range(0, len(x), 64)])
    return z[m & (x[..., 6] > 0.5)]


def smallest_scale(untouched_logits: torch.Tensor, reference_share: float) -> tuple[float, float]:
    """The first scale of 1.00, 1.05, ... 3.00 at which as large a share of ``untouched_logits`` as
    ``reference_share`` reaches p >= ``CONFIDENCE``, and that share."""
    for scale in np.round(np.arange(1.0, 3.0001, 0.05), 2):
        share = float((torch.sigmoid(untouched_logits * scale) >= CONFIDENCE).float().mean())
        if share >= reference_share:
            break
    return float(scale), share


def scaled_model(model: LearnedContact, scale: float, card: dict) -> LearnedContact:
    """``model`` with its logits x ``scale`` (the head's last layer) and its threshold moved with them."""
    net = build_net(model.config)
    net.load_state_dict(model.net.state_dict())
    last = net.head[-1]  # the head's last linear layer gives the logit
    last.weight.data *= scale
    last.bias.data *= scale
    threshold = 1 / (1 + math.exp(-scale * math.log(model.threshold / (1 - model.threshold))))
    return LearnedContact(net, dataclasses.replace(model.config, threshold=threshold), {**card, "threshold": threshold})


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--model", required=True)
    parser.add_argument("--like", required=True, help="the reference model folder")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    model, reference = load_model(args.model), load_model(args.like)
    dataset = dataset_file.load(args.data)
    x, y, m = _arrays(dataset, "val", model.config)
    untouched = ~(y[m & (x[..., 6] > 0.5)] > 0.5)
    wrong = float((torch.sigmoid(scored_logits(reference, x, m))[untouched] >= CONFIDENCE).float().mean())
    scale, share = smallest_scale(scored_logits(model, x, m)[untouched], wrong)
    print(f"untouched points at p >= {CONFIDENCE}: reference {wrong:.5f}, model x {scale:.2f} {share:.5f}")
    card = {**model.card, "logit_scale": {"scale": scale, "like": str(args.like), "confidence": CONFIDENCE,
                                          "untouched_share": {"reference": wrong, "scaled": share},
                                          "threshold_before": model.threshold}}
    scaled = scaled_model(model, scale, card)
    scaled.save(args.out, scaled.card)
    print(f"logits x {scale:.2f}, threshold {model.threshold:.4f} -> {scaled.threshold:.4f}; written to {args.out}")


if __name__ == "__main__":
    main()
