"""workers.lifeline: children are forked by a fork server that has loaded what they need, they
take their parent's environment as it is when they are made, and the fork server is started
afresh when a variable its preloaded modules read at import changes."""
import os
import sys

import pytest

from workers import lifeline

pytestmark = pytest.mark.skipif(not lifeline.USE_FORKSERVER, reason="no fork server here")


def _report(conn) -> None:
    conn.send({"ppid": os.getppid(), "tracer": "tracer" in sys.modules,
               # in sys.modules only if its import ran to the end: Numba's compiler set up
               "preloaded": "workers.forkserver_preload" in sys.modules,
               "marker": os.environ.get("PAINTFARM_TEST_LIFELINE"),
               "cache": os.environ.get("PAINTFARM_CACHE_DIR")})
    conn.close()


def _child_report() -> dict:
    ctx = lifeline.context()
    parent, child = ctx.Pipe()
    p = ctx.Process(target=_report, args=(child,))
    p.start()
    child.close()
    out = parent.recv()
    p.join(10)
    assert p.exitcode == 0
    return out


def test_children_fork_from_a_preloaded_server_with_the_parents_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("PAINTFARM_TEST_LIFELINE", "first")
    first = _child_report()
    assert first["ppid"] != os.getpid()  # the fork server's child, not ours
    assert first["tracer"] and first["preloaded"]  # nothing left to import or set up
    assert first["marker"] == "first"
    monkeypatch.setenv("PAINTFARM_TEST_LIFELINE", "second")  # read at call time: same server
    second = _child_report()
    assert second["marker"] == "second" and second["ppid"] == first["ppid"]
    # The kernel cache's folder is read when the tracer is imported: a fresh fork server.
    monkeypatch.setenv("PAINTFARM_CACHE_DIR", str(tmp_path / "kernels"))
    third = _child_report()
    assert third["cache"] == str(tmp_path / "kernels") and third["ppid"] != first["ppid"]


def _embree_state(conn) -> None:
    import tracer.embree as embree
    conn.send(dict(embree._state))
    conn.close()


def test_the_fork_server_leaves_embree_to_each_child():
    """Embree's device starts threads a fork would not carry: the preload must not load it."""
    ctx = lifeline.context()
    parent, child = ctx.Pipe()
    p = ctx.Process(target=_embree_state, args=(child,))
    p.start()
    child.close()
    assert parent.recv() == {}
    p.join(10)


#: Run in a fresh process: fork the fork server from it, then start a pool and render a tile.
_FORKED = """
import json, os, sys
from workers import lifeline
if sys.argv[1] == "embree":
    from tracer import embree
    assert embree.available()
first = lifeline.fork_server_from_here()
again = lifeline.fork_server_from_here()
from tests.workers.test_scene_shipping import small
from tracer import Rect, render_tile
from workers import LocalPool, TileTask
pool = LocalPool(1)
got = pool.submit(TileTask(small(1), Rect(0, 0, 8, 8), 0, 2)).result(timeout=120)
want = render_tile(small(1), 0, 0, 8, 8, 0, 2)
server = lifeline._forkserver_pid()
own = open("/proc/self/cmdline", "rb").read()
print(json.dumps({"forked": first, "again": again, "same_bits": bool((got.state.sum_a == want.state.sum_a).all()),
                  "server_is_child": int(open(f"/proc/{server}/stat").read().rsplit(")", 1)[1].split()[1]) == os.getpid(),
                  "server_cmdline_is_ours": open(f"/proc/{server}/cmdline", "rb").read() == own,
                  "worker_parent_is_server": int(open(f"/proc/{pool.pids()[0]}/stat").read().rsplit(")", 1)[1].split()[1]) == server}))
pool.shutdown()
"""


@pytest.mark.parametrize("before", ["nothing", "embree"])
def test_a_command_forks_its_fork_server_from_itself_unless_embree_is_loaded(before):
    """`paintfarm serve`, `batch` and `render` fork the fork server from themselves (it imports
    nothing again); once Embree's device threads run in the process it is spawned as before."""
    import json
    import subprocess
    from pathlib import Path
    if before == "embree":
        from tracer import embree_available
        if not embree_available():
            pytest.skip("no Embree here")
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", _FORKED, before], cwd=root, check=True,
                         capture_output=True, text=True, timeout=300).stdout
    got = json.loads(out.strip().splitlines()[-1])
    forked = before == "nothing"
    assert got == {"forked": forked, "again": False, "same_bits": True, "server_is_child": True,
                   "server_cmdline_is_ours": forked, "worker_parent_is_server": True}, got
