// A log-log plot of the film's estimated relMSE against render seconds, as inline SVG.
const NS = "http://www.w3.org/2000/svg";
const W = 440, H = 260, M = { left: 52, right: 12, top: 10, bottom: 34 };

function el(name, attrs = {}, text = null) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== null) e.textContent = text;
  return e;
}

function decades(lo, hi) {
  const out = [];
  for (let e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e++) out.push(e);
  return out;
}

function label(e) {
  return e >= -2 && e <= 3 ? String(10 ** e).replace(/(\.\d*?)0+$/, "$1") : `1e${e}`;
}

/**
 * Draw `points` ({elapsed_s, spp, relmse}) into `container`. Points without an estimate (the
 * first pass has none) are left out. A dashed line of slope -1 through the last point shows where
 * an unbiased renderer's error heads (relMSE ~ 1/time).
 */
export function drawConvergence(container, points) {
  const pts = points.filter((p) => p.relmse > 0 && p.elapsed_s > 0);
  const svg = el("svg", { viewBox: `0 0 ${W} ${H}`, role: "img",
                          "aria-label": "estimated relMSE against seconds, log-log" });
  if (pts.length === 0) {
    svg.append(el("text", { x: W / 2, y: H / 2, "text-anchor": "middle" },
                  "no error estimate yet (it needs two passes)"));
    container.replaceChildren(svg);
    return svg;
  }
  const xs = pts.map((p) => Math.log10(p.elapsed_s)), ys = pts.map((p) => Math.log10(p.relmse));
  // Whole decades around the data, at least one wide, so a single point still has axes.
  let x0 = Math.floor(Math.min(...xs)), x1 = Math.ceil(Math.max(...xs));
  let y0 = Math.floor(Math.min(...ys)), y1 = Math.ceil(Math.max(...ys));
  if (x1 - x0 < 1) x1 = x0 + 1;
  if (y1 - y0 < 1) y1 = y0 + 1;
  const px = (lx) => M.left + (lx - x0) / (x1 - x0) * (W - M.left - M.right);
  const py = (ly) => H - M.bottom - (ly - y0) / (y1 - y0) * (H - M.top - M.bottom);

  for (let e = x0; e < x1; e++) {
    for (let m = 2; m < 10; m++) {
      const lx = e + Math.log10(m);
      svg.append(el("line", { class: "grid minor", x1: px(lx), x2: px(lx), y1: py(y0), y2: py(y1) }));
    }
  }
  for (let e = y0; e < y1; e++) {
    for (let m = 2; m < 10; m++) {
      const ly = e + Math.log10(m);
      svg.append(el("line", { class: "grid minor", x1: px(x0), x2: px(x1), y1: py(ly), y2: py(ly) }));
    }
  }
  for (const e of decades(10 ** x0, 10 ** x1)) {
    svg.append(el("line", { class: "grid", x1: px(e), x2: px(e), y1: py(y0), y2: py(y1) }));
    svg.append(el("text", { x: px(e), y: H - M.bottom + 14, "text-anchor": "middle" }, label(e)));
  }
  for (const e of decades(10 ** y0, 10 ** y1)) {
    svg.append(el("line", { class: "grid", x1: px(x0), x2: px(x1), y1: py(e), y2: py(e) }));
    svg.append(el("text", { x: M.left - 5, y: py(e) + 4, "text-anchor": "end" }, label(e)));
  }
  svg.append(el("line", { class: "axis", x1: px(x0), x2: px(x1), y1: py(y0), y2: py(y0) }));
  svg.append(el("line", { class: "axis", x1: px(x0), x2: px(x0), y1: py(y0), y2: py(y1) }));
  svg.append(el("text", { x: (M.left + W - M.right) / 2, y: H - 4, "text-anchor": "middle" },
                "render time (s)"));
  svg.append(el("text", { x: 12, y: (M.top + H - M.bottom) / 2, "text-anchor": "middle",
                          transform: `rotate(-90 12 ${(M.top + H - M.bottom) / 2})` }, "relMSE (estimated)"));

  // The 1/t guide through the last point, clipped to the plot box.
  const lx = xs[xs.length - 1], ly = ys[ys.length - 1];
  const ga = Math.max(x0, lx + ly - y1), gb = Math.min(x1, lx + ly - y0);
  if (gb > ga) {
    svg.append(el("line", { class: "guide", x1: px(ga), y1: py(lx + ly - ga), x2: px(gb), y2: py(lx + ly - gb) }));
  }
  svg.append(el("polyline", { class: "curve",
                              points: xs.map((x, i) => `${px(x).toFixed(1)},${py(ys[i]).toFixed(1)}`).join(" ") }));
  pts.forEach((p, i) => {
    const c = el("circle", { class: "point", cx: px(xs[i]), cy: py(ys[i]), r: 3 });
    c.append(el("title", {}, `${p.elapsed_s.toFixed(3)} s, ${p.spp} spp, relMSE ${p.relmse.toPrecision(3)}`));
    svg.append(c);
  });
  container.replaceChildren(svg);
  return svg;
}
