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
