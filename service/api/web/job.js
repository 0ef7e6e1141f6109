// /ui/jobs/{id}: the progressive image, exposure, convergence plot, stats, cancel, downloads.
import { api, badge, FINISHED, fmtNumber, fmtRate, fmtSeconds, fmtTime, h, imageUrl, liveStream,
         progressBar, showError, throttle } from "./common.js";
import { drawConvergence } from "./plot.js";

const jobId = decodeURIComponent(location.pathname.split("/").filter(Boolean).pop());
const base = `/jobs/${encodeURIComponent(jobId)}`;
const $ = (id) => document.getElementById(id);
let img = $("image");
const exposure = $("exposure"), denoise = $("denoise");
/** Exposure is a viewing preference: it stays when the page (or another job's) is reopened. */
const EXPOSURE_KEY = "paintfarm.exposure";

let job = null, shownPasses = -1, plottedPasses = -1, stream = null;

const STOP_REASONS = {
  spp: "reached the requested samples per pixel", target_error: "reached the target error",
  time_limit: "reached the time limit", canceled: "canceled", failed: "failed",
};

function setLinks() {
  const sceneName = `scene-${jobId}.json`;
  $("dl-exr").href = `${base}/image.exr`; $("dl-exr").download = `${jobId}.exr`;
  $("dl-csv").href = `${base}/convergence.csv`; $("dl-csv").download = `convergence-${jobId}.csv`;
  for (const a of [$("dl-scene"), $("scene-link2")]) { a.href = `${base}/scene.json`; a.download = sceneName; }
  updatePngLink();
}

function updatePngLink() {
  $("dl-png").href = `${base}/image.png?exposure=${exposure.value}`;
  $("dl-png").download = `${jobId}.png`;
}

/** Retry a failed image load after this long (a busy server, a dropped connection). */
const IMAGE_RETRY_MS = 1000;
let imageRequest = 0;

function loadImage() {
  if (!job || job.progress.passes_done < 1) return;
  // Load off-screen and put that very element in the page once decoded: the picture never blanks
  // between passes, and no second request (which could fail on its own) stands between the
  // decoded image and the one shown. A load that finishes after a newer one started is dropped.
  const request = ++imageRequest;
  const passes = job.progress.passes_done;
  const next = new Image();
  const denoised = denoise.checked && Boolean(job.links.image_denoised_png);
  const url = imageUrl(jobId, passes, exposure.value, denoised);
  next.onload = () => {
    if (request !== imageRequest) return;
    next.id = "image";
    next.alt = img.alt;
    next.dataset.passes = String(passes);
    next.dataset.exposure = exposure.value;
    next.dataset.denoised = String(denoised);
    img.replaceWith(next);
    img = next;
    $("denoised-mark").hidden = !denoised;
    $("image-placeholder").hidden = true;
  };
  next.onerror = () => {
    if (request !== imageRequest) return;
    if (!denoised) { setTimeout(() => { if (request === imageRequest) loadImage(); }, IMAGE_RETRY_MS); return; }
    denoise.checked = false;
    showError("job-error", "the denoised preview could not be made; showing the render");
    loadImage();
  };
  next.src = url;
}

async function loadConvergence() {
  try {
    const points = await api(`${base}/convergence.json`);
    drawConvergence($("plot"), points);
  } catch (err) {
    $("plot").replaceChildren(h("p.error", {}, String(err)));
  }
}
const loadConvergenceSoon = throttle(loadConvergence, 500);

function stat(dl, name, value) {
  dl.append(h("dt", {}, name), h("dd", {}, value));
}

function show(view) {
  // An answer can land after a newer event (under load, a cancel's answer after the job's end
  // event, which closed the stream): a finished job never steps back to an unfinished view.
  if (job && FINISHED.has(job.status) && !FINISHED.has(view.status)) return;
  job = view;
  const p = view.progress;
  document.title = `${view.name} · paintfarm`;
  $("title").textContent = view.name;
  $("status").replaceChildren(badge(view.status));
  progressBar(p.fraction, $("progress"));
  const tiles = p.tiles_total ? ` · ${p.tiles_done} of ${p.tiles_total} tiles of pass ${p.passes_done + 1}` : "";
  $("progress-text").textContent = `${(100 * p.fraction).toFixed(1)} % · pass ${p.passes_done} of ${p.passes_total}` +
    ` · ${p.spp_done} / ${p.spp_target} spp${tiles}` +
    (view.status === "running" || view.status === "queued" ? ` · ETA ${fmtSeconds(view.eta_s)}` : "");
  $("cancel").hidden = FINISHED.has(view.status);
  $("denoise-toggle").hidden = !view.links.image_denoised_png;

  const dl = $("stats");
  dl.replaceChildren();
  stat(dl, "status", view.status);
  if (view.stop_reason) stat(dl, "stop reason", `${view.stop_reason} (${STOP_REASONS[view.stop_reason] || ""})`);
  if (view.error) stat(dl, "error", h("span.error", {}, view.error));
  stat(dl, "samples / s", fmtRate(view.samples_per_s));
  stat(dl, "rays / s", fmtRate(view.rays_per_s));
  stat(dl, "spp", `${p.spp_done} of ${p.spp_target}`);
  // Adaptive jobs spend a pass's samples where the error is: say so, with the mean actually taken.
  stat(dl, "sampling", view.adaptive ? `adaptive (mean ${fmtNumber(p.spp_mean)} spp taken)` : "uniform");
  stat(dl, "render time", fmtSeconds(view.elapsed_s));
  if (!FINISHED.has(view.status)) stat(dl, "ETA", fmtSeconds(view.eta_s));
  const last = view.convergence.length ? view.convergence[view.convergence.length - 1] : null;
  stat(dl, "relMSE (estimated)", last && last.relmse !== null ? fmtNumber(last.relmse) : "–");
  stat(dl, "invalid samples", String(view.invalid_samples));
  stat(dl, "limits", [view.time_limit_s ? `time ${fmtSeconds(view.time_limit_s)}` : null,
                      view.target_error ? `target relMSE ${view.target_error}` : null]
    .filter(Boolean).join(", ") || "spp only");
  stat(dl, "tile size · priority", `${view.tile_size} px · ${view.priority}`);
  stat(dl, "created", fmtTime(view.created_at));
  if (view.started_at) stat(dl, "started", fmtTime(view.started_at));
  if (view.finished_at) stat(dl, "finished", fmtTime(view.finished_at));

  $("invalid-panel").hidden = view.invalid_samples === 0;
  $("invalid").replaceChildren(...view.invalid_sample_records.map(([x, y, s]) => h("div", {},
    h("span.muted", {}, `pixel (${x}, ${y}), sample ${s}:`),
    h("pre.cmd", {}, `paintfarm render scene-${jobId}.json --pixel ${x},${y} --sample ${s}`))));
  if (view.invalid_samples > view.invalid_sample_records.length) {
    $("invalid").append(h("p.muted", {}, `… and ${view.invalid_samples - view.invalid_sample_records.length} more`));
  }
  $("warnings-panel").hidden = view.warnings.length === 0;
  $("warnings").replaceChildren(...view.warnings.map((w) => h("li", {}, w)));
  const files = Object.entries(view.files || {});
  $("files-panel").hidden = files.length === 0;
  $("files").replaceChildren(...files.map(([path, sha]) => h("li", {}, h("code", {}, path), " ",
    h("span.muted", { title: sha }, sha.slice(0, 12) + "…"))));

  if (p.passes_done !== shownPasses) { shownPasses = p.passes_done; loadImage(); }
  if (p.passes_done !== plottedPasses) { plottedPasses = p.passes_done; loadConvergenceSoon(); }
}

function onEvent(view) {
  show(view);
  if (FINISHED.has(view.status) && stream) { stream.close(); stream = null; }
}

exposure.value = localStorage.getItem(EXPOSURE_KEY) || "0";
const showExposure = () => { $("exposure-value").textContent = `${Number(exposure.value) > 0 ? "+" : ""}${exposure.value} EV`; };
showExposure();
const reloadForExposure = throttle(() => { loadImage(); updatePngLink(); }, 150);
exposure.addEventListener("input", () => {
  localStorage.setItem(EXPOSURE_KEY, exposure.value);
  showExposure();
  reloadForExposure();
});
$("exposure-reset").addEventListener("click", () => {
  exposure.value = "0";
  exposure.dispatchEvent(new Event("input"));
});

denoise.addEventListener("change", () => {
  if (!denoise.checked) $("job-error").hidden = true;
  loadImage();
});

$("cancel").addEventListener("click", async () => {
  const button = $("cancel");
  button.disabled = true;
  try {
    show(await api(`${base}/cancel`, { method: "POST" }));
    $("job-error").hidden = true;
  } catch (err) {
    showError("job-error", err);
  } finally {
    button.disabled = false;
  }
});

setLinks();
try {
  const view = await api(base);
  show(view);
  if (!FINISHED.has(view.status)) stream = liveStream(`${base}/events`, { events: { progress: onEvent, end: onEvent } });
} catch (err) {
  showError("job-error", err);
  $("title").textContent = `Job ${jobId}`;
}
