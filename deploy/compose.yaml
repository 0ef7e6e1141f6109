# docker compose -f deploy/compose.yaml up --build --scale worker=4
# service: the HTTP API on :8000; scheduler: Dask; worker: one single-threaded Dask worker each.
services:
  scheduler:
    build: {context: .., dockerfile: deploy/Dockerfile}
    command: python -m distributed.cli.dask_scheduler --port 8786 --no-dashboard
  worker:
    build: {context: .., dockerfile: deploy/Dockerfile}
    command: python -m distributed.cli.dask_worker tcp://scheduler:8786 --nworkers 1 --nthreads 1 --no-dashboard
    depends_on: [scheduler]
    stop_grace_period: 5s
    init: true
  service:
    build: {context: .., dockerfile: deploy/Dockerfile}
    command: paintfarm serve --host 0.0.0.0 --port 8000 --data-dir /data --scheduler tcp://scheduler:8786
    ports: ["8000:8000"]
    volumes: ["paintfarm-data:/data"]
    depends_on: [scheduler, worker]
    # docker stop sends SIGTERM; the service exits within 2 s (settings stop_connections_s +
    # stop_deadline_s), well inside this grace period before SIGKILL. init: a reaper as PID 1.
    stop_grace_period: 5s
    init: true
volumes:
  paintfarm-data: {}
