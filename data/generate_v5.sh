#!/usr/bin/env bash
# Regenerates (or resumes) data/contact_v5.h5: contact_v4's 38 dishes and 8 more built-in dishes (two
# of each family: `bowl:8` is contact_v4's six bowls and two more). The held-out dishes and the seed
# are those of contact_v1 to contact_v4, so held-out figures compare. More dishes of the built-in
# families are what lifted the held-out F1 most (contact_v1 -> v2: 0.904 -> 0.926), where more
# copies of one mesh stopped paying (contact_v4).
# It was made by running this command on a copy of data/contact_v4.h5; from scratch it makes the same
# presses (the generator is deterministic per dish).
set -euo pipefail
cd "$(dirname "$0")/.."
OBJECTS=${SPONGE_OBJECTS:-../shared/objects}
[ -e data/contact_v5.h5 ] || cp data/contact_v4.h5 data/contact_v5.h5
exec .venv/bin/sponge generate \
  --dishes "bowl:8,plate:8,pan:6,square:6,$OBJECTS/bowl_ycb.obj:9,$OBJECTS/plate_ycb.obj:5" --up-axis y \
  --presses 300 --heldout bowl:1,plate:1,pan:1,square:1 --heldout-presses 60 \
  --workers 2 --seed 0 --out data/contact_v5.h5 "$@"
