"""Fair share of the pool across owners: start-time fair queuing (Goyal et al., 1996).

Each task gets a tag: its owner's virtual start time, max(the owner's last finish tag, the
pool's virtual time), and the owner's finish tag grows by the task's cost (pixels x samples).
The pool runs the smallest tag first within a priority, and its virtual time is the start tag
of the last task it handed out. So owners with work queued share the workers in proportion to
work, however many jobs or tiles each has queued: a student with twenty jobs and one with one
get the same rate. An owner who was idle starts at the present, neither owed nor owing.
"""
from __future__ import annotations

import threading


class FairShare:
    def __init__(self):
        self._lock = threading.Lock()
        self._finish: dict[str, float] = {}
        self._virtual = 0.0

    def tag(self, owner: str, cost: float) -> float:
        with self._lock:
            start = max(self._finish.get(owner, 0.0), self._virtual)
            self._finish[owner] = start + max(cost, 1.0)
            return start

    def started(self, tag: float) -> None:
        """The pool handed out a task with this tag."""
        with self._lock:
            self._virtual = max(self._virtual, tag)
