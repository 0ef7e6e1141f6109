// /ui/batches/{id}: the class's contact sheet as a live grid, and the sortable report table.
// Live: GET /events tells which jobs changed; a cell's image and bar follow its job at once, and
// the batch (GET /batches/{id}) is refetched at most once a second for the table and counts.
import { api, badge, fmtNumber, fmtRate, fmtSeconds, h, imageUrl, liveStream, progressBar,
         showError, throttle } from "./common.js";

const batchId = decodeURIComponent(location.pathname.split("/").filter(Boolean).pop());
const base = `/batches/${encodeURIComponent(batchId)}`;
const $ = (id) => document.getElementById(id);
const BATCH_FINISHED = new Set(["done", "canceled"]);
const REFETCH_MS = 1000;
/** A submission's row changes after its job (grading, report files) with no job event to tell:
 *  while the batch runs, it is also refetched this often. */
const BATCH_POLL_MS = 3000;
let pollTimer = null;

let batch = null, stream = null;
const cells = new Map();     // student -> cell element
const jobViews = new Map();  // job id -> its newest compact view (from the events)
let sort = { key: "student", dir: 1 };

/** The report's columns: [key, heading, format, numeric]. */
const COLUMNS = [
  ["student", "Student", (r) => r.student, false],
  ["status", "Status", (r) => badge(r.status), false],
  ["stop_reason", "Stop", (r) => r.stop_reason || "", false],
  ["spp", "spp", (r) => fmtNumber(r.spp), true],
  ["size", "Size", (r) => (r.width ? `${r.width}×${r.height}` : "–"), false],
  ["seconds", "Seconds", (r) => fmtNumber(r.seconds), true],
  ["samples_per_s", "Samples/s", (r) => fmtRate(r.samples_per_s), true],
  ["invalid_samples", "Invalid samples", (r) => fmtNumber(r.invalid_samples), true],
  ["relmse_estimate", "relMSE (est.)", (r) => fmtNumber(r.relmse_estimate), true],
  ["relmse_ref", "relMSE (ref.)", (r) => fmtNumber(r.relmse_ref), true],
  ["flip", "FLIP", (r) => fmtNumber(r.flip), true],
  ["psnr", "PSNR", (r) => fmtNumber(r.psnr), true],
  ["score", "Score", (r) => fmtNumber(r.score), true],
  ["messages", "Errors, warnings, notes", (r) => messages(r), false],
];

function messages(r) {
  const items = [...r.errors.map((e) => h("li.error", {}, e)), ...r.warnings.map((w) => h("li", {}, `warning: ${w}`)),
                 ...r.notes.map((n) => h("li.muted", {}, n))];
  return items.length ? h("ul.lines", {}, items) : "";
}

function sortValue(r, key) {
  if (key === "size") return r.width ? r.width * r.height : null;
  if (key === "messages") return r.errors.length * 1000 + r.warnings.length;
  return r[key];
}

function keep(r) {
  const f = $("row-filter").value, q = $("search").value.trim().toLowerCase();
  if (q && !r.student.toLowerCase().includes(q)) return false;
  if (f === "problems") return r.status === "invalid" || r.status === "failed";
  if (f === "done") return r.status === "done";
  if (f === "unfinished") return r.status === "queued" || r.status === "running";
  return true;
}

function renderTable() {
  const head = h("tr", {}, COLUMNS.map(([key, title, , num]) => h(`th.sortable${num ? ".num" : ""}`, {
    dataset: { key }, "aria-sort": sort.key === key ? (sort.dir > 0 ? "ascending" : "descending") : null,
    onclick: () => { sort = { key, dir: sort.key === key ? -sort.dir : 1 }; renderTable(); },
  }, title)));
  $("report").tHead.replaceChildren(head);
  const rows = batch.submissions.filter(keep).sort((a, b) => {
    const x = sortValue(a, sort.key), y = sortValue(b, sort.key);
    if (x === y) return a.student.localeCompare(b.student);
    if (x === null || x === undefined) return 1;   // blanks last either way
    if (y === null || y === undefined) return -1;
    return (typeof x === "string" ? x.localeCompare(y) : x - y) * sort.dir;
  });
  $("report").tBodies[0].replaceChildren(...rows.map((r) => h("tr", { dataset: { student: r.student, status: r.status } },
    COLUMNS.map(([key, , fmt, num]) => {
      const v = fmt(r);
      if (key === "student" && r.job_id) return h("td", {}, h("a", { href: `/ui/jobs/${encodeURIComponent(r.job_id)}` }, v));
      return h(num ? "td.num" : "td", {}, v);
    }))));
}

function cellFor(row) {
  let cell = cells.get(row.student);
  const href = row.job_id ? `/ui/jobs/${encodeURIComponent(row.job_id)}` : null;
  if (!cell || (cell.tagName === "A") !== Boolean(href)) {
    cell = h(href ? "a.cell" : "div.cell", { href, title: row.student },
      h("div.img", {}, row.status === "invalid" ? "invalid scene" : "no image yet"),
      progressBar(0),
      h("div.caption", {}, h("span.name"), h("span.state")));
    cells.set(row.student, cell);
  }
  cell.dataset.student = row.student;
  cell.dataset.status = row.status;
  cell.dataset.jobId = row.job_id || "";
  const [imgBox, bar, caption] = cell.children;
  caption.firstChild.textContent = row.student;
  caption.lastChild.replaceChildren(badge(row.status));
  if (row.status === "invalid") imgBox.title = row.errors.join("\n");
  const live = row.job_id ? jobViews.get(row.job_id) : null;
  const fraction = live ? live.progress.fraction : row.status === "done" ? 1 : 0;
  progressBar(fraction, bar);
  // Passes done decide when the image URL changes: from the job's event when there is one.
  const passes = live ? live.progress.passes_done : (row.spp ? `spp${row.spp}` : 0);
  if (row.job_id && passes && imgBox.dataset.passes !== String(passes)) {
    imgBox.dataset.passes = String(passes);
    const img = imgBox.querySelector("img") || h("img", { alt: row.student, loading: "lazy" });
    img.src = imageUrl(row.job_id, passes);
    if (!img.isConnected) imgBox.replaceChildren(img);
  }
  return cell;
}

function render() {
  $("content").hidden = false;
  document.title = `${batch.name} · paintfarm`;
  $("title").textContent = batch.name;
  $("status").replaceChildren(badge(batch.status));
  progressBar(batch.progress, $("progress"));
  const c = batch.counts;
  $("counts").textContent = `${batch.submissions.length} submissions: ` +
    Object.entries(c).filter(([, n]) => n).map(([k, n]) => `${n} ${k}`).join(", ") +
    (BATCH_FINISHED.has(batch.status) ? "" : ` · ETA ${fmtSeconds(batch.eta_s)}`);
  $("dl-zip").href = batch.links.results_zip; $("dl-zip").download = `${batch.name}-results.zip`;
  $("dl-csv").href = batch.links.report_csv; $("dl-csv").download = `${batch.name}-report.csv`;
  $("dl-sheet").href = batch.links.contact_sheet;
  const students = new Set(batch.submissions.map((r) => r.student));
  for (const s of [...cells.keys()]) if (!students.has(s)) cells.delete(s);
  $("grid").replaceChildren(...[...batch.submissions].sort((a, b) => a.student.localeCompare(b.student)).map(cellFor));
  renderTable();
}

async function refetch() {
  try {
    batch = await api(base);
    $("batch-error").hidden = true;
    render();
    clearTimeout(pollTimer);
    if (BATCH_FINISHED.has(batch.status)) {
      if (stream) { stream.close(); stream = null; }
    } else {
      pollTimer = setTimeout(refetchSoon, BATCH_POLL_MS);
    }
  } catch (err) {
    showError("batch-error", err.status === 404 && !batch ? `GET ${base}: 404, ${err.message}` : err);
    clearTimeout(pollTimer);
    if (batch) pollTimer = setTimeout(refetchSoon, BATCH_POLL_MS);  // e.g. the service restarting
  }
}
const refetchSoon = throttle(refetch, REFETCH_MS);

function onJob(view) {
  if (!batch) return;
  const row = batch.submissions.find((r) => r.job_id === view.id);
  if (row) {
    // The job's image and bar at once; the status stays the batch's (a submission is done once
    // its report is written, a little after its job).
    jobViews.set(view.id, view);
    cellFor(row);
  }
  refetchSoon();
}

$("row-filter").addEventListener("change", () => batch && renderTable());
$("search").addEventListener("input", () => batch && renderTable());

await refetch();
if (batch && !BATCH_FINISHED.has(batch.status)) {
  stream = liveStream("/events", { onOpen: refetchSoon, events: { job: onJob } });
}
