// /ui/batches: every batch, newest first; refetched (at most every 2 s) while jobs change.
import { apiList, badge, fmtTime, h, liveStream, progressBar, showError, throttle } from "./common.js";

const REFETCH_MS = 2000;

async function refetch() {
  let list;
  try {
    list = await apiList("/batches");
  } catch (err) {
    // 404: this service has no batches.
    showError("list-error", err.status === 404 ? "This service has no batches (GET /batches: 404)." : err);
    return;
  }
  document.getElementById("list-error").hidden = true;
  document.getElementById("empty").hidden = list.length > 0;
  document.querySelector("#batches tbody").replaceChildren(...list.map((b) => {
    const c = b.counts, n = Object.values(c).reduce((a, x) => a + x, 0);
    return h("tr.job", { dataset: { id: b.id } },
      h("td", {}, h("a", { href: `/ui/batches/${encodeURIComponent(b.id)}` }, b.name)),
      h("td", {}, badge(b.status)), h("td", {}, progressBar(b.progress)),
      h("td.num", {}, n), h("td.num", {}, c.done), h("td.num", {}, c.invalid + c.failed),
      h("td.num", {}, fmtTime(b.created_at)));
  }));
}

refetch();
liveStream("/events", { onOpen: refetch, events: { job: throttle(refetch, REFETCH_MS) } });
