#!/usr/bin/env bash
# Regenerates (or resumes) data/contact_v4.h5: contact_v3's 34 dishes and 4 more randomly stretched
# copies of the YCB bowl, the model's weakest kind (`mesh.obj:9` is the mesh and 8 copies, the first
# 4 of them contact_v3's; same seed, same held-out dishes, so held-out figures compare with
# contact_v1 to contact_v3). It first asked for 12 more copies (`bowl_ycb.obj:13`, `plate_ycb.obj:9`);
# at 40-57% failed draws on the stretched bowls that was a day of presses on two cores, so it was
# cut back to these before the later copies started (their empty dishes are dropped from the file).
# It was made by running this command on a copy of data/contact_v3.h5; from scratch it makes the same
# presses (the generator is deterministic per dish).
set -euo pipefail
cd "$(dirname "$0")/.."
OBJECTS=${SPONGE_OBJECTS:-../shared/objects}
[ -e data/contact_v4.h5 ] || cp data/contact_v3.h5 data/contact_v4.h5
exec .venv/bin/sponge generate \
  --dishes "bowl:6,plate:6,pan:4,square:4,$OBJECTS/bowl_ycb.obj:9,$OBJECTS/plate_ycb.obj:5" --up-axis y \
  --presses 300 --heldout bowl:1,plate:1,pan:1,square:1 --heldout-presses 60 \
  --workers 2 --seed 0 --out data/contact_v4.h5 "$@"
