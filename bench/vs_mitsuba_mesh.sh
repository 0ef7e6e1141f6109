#!/usr/bin/env bash
# Mesh scenes side by side with Mitsuba 3 (llvm_ad_rgb, path = NEE+MIS), same scene, same size,
# same spp, both on all cores, REPEAT times alternately (medians):
#   flock /tmp/paintfarm-bench.lock env REPEAT=3 bash bench/vs_mitsuba_mesh.sh
# (needs: apt-get install libllvm19; makes its own Mitsuba venv as bench/vs_mitsuba.sh does).
# The scenes are bench/scaling.py's (a closed room, a sphere light, a wavy grid mesh read from a
# binary PLY, or with SCENES=blob_obj a closed bumpy ball of 81,920 triangles read from an OBJ). Mitsuba does not count rays, so the comparison is samples/s at equal settings
# (both integrators trace one BSDF ray and one shadow ray per diffuse vertex; roulette from
# depth 5 in both); paintfarm's rays/s is printed beside it.
set -euo pipefail
cd "$(dirname "$0")/.."
SHARED=${SHARED:-$([ -d ../shared ] && echo ../shared || echo ../../shared)}  # /work/shared
MIVENV=${MITSUBA_VENV:-/tmp/mitsuba-venv}
[ -x "$MIVENV/bin/python" ] || { python3 -m venv "$MIVENV" && "$MIVENV/bin/pip" install -q mitsuba numpy; }
PY=${PYTHON:-.venv/bin/python}
SIZE=${SIZE:-96}; SPP=${SPP:-64}
echo "machine: $(uname -m), $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
OUT=$(mktemp -d)
$PY bench/scaling.py --keep "$OUT" --generate-only > /dev/null
for n in ${SCENES:-1000 1000000}; do
  # A number names a grid of that many triangles; blob_obj is the OBJ model (bench/scaling.py).
  scene="$OUT/grid_$n.json"
  [ -f "$scene" ] || scene="$OUT/$n.json"
  # The first run compiles Mitsuba's kernels (Dr.Jit caches them) and is not timed; then REPEAT
  # timed runs of each, alternating, so that a shared machine's load falls on both alike.
  "$MIVENV/bin/python" "$SHARED/bench/mitsuba_ref.py" "$scene" "$OUT/mi_$n" --spp 4 --pass-spp 2 \
    --size "${SIZE}x${SIZE}" > /dev/null 2>&1
  for r in $(seq "${REPEAT:-1}"); do
    "$MIVENV/bin/python" "$SHARED/bench/mitsuba_ref.py" "$scene" "$OUT/mi_${n}_$r" --spp "$SPP" \
      --pass-spp $((SPP / 2)) --size "${SIZE}x${SIZE}" > /dev/null 2>&1
    $PY -m service.cli bench "$scene" --spp "$SPP" --size "${SIZE}x${SIZE}" --json > "$OUT/pf_${n}_$r.json"
  done
  $PY - "$OUT" "$n" "${REPEAT:-1}" <<'PYEOF'
import json, statistics, sys
out, n, repeat = sys.argv[1], sys.argv[2], int(sys.argv[3])
mi = [json.load(open(f"{out}/mi_{n}_{r}.json")) for r in range(1, repeat + 1)]
pf = [json.load(open(f"{out}/pf_{n}_{r}.json")) for r in range(1, repeat + 1)]
mi_sps = [m["width"] * m["height"] * m["spp"] / m["seconds"] for m in mi]
pf_sps = [p["samples_per_s"] for p in pf]
ratios = [p / m for p, m in zip(pf_sps, mi_sps)]
print(f"{n:>8}: mitsuba {statistics.median(mi_sps):>10,.0f} samples/s; paintfarm "
      f"{statistics.median(pf_sps):>10,.0f} samples/s, {statistics.median(p['rays_per_s'] for p in pf):,.0f} "
      f"rays/s ({pf[0]['rays_per_sample']} rays/sample, {pf[0]['triangles']}); paintfarm / mitsuba = "
      f"{statistics.median(ratios):.2f} (runs {', '.join(f'{r:.2f}' for r in ratios)})")
PYEOF
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
