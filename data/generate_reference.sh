#!/usr/bin/env bash
# Regenerates (or resumes) the reference contact dataset. Safe to kill and rerun at any time.
set -euo pipefail
cd "$(dirname "$0")/.."
OBJECTS=${SPONGE_OBJECTS:-../shared/objects}
exec .venv/bin/sponge generate \
  --dishes "bowl:3,plate:3,pan:2,square:2,$OBJECTS/bowl_ycb.obj,$OBJECTS/plate_ycb.obj" --up-axis y \
  --presses 300 --heldout bowl:1,plate:1,pan:1,square:1 --heldout-presses 60 \
  --workers 2 --seed 0 --out data/contact_v1.h5 "$@"
