#!/usr/bin/env bash
# Equal-time comparison with Mitsuba 3 (llvm_ad_rgb, path = NEE+MIS) on the smallpaint room and
# on cornell_quad, side by side in one run:
#   flock /tmp/paintfarm-bench.lock bash bench/vs_mitsuba.sh
#       (needs: apt-get install libllvm19; makes its own Mitsuba venv at $MITSUBA_VENV)
# Per scene: Mitsuba at MITSUBA_SPP (../shared/bench/mitsuba_ref.py), paintfarm's default on 2
# workers at each of PF_SECONDS (`paintfarm convergence --configs default,adaptive`), relMSE x seconds
# for each (lower is better; the reference's own variance is subtracted), and the ratio
# paintfarm / Mitsuba against Mitsuba's best relMSE x s of the run (< 1: paintfarm is better).
set -euo pipefail
cd "$(dirname "$0")/.."
# ../shared beside the checkout; from a git worktree elsewhere, beside the main checkout.
SHARED=${SHARED:-../shared}
[ -d "$SHARED" ] || SHARED=$(cd "$(git rev-parse --git-common-dir)/../.." && pwd)/shared
MIVENV=${MITSUBA_VENV:-/tmp/mitsuba-venv}
[ -x "$MIVENV/bin/python" ] || { python3 -m venv "$MIVENV" && "$MIVENV/bin/pip" install -q mitsuba numpy; }
PY=${PYTHON:-.venv/bin/python}
SCENES=${SCENES:-"smallpaint cornell_quad"}
MITSUBA_SPP=${MITSUBA_SPP:-"32 128 512"}
PF_SECONDS=${PF_SECONDS:-"5 20"}
OUT=$(mktemp -d)
echo "machine: $(uname -m), $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
for scene in $SCENES; do
  REF=$SHARED/refs/${scene}_256
  for spp in $MITSUBA_SPP; do
    "$MIVENV/bin/python" "$SHARED/bench/mitsuba_ref.py" "$SHARED/scenes/$scene.json" \
      "$OUT/mi_${scene}_$spp" --spp "$spp" --pass-spp $((spp / 2)) --size 256x256 > /dev/null 2>&1
  done
  for budget in $PF_SECONDS; do
    $PY -m service.cli convergence "$SHARED/scenes/$scene.json" --reference "$REF.exr" \
      --reference-variance "$REF.var.npy" --seconds "$budget" -o "$OUT/pf_${scene}_$budget" \
      --configs default,adaptive > /dev/null
  done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
$PY - "$OUT" "$SHARED" "$SCENES" "$MITSUBA_SPP" "$PF_SECONDS" <<'PYEOF'
import csv, json, sys
import numpy as np
from tracer import relmse
out, shared, scenes, mi_spp, pf_seconds = sys.argv[1:]
print("| scene | renderer | spp | seconds | relMSE | relMSE x s | paintfarm / Mitsuba |")
print("|---|---|---|---|---|---|---|")
for scene in scenes.split():
    ref = f"{shared}/refs/{scene}_256"
    R = np.load(ref + ".npy").astype(float)
    V = np.load(ref + ".var.npy")
    mitsuba = []
    for spp in mi_spp.split():
        meta = json.load(open(f"{out}/mi_{scene}_{spp}.json"))
        e = relmse(np.load(f"{out}/mi_{scene}_{spp}.npy").astype(float), R, V)
        mitsuba.append((int(spp), meta["seconds"], e))
    best = min(s * e for _, s, e in mitsuba)
    for spp, s, e in mitsuba:
        print(f"| {scene} | Mitsuba 3 | {spp} | {s:.1f} | {e:.4g} | {s * e:.4g} | |")
    for budget in pf_seconds.split():
        rows = list(csv.DictReader(open(f"{out}/pf_{scene}_{budget}/convergence.csv")))
        for config in dict.fromkeys(r["configuration"] for r in rows):
            last = [r for r in rows if r["configuration"] == config][-1]
            s, e = float(last["seconds"]), float(last["relmse"])
            name = config.split(":")[0]
            print(f"| {scene} | paintfarm {name}, 2 workers, {budget} s budget | {last['spp']} | "
                  f"{s:.1f} | {e:.4g} | {s * e:.4g} | **{s * e / best:.2f}** |")
PYEOF
