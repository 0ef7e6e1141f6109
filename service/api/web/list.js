// /ui/: the job list, newest first, live over GET /events (snapshot from GET /jobs on each open).
import { apiList, badge, fmtSeconds, fmtTime, h, imageUrl, liveStream, progressBar, showError } from "./common.js";

const jobs = new Map();   // id -> the newest view seen (by updated_at)
const rows = new Map();   // id -> its <tr>
const tbody = document.querySelector("#jobs tbody");
const filter = document.getElementById("status-filter");

filter.value = new URLSearchParams(location.search).get("status") || "";
filter.addEventListener("change", () => {
  const q = filter.value ? `?status=${filter.value}` : "";
  history.replaceState(null, "", location.pathname + q);
  render();
});

function merge(view) {
  const old = jobs.get(view.id);
  if (old && old.updated_at > view.updated_at) return false;  // an event older than the snapshot
  jobs.set(view.id, { ...old, ...view });
  return true;
}

function rowFor(job) {
  let tr = rows.get(job.id);
  if (!tr) {
    const link = `/ui/jobs/${encodeURIComponent(job.id)}`;
    tr = h("tr.job", { dataset: { id: job.id } },
      h("td", {}, h("a", { href: link, tabindex: -1 }, h("div.thumb.none", {}, "no image"))),
      h("td.name", {}, h("a", { href: link })),
      h("td.status"), h("td.owner-col", { hidden: true }), h("td", {}, progressBar(0)),
      h("td.num.spp"), h("td.num.elapsed"), h("td.num.eta"), h("td.num.created"));
    rows.set(job.id, tr);
  }
  const [thumbCell, nameCell, statusCell, ownerCell, barCell, sppCell, elapsedCell, etaCell, createdCell] = tr.children;
  const p = job.progress;
  nameCell.firstChild.textContent = job.name;
  if (statusCell.dataset.status !== job.status) {
    statusCell.dataset.status = job.status;
    statusCell.replaceChildren(badge(job.status));
    tr.dataset.status = job.status;
  }
  ownerCell.textContent = job.owner ?? "";
  progressBar(p.fraction, barCell.firstChild);
  sppCell.textContent = `${p.spp_done} / ${p.spp_target}`;
  elapsedCell.textContent = fmtSeconds(job.elapsed_s);
  etaCell.textContent = job.status === "running" || job.status === "queued" ? fmtSeconds(job.eta_s) : "";
  createdCell.textContent = fmtTime(job.created_at);
  if (p.passes_done > 0 && thumbCell.dataset.passes !== String(p.passes_done)) {
    // A new pass landed: the thumbnail's URL changes (one fetch per pass, not per tile).
    thumbCell.dataset.passes = String(p.passes_done);
    const img = thumbCell.querySelector("img") || h("img.thumb", { alt: "" });
    img.src = imageUrl(job.id, p.passes_done);
    if (!img.isConnected) thumbCell.firstChild.replaceChildren(img);
  }
  return tr;
}

function render() {
  const want = filter.value;
  const list = [...jobs.values()].filter((j) => !want || j.status === want)
    .sort((a, b) => b.created_at - a.created_at);
  const hasOwner = list.some((j) => j.owner);
  document.querySelectorAll(".owner-col").forEach((el) => { el.hidden = !hasOwner; });
  tbody.replaceChildren(...list.map(rowFor));
  document.getElementById("empty").hidden = list.length > 0;
}

function update(view) {
  if (!merge(view)) return;
  const job = jobs.get(view.id);
  const tr = rows.get(view.id);
  // In place when the row is shown and still passes the filter; else the list changes shape.
  if (tr && tr.isConnected && (!filter.value || job.status === filter.value)) rowFor(job);
  else render();
}

async function refetch() {
  try {
    const list = await apiList("/jobs");
    const ids = new Set(list.map((j) => j.id));
    for (const id of [...jobs.keys()]) if (!ids.has(id)) { jobs.delete(id); rows.delete(id); }
    list.forEach(merge);
    document.getElementById("list-error").hidden = true;
    render();
  } catch (err) {
    showError("list-error", err);
  }
}

// The snapshot now and on every (re)connect of the stream (an answer of 401 asks for a token).
refetch();
liveStream("/events", {
  onOpen: refetch,
  events: {
    job: update,
    deleted: ({ id }) => { jobs.delete(id); rows.delete(id); render(); },
  },
});
