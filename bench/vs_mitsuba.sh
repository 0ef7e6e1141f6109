#!/usr/bin/env bash
# Equal-time comparison with Mitsuba 3 (llvm_ad_rgb, path = NEE+MIS) on the smallpaint room.
#   bash bench/vs_mitsuba.sh            (needs: apt-get install libllvm19; makes its own venv)
# Renders the room in Mitsuba at 32, 128 and 512 spp (../shared/bench/mitsuba_ref.py) and with
# paintfarm's default on 2 workers, and prints relMSE x seconds for each (lower is better).
set -euo pipefail
cd "$(dirname "$0")/.."
SHARED=${SHARED:-../shared}
MIVENV=${MITSUBA_VENV:-/tmp/mitsuba-venv}
[ -x "$MIVENV/bin/python" ] || { python3 -m venv "$MIVENV" && "$MIVENV/bin/pip" install -q mitsuba numpy; }
PY=${PYTHON:-.venv/bin/python}
OUT=$(mktemp -d)
REF=$SHARED/refs/smallpaint_256
for spp in 32 128 512; do
  "$MIVENV/bin/python" "$SHARED/bench/mitsuba_ref.py" "$SHARED/scenes/smallpaint.json" "$OUT/mi_$spp" \
    --spp "$spp" --pass-spp $((spp / 2)) > /dev/null 2>&1
done
$PY - "$OUT" "$REF" <<'PYEOF'
import json, sys
import numpy as np
from tracer import relmse
out, ref = sys.argv[1], sys.argv[2]
R = np.load(ref + ".npy").astype(float); V = np.load(ref + ".var.npy")
for spp in (32, 128, 512):
    meta = json.load(open(f"{out}/mi_{spp}.json"))
    e = relmse(np.load(f"{out}/mi_{spp}.npy").astype(float), R, V)
    print(f"mitsuba {spp:4d} spp {meta['seconds']:6.1f} s relMSE {e:.4g} relMSE x s {e * meta['seconds']:.4g}")
PYEOF
for budget in 5 20; do
  $PY -m service.cli convergence --reference "$REF.exr" --reference-variance "$REF.var.npy" \
    --seconds "$budget" -o "$OUT/pf_$budget" --configs default | grep "^default"
done
