#!/usr/bin/env bash
# Does the mesh kernel compile faster with triangles in Embree? A fresh kernel cache for every
# run: `paintfarm bench` (8x8, 1 spp, 1 worker) of bench/scaling.py's 1k-triangle room reports
# compile_s, the seconds to compile its tile kernel; the BVH (PAINTFARM_EMBREE=off) and Embree
# alternate, REPEAT times each:
#   flock /tmp/paintfarm-bench.lock bash bench/embree_compile.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
REPEAT=${REPEAT:-2}
OUT=$(mktemp -d)
$PY bench/scaling.py --keep "$OUT" --generate-only > /dev/null
echo "$(uname -m) $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
for i in $(seq "$REPEAT"); do
  for mode in off on; do
    PAINTFARM_EMBREE=$mode PAINTFARM_CACHE_DIR=$(mktemp -d -p "$OUT") $PY -m service.cli bench \
      "$OUT/grid_1000.json" --spp 1 --size 8x8 --workers 1 --json \
      | $PY -c "import json,sys; r=json.loads(sys.stdin.read().splitlines()[-1]); print(f\"{r['triangles']:>6}: compile {r['compile_s']:.1f} s\")"
  done
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
