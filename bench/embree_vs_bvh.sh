#!/usr/bin/env bash
# Triangles through Embree against the float64 BVH, the same mesh scenes, side by side in one run:
#   flock /tmp/paintfarm-bench.lock bash bench/embree_vs_bvh.sh
# The scenes are bench/scaling.py's (a closed room of planes, a sphere light, a wavy grid mesh of
# 1k, 100k, 1M triangles read from a binary PLY). Each scene is rendered by `paintfarm bench`
# (kernel warmed first, so compile time is not in the figure) with PAINTFARM_EMBREE=off (the
# float64 BVH) and then on, alternating, REPEAT times; the best of each is printed with the ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
SIZE=${SIZE:-96}; SPP=${SPP:-16}; WORKERS=${WORKERS:-2}; REPEAT=${REPEAT:-2}
OUT=$(mktemp -d)
$PY bench/scaling.py --keep "$OUT" --generate-only > /dev/null
echo "$(uname -m) $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); ${SIZE}x${SIZE}, $SPP spp, $WORKERS workers"
for n in ${SCENES:-1000 100000 1000000}; do
  for i in $(seq "$REPEAT"); do
    PAINTFARM_EMBREE=off $PY -m service.cli bench "$OUT/grid_$n.json" --spp "$SPP" --size "${SIZE}x${SIZE}" \
      --workers "$WORKERS" --json >> "$OUT/bvh_$n.jsonl"
    $PY -m service.cli bench "$OUT/grid_$n.json" --spp "$SPP" --size "${SIZE}x${SIZE}" \
      --workers "$WORKERS" --json >> "$OUT/embree_$n.jsonl"
  done
  $PY - "$OUT/bvh_$n.jsonl" "$OUT/embree_$n.jsonl" "$n" <<'PYEOF'
import json, sys
runs = [[json.loads(l) for l in open(p)] for p in sys.argv[1:3]]
best = [max(r, key=lambda x: x["samples_per_s"]) for r in runs]
assert [b["triangles"] for b in best] == ["bvh", "embree"], [b["triangles"] for b in best]
b, e = best
print(f"{sys.argv[3]:>8} triangles: BVH {b['samples_per_s']:>9,} samples/s {b['rays_per_s']:>11,} rays/s; "
      f"Embree {e['samples_per_s']:>9,} samples/s {e['rays_per_s']:>11,} rays/s; Embree / BVH = "
      f"{e['samples_per_s'] / b['samples_per_s']:.2f} (runs: BVH {[r['samples_per_s'] for r in runs[0]]}, "
      f"Embree {[r['samples_per_s'] for r in runs[1]]})")
PYEOF
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
