#!/usr/bin/env bash
# Trains the bundled local model (height-map U-Net, on the largest dataset contact_v5) and the paper
# baseline (Qi et al.'s PointNet, on the same data; kept in data/candidates/paper_qi_v5), and the
# distilled candidate of the bundled model (data/candidates/hm_v5_distilled), as recorded in
# src/sponge/model/weights/local/card.json, the candidates' cards and BENCHMARKS.md.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out/models
.venv/bin/sponge train --data data/contact_v5.h5 --arch local --backbone heightmap --out out/models/hm_v5 \
  --epochs 36 --max-minutes 40 > out/models/hm_v5.log 2>&1
cp out/models/hm_v5/model.pt out/models/hm_v5/card.json src/sponge/model/weights/local/
# The paper baseline in two runs: 12 epochs at Qi et al.'s 1e-3, then 8 more from those weights at
# 1e-4 (a restart at 5e-4 raised the training loss for three epochs; BENCHMARKS.md).
.venv/bin/sponge train --data data/contact_v5.h5 --arch paper --out out/models/paper_qi_v5_12 \
  --epochs 12 --max-minutes "${PAPER_MINUTES:-100}" > out/models/paper_qi_v5_12.log 2>&1
.venv/bin/sponge train --data data/contact_v5.h5 --arch paper --init out/models/paper_qi_v5_12 \
  --out out/models/paper_qi_v5 --epochs 8 --lr 1e-4 --max-minutes 62 > out/models/paper_qi_v5.log 2>&1
# The distilled candidate: the bundled model's recipe distilled from it through both mirror views
# (data/candidates/hm_v5_mirror_distilled), then from both at another seed; then its logits scaled so
# that its confident mistakes are as rare as the bundled model's, for which --confidence 0.9 was set
# (the distilled probabilities are softer: unscaled, it planned 18% more presses).
.venv/bin/sponge train --data data/contact_v5.h5 --arch local --backbone heightmap \
  --out out/models/hm_v5_mirror_distilled --epochs 36 --max-minutes 60 --teacher out/models/hm_v5 \
  > out/models/hm_v5_mirror_distilled.log 2>&1
.venv/bin/sponge train --data data/contact_v5.h5 --arch local --backbone heightmap \
  --out out/models/hm_v5_distilled_soft --epochs 36 --max-minutes 60 --seed 2 \
  --teacher out/models/hm_v5 out/models/hm_v5_mirror_distilled > out/models/hm_v5_distilled_soft.log 2>&1
.venv/bin/python data/match_confidence.py --data data/contact_v5.h5 --model out/models/hm_v5_distilled_soft \
  --like out/models/hm_v5 --out out/models/hm_v5_distilled
