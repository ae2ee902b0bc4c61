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
# Then train the local model further from those weights (both threads), and bundle it. (The bundled
# card says --init src/sponge/model/weights/local: that folder then held the same first-stage weights.)
.venv/bin/sponge train --data data/contact_v1.h5 --arch local --out out/models/local2 \
  --init out/models/local --epochs 40 --lr 1e-3 --max-minutes 11 > out/models/local2.log 2>&1
cp out/models/local2/model.pt out/models/local2/card.json src/sponge/model/weights/local/
