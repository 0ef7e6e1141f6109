// Shared by every page: the JSON API, live streams, formatting, small DOM helpers.

/** Fetch JSON from the API; a non-2xx answer throws an ApiError carrying the API's error lines. */
export class ApiError extends Error {
  constructor(status, body) {
    const lines = (body && body.errors) || [`HTTP ${status}`];
    super(lines.join("; "));
    this.status = status;
    this.detail = (body && Array.isArray(body.detail)) ? body.detail : [];
    this.lines = lines;
  }
}

async function request(path, options = {}) {
  const init = { ...options, headers: { Accept: "application/json", ...(options.headers || {}) } };
  if (token()) init.headers.Authorization = `Bearer ${token()}`;
  if (options.json !== undefined) {
    init.method = init.method || "POST";
    init.body = JSON.stringify(options.json);
    init.headers["Content-Type"] = "application/json";
  }
  const r = await fetch(path, init);
  const text = await r.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = { errors: [text.slice(0, 300)] }; }
  if (r.status === 401) askForToken(body);
  if (!r.ok) throw new ApiError(r.status, body);
  return { body, response: r };
}

export async function api(path, options = {}) {
  return (await request(path, options)).body;
}

/** Most items a page loads from a paginated list (GET /jobs follows `Link: rel="next"`). */
const LIST_CAP = 2000;

/** A whole list, following `Link: <...>; rel="next"` pages where the API paginates. */
export async function apiList(path) {
  const items = [];
  let next = path;
  while (next && items.length < LIST_CAP) {
    const { body, response } = await request(next);
    items.push(...body);
    const link = response.headers.get("Link") || "";
    const m = link.match(/<([^>]+)>\s*;\s*rel="?next"?/);
    next = m ? m[1] : null;
  }
  return items;
}

// --- tokens ---------------------------------------------------------------------------------------
// Without tokens (the default) none of this shows. With them, the token is kept in this browser:
// fetch() sends it as a Bearer header; <img> and EventSource, which cannot set headers, send it
// as the cookie the service reads for GET requests.
const TOKEN_KEY = "paintfarm.token", TOKEN_COOKIE = "paintfarm_token";

export function token() { return localStorage.getItem(TOKEN_KEY) || ""; }

function setToken(value) {
  if (value) localStorage.setItem(TOKEN_KEY, value); else localStorage.removeItem(TOKEN_KEY);
  document.cookie = value ? `${TOKEN_COOKIE}=${encodeURIComponent(value)}; path=/; SameSite=Strict`
                          : `${TOKEN_COOKIE}=; path=/; max-age=0; SameSite=Strict`;
}

let tokenNeeded = false;

function askForToken(body) {
  tokenNeeded = true;
  if (document.getElementById("token-form")) return;
  const input = h("input", { type: "password", id: "token-input", placeholder: "pf_…", autocomplete: "off" });
  const why = (body && body.errors && body.errors[0]) || "this service needs a token";
  const form = h("form.panel.token-form", { id: "token-form", onsubmit: (e) => {
    e.preventDefault(); setToken(input.value.trim()); location.reload();
  } }, h("strong", {}, "Token needed: "), h("span.muted", {}, why), " ", input, " ",
     h("button.primary", { type: "submit" }, "Use token"));
  document.querySelector("main").prepend(form);
}

function showTokenState() {
  if (!token()) return;
  const live = document.getElementById("live");
  if (!live) return;
  live.after(h("button.link", { id: "forget-token", title: "remove the token from this browser",
                                 onclick: () => { setToken(""); location.reload(); } }, "forget token"));
}
showTokenState();

/**
 * An EventSource that calls onOpen on every (re)connect, so the page refetches its snapshot:
 * the streams replay nothing, and events missed while disconnected are only in the snapshot.
 * The browser reconnects by itself after a dropped connection; we reopen after an error that
 * closed the source for good (e.g. the service restarted and answered 5xx once).
 */
export function liveStream(url, { onOpen, events }) {
  let source = null;
  let closed = false;
  const open = () => {
    if (closed) return;
    source = new EventSource(url);
    source.onopen = () => onOpen && onOpen();
    for (const [name, fn] of Object.entries(events)) {
      source.addEventListener(name, (e) => fn(JSON.parse(e.data)));
    }
    source.onerror = () => {
      setLiveState(false);
      // Closed for good (a non-200 answer): try again later, unless a token is needed first.
      if (source.readyState === EventSource.CLOSED && !tokenNeeded) setTimeout(open, RECONNECT_MS);
    };
    source.addEventListener("open", () => setLiveState(true));
  };
  open();
  return { close() { closed = true; if (source) source.close(); setLiveState(null); } };
}

/** Delay before reopening a stream that the browser gave up on. */
const RECONNECT_MS = 2000;

function setLiveState(ok) {
  const el = document.getElementById("live");
  if (!el) return;
  el.dataset.state = ok === null ? "off" : ok ? "on" : "lost";
  el.textContent = ok === null ? "" : ok ? "live" : "reconnecting…";
}

/** Call fn at most once per `ms`, the last call always landing (trailing edge). */
export function throttle(fn, ms) {
  let timer = null, last = 0;
  return (...args) => {
    const wait = Math.max(0, last + ms - Date.now());
    clearTimeout(timer);
    timer = setTimeout(() => { last = Date.now(); fn(...args); }, wait);
  };
}

// --- formatting ---------------------------------------------------------------------------------
export function fmtSeconds(s) {
  if (s === null || s === undefined || !isFinite(s)) return "–";
  if (s < 10) return `${s.toFixed(1)} s`;
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.floor(s / 60)} min ${String(Math.round(s % 60)).padStart(2, "0")} s`;
  return `${Math.floor(s / 3600)} h ${String(Math.round((s % 3600) / 60)).padStart(2, "0")} min`;
}

export function fmtRate(x) {
  if (x === null || x === undefined || !isFinite(x)) return "–";
  const units = [[1e9, "G"], [1e6, "M"], [1e3, "k"]];
  for (const [v, u] of units) if (x >= v) return `${(x / v).toPrecision(3)} ${u}`;
  return x.toPrecision(3);
}

export function fmtNumber(x, digits = 3) {
  if (x === null || x === undefined) return "–";
  if (typeof x !== "number") return String(x);
  if (Number.isInteger(x)) return x.toLocaleString("en-US");
  return Math.abs(x) >= 1e4 || Math.abs(x) < 1e-3 ? x.toExponential(digits - 1) : x.toPrecision(digits);
}

export function fmtTime(t) {
  if (!t) return "–";
  return new Date(t * 1000).toLocaleString(undefined, { dateStyle: "short", timeStyle: "medium" });
}

// --- DOM ------------------------------------------------------------------------------------------
/** h("a.badge", {href}, "text", child): a small element builder (classes after the dot). */
export function h(tag, attrs = {}, ...children) {
  const [name, ...classes] = tag.split(".");
  const el = document.createElement(name);
  if (classes.length) el.className = classes.join(" ");
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on")) el.addEventListener(k.slice(2), v);
    else if (k === "dataset") Object.assign(el.dataset, v);
    else el.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

export function badge(status) {
  return h("span.badge", { dataset: { status } }, status);
}

/** A progress bar (role=progressbar, aria-valuenow in [0, 1]) or an update of one. */
export function progressBar(fraction, el = null) {
  el = el || h("div.bar", { role: "progressbar", "aria-valuemin": 0, "aria-valuemax": 1 },
               h("div.fill"));
  const f = Math.max(0, Math.min(1, fraction || 0));
  el.setAttribute("aria-valuenow", f.toFixed(4));
  el.firstChild.style.width = `${(100 * f).toFixed(1)}%`;
  el.title = `${(100 * f).toFixed(1)} %`;
  return el;
}

/** The job's current PNG: a URL that changes when a pass lands (the server revalidates by ETag). */
export function imageUrl(jobId, passes, exposure = 0, denoised = false) {
  const q = new URLSearchParams({ exposure: String(exposure), pass: String(passes) });
  return `/jobs/${encodeURIComponent(jobId)}/${denoised ? "denoised" : "image"}.png?${q}`;
}

export const FINISHED = new Set(["done", "failed", "canceled"]);

export function showError(where, err) {
  const el = typeof where === "string" ? document.getElementById(where) : where;
  el.hidden = false;
  el.textContent = err instanceof ApiError ? err.lines.join("\n") : String(err);
}
