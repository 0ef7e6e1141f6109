"""index.html: a batch's report as one self-contained page (thumbnails inlined as data: URIs,
the sortable table, every student's errors, the batch's options) that opens offline.

Student ids, errors and options are hostile text: every piece is HTML-escaped, none goes into
the script, and a Content-Security-Policy that allows only this page's own script and style (by
hash) and data: images stops anything that slipped through from running or loading.
"""
from __future__ import annotations

import base64
import hashlib
import html
import io
import json
from typing import TYPE_CHECKING
from urllib.parse import quote

import numpy as np

from service.course.contact_sheet import placeholder, thumbnail

if TYPE_CHECKING:
    from service.course.report import SubmissionRow

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #141414; background: #fafafa; }
h1 { font-size: 1.4em; margin-bottom: 0.2em; }
.counts span { margin-right: 1em; }
table { border-collapse: collapse; font-size: 0.9em; }
th, td { border-bottom: 1px solid #ddd; padding: 4px 6px; vertical-align: top; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
th button { font: inherit; font-weight: bold; border: 0; background: none; cursor: pointer; padding: 0; }
th[aria-sort="ascending"] button::after { content: " \\25B2"; }
th[aria-sort="descending"] button::after { content: " \\25BC"; }
img.thumb { width: 96px; height: 96px; display: block; }
img.flipmap { width: 64px; height: 64px; display: block; margin: 0.3em 0 0 auto; }
.student { font-weight: bold; overflow-wrap: anywhere; }
.stop { font-size: 0.85em; color: #444; margin-top: 0.3em; }
.links a { margin-right: 0.5em; font-size: 0.85em; }
.badge { color: #fff; border-radius: 3px; padding: 1px 6px; white-space: nowrap; }
.status-done { background: #2e8b57; } .status-invalid { background: #d67800; }
.status-failed { background: #c81e2d; } .status-canceled { background: #6e6e6e; }
.status-queued, .status-running { background: #466ebe; }
td.details { min-width: 16em; max-width: 30em; }
ul { margin: 0.2em 0 0; padding-left: 1.2em; overflow-wrap: anywhere; }
ul.errors { color: #a01020; } ul.integrity { color: #6a3d9a; } ul.warnings { color: #8a5a00; } ul.notes { color: #444; }
table.options td:first-child { font-family: monospace; }
ul.tests { list-style: none; padding-left: 0; } ul.tests pre { margin: 0 0 0.3em; white-space: pre-wrap; font-size: 0.85em; }
li.test-passed b { color: #1e6b3f; } li.test-failed b { color: #a01020; } .vis { color: #666; font-size: 0.8em; }
img.biasmap { width: 64px; height: 64px; display: block; margin: 0.3em 0 0 auto; }
"""

# Sorts the table by a clicked column: reads each cell's data-sort (numbers where the column is
# numeric; empty cells last). It reads the page, it never writes text into it.
_SCRIPT = """
document.querySelectorAll("table.sortable").forEach(function (table) {
  var heads = table.tHead.rows[0].cells;
  Array.prototype.forEach.call(heads, function (th, column) {
    var button = th.querySelector("button");
    if (!button) return;
    button.addEventListener("click", function () {
      var ascending = th.getAttribute("aria-sort") !== "ascending";
      Array.prototype.forEach.call(heads, function (h) { h.removeAttribute("aria-sort"); });
      th.setAttribute("aria-sort", ascending ? "ascending" : "descending");
      var numeric = th.dataset.type === "number";
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      rows.sort(function (a, b) {
        var x = a.cells[column].dataset.sort, y = b.cells[column].dataset.sort;
        if (x === "" || y === "") return (x === "") - (y === "");
        var d = numeric ? parseFloat(x) - parseFloat(y) : x.localeCompare(y);
        return ascending ? d : -d;
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
"""


def _csp_hash(text: str) -> str:
    return "'sha256-" + base64.b64encode(hashlib.sha256(text.encode()).digest()).decode() + "'"


CONTENT_SECURITY_POLICY = (f"default-src 'none'; img-src data:; style-src {_csp_hash(_STYLE)}; "
                           f"script-src {_csp_hash(_SCRIPT)}; base-uri 'none'; form-action 'none'")

# (header, row field or None for a computed cell, numeric)
_COLUMNS = (("image", None, False), ("student", "student", False), ("status", "status", False),
            ("size", None, True), ("spp", "spp", True), ("seconds", "seconds", True),
            ("core-s", "core_seconds", True), ("budget core-s", "budget_core_s", True),
            ("samples/s", "samples_per_s", True), ("invalid samples", "invalid_samples", True),
            ("relMSE est.", "relmse_estimate", True), ("relMSE ref.", "relmse_ref", True),
            ("FLIP", "flip", True), ("PSNR dB", "psnr", True), ("score", "score", True))


def e(value) -> str:
    """Escaped text for an element or a quoted attribute (a lone surrogate becomes its escape)."""
    text = str(value).encode("utf-8", "backslashreplace").decode("utf-8")
    return html.escape(text, quote=True)


def _png_uri(picture) -> str:
    buffer = io.BytesIO()
    picture.save(buffer, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buffer.getvalue()).decode("ascii")


def _number(value) -> str:
    if value is None:
        return ""
    if isinstance(value, int) or abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.4g}"


def _list(kind: str, items: list[str]) -> str:
    if not items:
        return ""
    return f'<ul class="{kind}">' + "".join(f"<li>{e(item)}</li>" for item in items) + "</ul>"


def _tests(row: "SubmissionRow") -> str:
    """Every test of the assignment: its points and its output (the student's results.json)."""
    if not row.tests:
        return ""
    items = "".join(
        f'<li class="test-{e(t["status"])}"><b>{e(t["name"])}</b> {e(format(t["score"], "g"))}'
        f'/{e(format(t["max_score"], "g"))} <span class="vis">({e(t["visibility"])})</span>'
        f'<pre>{e(t["output"])}</pre></li>' for t in row.tests)
    return f'<ul class="tests">{items}</ul>'


def _folder(row: "SubmissionRow") -> str:
    """The student's folder as a relative URL (report.student_dirname, percent-encoded)."""
    from service.course.report import student_dirname
    return quote(student_dirname(row.student), safe="")


def _links(row: "SubmissionRow", has_image: bool) -> str:
    """Links to the files write_submission wrote for this row."""
    folder = _folder(row)
    names = (["image.png", "image.exr"] if has_image else []) + \
        (["scene.json"] if row.status != "invalid" else []) + \
        (["flip.png"] if row.flip is not None else []) + \
        (["bias.png"] if row.bias_unbiased is not None else []) + ["results.json"]
    return '<div class="links">' + "".join(
        f'<a href="{e(folder)}/{name}">{name}</a>' for name in names) + "</div>"


def _row(row: "SubmissionRow", image: np.ndarray | None, flip_map: np.ndarray | None,
         bias_map: np.ndarray | None = None) -> str:
    try:
        picture = thumbnail(image) if image is not None else placeholder(row)
    except Exception:
        picture = placeholder(row)
    cells = []
    for header, field, numeric in _COLUMNS:
        if header == "image":
            img = (f'<img class="thumb" alt="{e(row.status)}: {e(row.student)}" '
                   f'src="{_png_uri(picture)}">')
            if image is not None:   # the thumbnail opens the full image
                img = f'<a href="{e(_folder(row))}/image.png">{img}</a>'
            cells.append(f'<td data-sort="">{img}</td>')
        elif header == "student":
            # The student's errors, warnings and notes go under the name: read with it, and the
            # table stays narrow enough for a laptop's screen.
            details = (_list("errors", row.errors) + _list("warnings", row.warnings)
                       + _list("notes", row.notes) + _list("integrity", row.integrity)
                       + _tests(row))
            if bias_map is not None:   # where the student's render is biased, at a glance
                details += (f'<a href="{e(_folder(row))}/bias.png"><img class="biasmap" '
                            f'alt="bias map" src="{_png_uri(thumbnail(bias_map))}"></a>')
            cells.append(f'<td class="details" data-sort="{e(row.student)}"><div class="student">'
                         f'{e(row.student)}</div>{_links(row, image is not None)}{details}</td>')
        elif header == "status":
            stop = (f'<div class="stop">{e(row.stop_reason)}</div>'
                    if row.stop_reason and row.stop_reason != row.status else "")
            cells.append(f'<td data-sort="{e(row.status)}"><span class="badge status-{e(row.status)}">'
                         f'{e(row.status)}</span>{stop}</td>')
        elif header == "size":
            pixels = row.width * row.height if row.width and row.height else None
            text = f"{row.width}x{row.height}" if pixels else ""
            cells.append(f'<td class="num" data-sort="{pixels or ""}">{text}</td>')
        elif header == "FLIP" and flip_map is not None and row.flip is not None:
            # The error map under the figure: where the image differs, at a glance.
            cells.append(f'<td class="num" data-sort="{e(row.flip)}">{e(_number(row.flip))}'
                         f'<a href="{e(_folder(row))}/flip.png"><img class="flipmap" alt="FLIP map"'
                         f' src="{_png_uri(thumbnail(flip_map))}"></a></td>')
        else:
            value = getattr(row, field)
            if numeric:
                cells.append(f'<td class="num" data-sort="{"" if value is None else e(value)}">'
                             f'{e(_number(value))}</td>')
            else:
                cells.append(f'<td data-sort="{e(value or "")}">{e(value or "")}</td>')
    return "<tr>" + "".join(cells) + "</tr>"


def _integrity(rows: list["SubmissionRow"]) -> str:
    """The integrity section: hints to look at, never a verdict."""
    flagged = [r for r in rows if r.integrity]
    if not flagged:
        return ('<h2>Integrity</h2><p>No submission is a copy or near copy of another or of an '
                'example scene, and no two renders match more closely than noise allows.</p>')
    items = "".join(f'<li><span class="student">{e(r.student)}</span>{_list("notes", r.integrity)}'
                    f'</li>' for r in flagged)
    return ('<h2>Integrity</h2><p>Hints to look at, never a verdict on their own: students may '
            f'start from the same example scene.</p><ul class="integrity">{items}</ul>')


def _options(options: dict) -> str:
    lines = []
    for key, value in options.items():
        text = value if isinstance(value, str) else json.dumps(value, ensure_ascii=False, default=str)
        lines.append(f"<tr><td>{e(key)}</td><td>{e(text)}</td></tr>")
    return '<table class="options">' + "".join(lines) + "</table>"


def report_html(rows: list["SubmissionRow"], thumbnails: dict[str, np.ndarray | None], *,
                title: str, options: dict, flip_maps: dict[str, np.ndarray] | None = None,
                bias_maps: dict[str, np.ndarray] | None = None) -> str:
    """The page. thumbnails as for the contact sheet; flip_maps (uint8 FLIP error maps by
    student) are shown under the FLIP figures."""
    flip_maps = flip_maps or {}
    bias_maps = bias_maps or {}
    from service.course.report import counts
    number = ' data-type="number"'
    heads = "".join(
        f'<th scope="col"{number if numeric else ""}>'
        + (f"<button type=\"button\">{e(header)}</button>" if header != "image" else e(header))
        + "</th>"
        for header, _, numeric in _COLUMNS)
    tally = "".join(f'<span class="badge status-{e(status)}">{e(status)} {n}</span>'
                    for status, n in counts(rows).items() if n)
    body = "\n".join(_row(row, thumbnails.get(row.student), flip_maps.get(row.student),
                          bias_maps.get(row.student)) for row in rows)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{e(CONTENT_SECURITY_POLICY)}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{e(title)}</title>
<style>{_STYLE}</style>
</head>
<body>
<h1>{e(title)}</h1>
<p class="counts">{len(rows)} submissions: {tally}</p>
<h2>Submissions</h2>
<p>Click a column's name to sort by it. Each student's files are in the folder beside this page.</p>
<table class="sortable" id="submissions">
<thead><tr>{heads}</tr></thead>
<tbody>
{body}
</tbody>
</table>
{_integrity(rows)}
<h2>Options</h2>
{_options(options)}
<script>{_SCRIPT}</script>
</body>
</html>
"""
