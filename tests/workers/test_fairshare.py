"""Start-time fair queuing: owners share by work, an idle owner is neither owed nor owing."""
import heapq

from workers.fairshare import FairShare


def run(share: FairShare, queue: list, n: int) -> list[str]:
    out = []
    for _ in range(n):
        tag, seq, owner = heapq.heappop(queue)
        share.started(tag)
        out.append(owner)
    return out


def test_owners_share_by_work_not_by_task_count():
    share, queue, seq = FairShare(), [], 0
    for _ in range(60):  # one owner queues 60 small tasks, the other 10 tasks six times larger
        heapq.heappush(queue, (share.tag("many", 1.0), seq := seq + 1, "many"))
    for _ in range(10):
        heapq.heappush(queue, (share.tag("big", 6.0), seq := seq + 1, "big"))
    first = run(share, queue, 35)
    work = {"many": first.count("many") * 1.0, "big": first.count("big") * 6.0}
    assert abs(work["many"] - work["big"]) <= 6.0, work


def test_a_returning_owner_starts_at_the_present():
    share, queue = FairShare(), []
    for i in range(100):
        heapq.heappush(queue, (share.tag("a", 1.0), i, "a"))
    run(share, queue, 50)
    # "b" arrives late: it is served next, but it does not get the 50 it "missed" in a row.
    for i in range(20):
        heapq.heappush(queue, (share.tag("b", 1.0), 100 + i, "b"))
    order = run(share, queue, 20)
    assert order[0] == "b" and 8 <= order.count("b") <= 12, order
