#!/usr/bin/env bash
# Trains the bundled local model (height-map U-Net) and the paper baseline on the reference dataset,
# as recorded in src/sponge/model/weights/local/card.json and BENCHMARKS.md.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out/models
.venv/bin/sponge train --data data/contact_v1.h5 --arch local --backbone heightmap --out out/models/hm \
  --epochs 60 --max-minutes 35 > out/models/hm.log 2>&1
cp out/models/hm/model.pt out/models/hm/card.json src/sponge/model/weights/local/
.venv/bin/sponge train --data data/contact_v1.h5 --arch paper --out out/models/paper \
  --epochs 80 --max-minutes "${PAPER_MINUTES:-14}" > out/models/paper.log 2>&1
