#!/usr/bin/env bash
# Trains the bundled local model and the paper baseline on the reference dataset, side by side
# (one CPU thread each), as recorded in src/sponge/model/weights/local/card.json.
set -euo pipefail
cd "$(dirname "$0")/.."
MINUTES=${MINUTES:-14}
mkdir -p out/models
OMP_NUM_THREADS=1 .venv/bin/sponge train --data data/contact_v1.h5 --arch local --out out/models/local \
  --epochs 80 --max-minutes "$MINUTES" > out/models/local.log 2>&1 &
OMP_NUM_THREADS=1 .venv/bin/sponge train --data data/contact_v1.h5 --arch paper --out out/models/paper \
  --epochs 80 --max-minutes "$MINUTES" > out/models/paper.log 2>&1 &
wait
