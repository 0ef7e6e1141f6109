#!/usr/bin/env bash
# Side-by-side speed of paintfarm and the careful C++ baseline on the lecture's algorithm.
#   bash bench/vs_cpp.sh [WIDTH HEIGHT SPP]      (default 256 256 64)
# Runs each configuration alternately, REPEAT times, and prints the median samples/s and ratios.
set -euo pipefail
cd "$(dirname "$0")/.."
W=${1:-256}; H=${2:-256}; SPP=${3:-64}; REPEAT=${REPEAT:-3}
SRC=${CPP_BASELINE:-../shared/bench/cpp_baseline.cpp}
BIN=$(mktemp -d)/cpp_baseline
g++ -O3 -march=native -fopenmp "$SRC" -o "$BIN"
PY=${PYTHON:-.venv/bin/python}
$PY -m service.cli bench smallpaint_lecture.json --size ${W}x${H} --spp 1 --workers 1 --json >/dev/null  # compile once
for i in $(seq "$REPEAT"); do
  echo "cpp1 $(OMP_NUM_THREADS=1 "$BIN" "$W" "$H" "$SPP" | awk '{print $4}')"
  echo "py1 $($PY -m service.cli bench smallpaint_lecture.json --size ${W}x${H} --spp "$SPP" --workers 1 --json | $PY -c 'import json,sys; print(json.load(sys.stdin)["samples_per_s"])')"
  echo "cpp2 $(OMP_NUM_THREADS=2 "$BIN" "$W" "$H" "$SPP" | awk '{print $4}')"
  echo "py2 $($PY -m service.cli bench smallpaint_lecture.json --size ${W}x${H} --spp "$SPP" --workers 2 --json | $PY -c 'import json,sys; print(json.load(sys.stdin)["samples_per_s"])')"
done | $PY bench/summarize_vs_cpp.py
