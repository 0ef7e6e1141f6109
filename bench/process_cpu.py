"""CPU time of every process a command starts, by kind: where a test run's (or any run's) CPU
goes, on Linux (it samples /proc).

    .venv/bin/python bench/process_cpu.py -- .venv/bin/python -m pytest -q
    .venv/bin/python bench/process_cpu.py --json out.json -- CMD ...

Every SAMPLE_S the sampler reads each process's user + system CPU seconds from /proc/PID/stat,
keeping the last value seen per (pid, start time) and the command line read while it lived
(a zombie's is empty); processes that live less than SAMPLE_S may
be missed (they cost less than that). Processes that ran before the command are left out.
Kinds: pytest-xdist workers, worker and compile processes (forked by the fork server or
spawned, or forked by the command itself; a fork server's own line counts here too), test servers (`paintfarm serve`), other
`paintfarm` commands, schemathesis, the browser, the rest.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import threading
import time

#: Seconds between two reads of /proc.
SAMPLE_S = 0.2
_TICK = os.sysconf("SC_CLK_TCK")


def _snapshot() -> dict[tuple[int, str], tuple[str, float, int]]:
    """(pid, start time) -> (command line, CPU seconds, parent pid) of every process."""
    out = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                stat = f.read()
            rest = stat[stat.rindex(")") + 2:].split()
            with open(f"/proc/{name}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        out[(int(name), rest[19])] = (cmd, (int(rest[11]) + int(rest[12])) / _TICK, int(rest[1]))
    return out


def kind(cmd: str) -> str:
    if "exec(eval(sys.stdin" in cmd:
        return "pytest-xdist workers"
    if "multiprocessing.forkserver" in cmd or "spawn_main" in cmd:
        return "worker and compile processes"
    if "service.cli serve" in cmd or "paintfarm serve" in cmd:
        return "servers"
    if "service.cli" in cmd or "bin/paintfarm" in cmd:
        return "paintfarm commands"
    if "schemathesis" in cmd:
        return "schemathesis"
    if "chrom" in cmd:
        return "browser"
    return "other"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write every process's pid, parent, command line and CPU "
                                   "seconds here (a server's data folder names its test)")
    ap.add_argument("command", nargs=argparse.REMAINDER)
    args = ap.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        ap.error("give the command after --")
    before = set(_snapshot())
    seen: dict = {}
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            for key, value in _snapshot().items():
                if key not in before and key[0] != os.getpid():
                    # A process read as it exits (a zombie) has an empty command line, and one
                    # whose parent went first has init's pid: keep what was read while both
                    # lived, with the newest CPU time.
                    cmd, _, ppid = seen.get(key, ("", 0.0, value[2]))
                    seen[key] = (cmd or value[0], value[1], ppid)
            time.sleep(SAMPLE_S)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    t0 = time.monotonic()
    rc = subprocess.call(command)
    wall = time.monotonic() - t0
    done.set()
    sampler.join()
    by_kind: dict[str, list[float]] = collections.defaultdict(list)
    cmd_of = {pid: cmd for (pid, _), (cmd, _, _) in seen.items()}
    for cmd, cpu, ppid in seen.values():
        # A fork keeps its parent's command line: a `paintfarm serve` or `batch` forks its
        # workers' fork server (workers.lifeline), which forks the workers.
        forked = cmd_of.get(ppid) == cmd and "exec(eval(sys.stdin" not in cmd
        by_kind["worker and compile processes" if forked else kind(cmd)].append(cpu)
    total = sum(sum(v) for v in by_kind.values())
    print(f"\nwall {wall:.0f} s, CPU {total:.0f} s over {len(seen)} processes "
          f"({os.cpu_count()} cores)")
    for name, cpus in sorted(by_kind.items(), key=lambda kv: -sum(kv[1])):
        print(f"{sum(cpus):8.1f} s  {len(cpus):4d} processes  {name}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump([{"pid": pid, "ppid": ppid, "cmd": cmd, "cpu": cpu}
                       for (pid, _), (cmd, cpu, ppid) in seen.items()], f)
    return rc


if __name__ == "__main__":
    sys.exit(main())
