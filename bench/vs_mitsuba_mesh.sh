#!/usr/bin/env bash
# Mesh scenes side by side with Mitsuba 3 (llvm_ad_rgb, path = NEE+MIS), same scene, same size,
# same spp, both on all cores:
#   flock /tmp/paintfarm-bench.lock bash bench/vs_mitsuba_mesh.sh
# (needs: apt-get install libllvm19; makes its own Mitsuba venv as bench/vs_mitsuba.sh does).
# The scenes are bench/scaling.py's (a closed room, a sphere light, a wavy grid mesh read from a
# binary PLY). Mitsuba does not count rays, so the comparison is samples/s at equal settings
# (both integrators trace one BSDF ray and one shadow ray per diffuse vertex; roulette from
# depth 5 in both); paintfarm's rays/s is printed beside it.
set -euo pipefail
cd "$(dirname "$0")/.."
SHARED=${SHARED:-$([ -d ../shared ] && echo ../shared || echo ../../shared)}  # /work/shared
MIVENV=${MITSUBA_VENV:-/tmp/mitsuba-venv}
[ -x "$MIVENV/bin/python" ] || { python3 -m venv "$MIVENV" && "$MIVENV/bin/pip" install -q mitsuba numpy; }
PY=${PYTHON:-.venv/bin/python}
SIZE=${SIZE:-96}; SPP=${SPP:-64}
OUT=$(mktemp -d)
$PY bench/scaling.py --keep "$OUT" --generate-only > /dev/null
for n in ${SCENES:-1000 1000000}; do
  scene="$OUT/grid_$n.json"
  # Twice: the first run compiles Mitsuba's kernels (Dr.Jit caches them), the second is timed.
  "$MIVENV/bin/python" "$SHARED/bench/mitsuba_ref.py" "$scene" "$OUT/mi_$n" --spp 4 --pass-spp 2 \
    --size "${SIZE}x${SIZE}" > /dev/null 2>&1
  "$MIVENV/bin/python" "$SHARED/bench/mitsuba_ref.py" "$scene" "$OUT/mi_$n" --spp "$SPP" \
    --pass-spp $((SPP / 2)) --size "${SIZE}x${SIZE}" > /dev/null 2>&1
  $PY -m service.cli bench "$scene" --spp "$SPP" --size "${SIZE}x${SIZE}" --json > "$OUT/pf_$n.json"
  $PY - "$OUT/mi_$n.json" "$OUT/pf_$n.json" "$n" <<'PYEOF'
import json, sys
mi, pf, n = json.load(open(sys.argv[1])), json.load(open(sys.argv[2])), sys.argv[3]
mi_sps = mi["width"] * mi["height"] * mi["spp"] / mi["seconds"]
print(f"{n:>8} triangles: mitsuba {mi_sps:>10,.0f} samples/s ({mi['seconds']} s); paintfarm "
      f"{pf['samples_per_s']:>10,} samples/s, {pf['rays_per_s']:,} rays/s ({pf['rays_per_sample']} rays/sample); "
      f"paintfarm / mitsuba = {pf['samples_per_s'] / mi_sps:.2f}")
PYEOF
done
