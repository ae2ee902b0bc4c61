#!/usr/bin/env bash
# Regenerates (or resumes) data/contact_v3.h5: contact_v2's 26 dishes and 8 randomly stretched copies
# of the two YCB meshes (4 each: `mesh.obj:5` is the mesh and 4 copies; same seed, same held-out
# dishes, so held-out figures compare with contact_v1 and contact_v2).
# It was made by running this command on a copy of data/contact_v2.h5; from scratch it makes the same
# presses (the generator is deterministic per dish), in about 2 h on two cores.
set -euo pipefail
cd "$(dirname "$0")/.."
OBJECTS=${SPONGE_OBJECTS:-../shared/objects}
[ -e data/contact_v3.h5 ] || cp data/contact_v2.h5 data/contact_v3.h5
exec .venv/bin/sponge generate \
  --dishes "bowl:6,plate:6,pan:4,square:4,$OBJECTS/bowl_ycb.obj:5,$OBJECTS/plate_ycb.obj:5" --up-axis y \
  --presses 300 --heldout bowl:1,plate:1,pan:1,square:1 --heldout-presses 60 \
  --workers 2 --seed 0 --out data/contact_v3.h5 "$@"
