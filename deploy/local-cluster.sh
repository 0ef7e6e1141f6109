#!/usr/bin/env bash
# Start a Dask scheduler, two Dask workers and the paintfarm service on this host, in the
# foreground; Ctrl-C (or SIGTERM) stops all of them.
#   deploy/local-cluster.sh [--scheduler-port 8786] [--service-port 8000] [--data-dir DIR] [--workers 2]
# PYTHON selects the interpreter (default: the one on PATH, which must have paintfarm installed).
set -euo pipefail
SCHED_PORT=8786; SERVICE_PORT=8000; DATA_DIR=paintfarm-data; WORKERS=2
while [ $# -gt 0 ]; do
  case "$1" in
    --scheduler-port) SCHED_PORT=$2; shift 2 ;;
    --service-port) SERVICE_PORT=$2; shift 2 ;;
    --data-dir) DATA_DIR=$2; shift 2 ;;
    --workers) WORKERS=$2; shift 2 ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
PYTHON=${PYTHON:-python3}
ADDR="tcp://127.0.0.1:$SCHED_PORT"
pids=()
cleanup() { kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; }
trap cleanup EXIT INT TERM

"$PYTHON" -m distributed.cli.dask_scheduler --host 127.0.0.1 --port "$SCHED_PORT" --no-dashboard &
pids+=($!)
for _ in $(seq "$WORKERS"); do
  "$PYTHON" -m distributed.cli.dask_worker "$ADDR" --nworkers 1 --nthreads 1 --no-dashboard \
    --name "paintfarm-$RANDOM" &
  pids+=($!)
done
"$PYTHON" -m service.cli serve --host 127.0.0.1 --port "$SERVICE_PORT" --data-dir "$DATA_DIR" \
  --scheduler "$ADDR" &
pids+=($!)
wait -n "${pids[@]}"
