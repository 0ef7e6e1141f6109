"""Real servers in subprocesses and a real HTTP client."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
#: How often a starting server's /health is asked (seconds): a start takes 2-3 s, and each tick
#: of waiting past the moment it answers is lost by every test that starts one.
HEALTH_POLL_S = 0.05


def free_port(*taken: int) -> int:
    """A port free now and not among taken (the OS may hand a just-closed port out again: a
    cluster's scheduler once got the service's port, and the health check spoke HTTP to it)."""
    while True:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port not in taken:
            return port


class Server:
    """`paintfarm serve` (or deploy/local-cluster.sh) in its own process group."""

    def __init__(self, data_dir: Path, workers: int = 2, env: dict | None = None, cluster=False,
                 root: Path = ROOT, log_level: str = "warning"):
        self.root = root  # the checkout whose code runs (bench/load.py compares two)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data_dir = data_dir
        self.workers = workers
        # No prewarm unless a test asks: it compiles all six built-in scenes' kernels, two of
        # which no test renders (test_prewarm.py checks what the prewarm does).
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", "PAINTFARM_PREWARM": "false",
                    **(env or {})}
        self.cluster = cluster
        self.log_level = log_level
        self.proc = None
        self.log = data_dir.parent / f"server-{self.port}.log"

    def start(self, timeout: float = 90.0) -> "Server":
        if self.cluster:
            cmd = ["bash", str(self.root / "deploy" / "local-cluster.sh"), "--scheduler-port",
                   str(free_port(self.port)), "--service-port", str(self.port), "--data-dir",
                   str(self.data_dir), "--workers", str(self.workers)]
            self.env["PYTHON"] = sys.executable
        else:
            cmd = [sys.executable, "-m", "service.cli", "serve", "--port", str(self.port),
                   "--data-dir", str(self.data_dir), "--workers", str(self.workers),
                   "--log-level", self.log_level]
        self.proc = subprocess.Popen(cmd, cwd=self.root, env=self.env, start_new_session=True,
                                     stdout=open(self.log, "ab"), stderr=subprocess.STDOUT)
        deadline = time.time() + timeout
        while time.time() < deadline:
            if self.proc.poll() is not None:
                log = self.log.read_text()
                if "address already in use" in log[-3000:].lower() and not self.cluster:
                    # Another test process took the port between free_port and the bind
                    # (test processes run side by side): try another one.
                    self.port = free_port()
                    self.url = f"http://127.0.0.1:{self.port}"
                    self.log = self.data_dir.parent / f"server-{self.port}.log"
                    return self.start(timeout)
                raise RuntimeError(f"server exited: {log[-3000:]}")
            try:
                h = httpx.get(self.url + "/health", timeout=2)
                if h.status_code == 200 and h.json()["workers"] >= self.workers:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(HEALTH_POLL_S)
        raise RuntimeError(f"server did not start: {self.log.read_text()[-3000:]}")

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30)

    def kill9(self) -> None:
        """SIGKILL the service process alone, as a crash would."""
        self.proc.kill()
        self.proc.wait()

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=15)
            except (subprocess.TimeoutExpired, ProcessLookupError):
                pass
        if self.proc:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


@pytest.fixture
def make_server(tmp_path):
    servers = []

    def make(**kw) -> Server:
        s = Server(tmp_path / f"data{len(servers)}", **kw)
        servers.append(s)
        return s.start()

    yield make
    for s in servers:
        s.stop()


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    """One default server per test process, shared by every file that asks for `server` (a
    start costs 2-3 s of CPU, most of it imports); a test that needs its own settings, state or
    a server to kill makes one with make_server. Tests on it find other tests' jobs and
    batches there, as users of one service find each other's."""
    s = Server(tmp_path_factory.mktemp("svc") / "data").start()
    yield s
    s.stop()


def room(width=48, height=36, spp=8, **render) -> dict:
    scene = json.loads((ROOT / "tracer" / "scenes" / "smallpaint.json").read_text())
    scene["render"] = {"width": width, "height": height, "spp": spp, **render}
    return scene


def wait_job(client: httpx.Client, job_id: str, until=("done", "failed", "canceled"),
             timeout: float = 300.0, check=None) -> dict:
    deadline = time.time() + timeout
    while time.time() < deadline:
        job = client.get(f"/jobs/{job_id}").json()
        if check and check(job):
            return job
        if job["status"] in until:
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s: {job}")
