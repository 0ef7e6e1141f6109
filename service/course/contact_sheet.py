"""The contact sheet: every submission's thumbnail in one PNG, labelled with its student id and a
status badge; a submission without an image gets a labelled placeholder, never a missing cell.

Labels are hostile text (any Unicode, emoji, right-to-left, lone surrogates, control characters):
what the font cannot draw is written as its escape (\\U0001f600), and a label that still fails
to draw falls back to its ASCII escape, so the sheet is always drawn.
"""
from __future__ import annotations

import math
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from service.config import (SHEET_COLUMNS, SHEET_FONT_PX, SHEET_FONTS, SHEET_LABEL_PX,
                            SHEET_PADDING_PX, SHEET_TITLE_PX, STATUS_COLOURS, THUMB_PX)
from tracer import to_display

if TYPE_CHECKING:
    from service.course.report import SubmissionRow

BACKGROUND = (250, 250, 250)
THUMB_BACKGROUND = (24, 24, 24)       # behind a thumbnail of another aspect ratio
PLACEHOLDER = (222, 222, 222)
PLACEHOLDER_INK = (150, 150, 150)
INK = (20, 20, 20)
FACT_INK = (90, 90, 90)
BADGE_INK = (255, 255, 255)


# --- Layout ------------------------------------------------------------------------------------

def layout(n: int) -> tuple[int, int, int, int]:
    """(columns, rows, width, height) of the sheet for n cells (an empty batch: one empty row)."""
    columns = max(1, min(SHEET_COLUMNS, n))
    rows = max(1, math.ceil(n / columns))
    width = SHEET_PADDING_PX + columns * (THUMB_PX + SHEET_PADDING_PX)
    height = SHEET_TITLE_PX + SHEET_PADDING_PX + rows * (THUMB_PX + SHEET_LABEL_PX + SHEET_PADDING_PX)
    return columns, rows, width, height


def cell_origin(index: int, columns: int) -> tuple[int, int]:
    """Top-left pixel of cell index's thumbnail square (its label strip is below it)."""
    row, column = divmod(index, columns)
    return (SHEET_PADDING_PX + column * (THUMB_PX + SHEET_PADDING_PX),
            SHEET_TITLE_PX + SHEET_PADDING_PX + row * (THUMB_PX + SHEET_LABEL_PX + SHEET_PADDING_PX))


# --- Text that always draws --------------------------------------------------------------------

@lru_cache(maxsize=8)
def font(size: int = SHEET_FONT_PX) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    for path in SHEET_FONTS:
        try:
            return ImageFont.truetype(path, size)
        except OSError:
            continue
    return ImageFont.load_default(size=size)


def _escape(ch: str) -> str:
    return ascii(ch)[1:-1]


@lru_cache(maxsize=8)
def _notdef(face: ImageFont.FreeTypeFont) -> bytes:
    # What the font draws for a character it lacks (a private-use code point no font has).
    return _glyph(face, "\U0010fffd")


def _glyph(face: ImageFont.FreeTypeFont, ch: str) -> bytes:
    mask = face.getmask(ch)
    return bytes(mask.size) + bytes(mask)


@lru_cache(maxsize=4096)
def _drawable(face, ch: str) -> bool:
    if ch.isspace() and ch != " " or 0xD800 <= ord(ch) <= 0xDFFF or ord(ch) < 32 or ord(ch) == 127:
        return False  # line breaks, controls and lone surrogates never go onto a label
    if not isinstance(face, ImageFont.FreeTypeFont):
        return ord(ch) < 256  # Pillow's bitmap font: Latin-1 only
    try:
        return _glyph(face, ch) != _notdef(face)
    except Exception:
        return False


def drawable_text(text: str, face) -> str:
    """text with each character the font cannot draw replaced by its Python escape."""
    return "".join(ch if _drawable(face, ch) else _escape(ch) for ch in text)


def _fit(draw: ImageDraw.ImageDraw, text: str, face, width: int) -> str:
    """text, cut with an ellipsis to fit width pixels."""
    if draw.textlength(text, font=face) <= width:
        return text
    ellipsis = "…" if _drawable(face, "…") else "..."
    lo, hi = 0, len(text)
    while lo < hi:  # the longest prefix that fits with the ellipsis
        mid = (lo + hi + 1) // 2
        if draw.textlength(text[:mid] + ellipsis, font=face) <= width:
            lo = mid
        else:
            hi = mid - 1
    return text[:lo] + ellipsis


def draw_label(draw: ImageDraw.ImageDraw, xy: tuple[int, int], text: str, width: int,
               fill=INK, face=None) -> None:
    """Draw text at xy within width pixels; never raises on what the text holds."""
    face = face or font()
    try:
        draw.text(xy, _fit(draw, drawable_text(text, face), face, width), font=face, fill=fill)
    except Exception:
        fallback = ImageFont.load_default()
        draw.text(xy, _fit(draw, ascii(text)[1:-1], fallback, width), font=fallback, fill=fill)


# --- Cells -------------------------------------------------------------------------------------

def thumbnail(image: np.ndarray) -> Image.Image:
    """A THUMB_PX square: the image scaled to fit (aspect kept), centred on a dark ground.
    A float image is linear radiance (shown through tracer.to_display), uint8 is display."""
    pixels = np.asarray(image)
    if pixels.dtype != np.uint8:
        pixels = to_display(pixels.astype(np.float32))
    if pixels.ndim == 2:
        pixels = np.repeat(pixels[:, :, None], 3, axis=2)
    picture = Image.fromarray(np.ascontiguousarray(pixels[:, :, :3]), "RGB")
    scale = min(THUMB_PX / picture.width, THUMB_PX / picture.height)
    size = (max(1, round(picture.width * scale)), max(1, round(picture.height * scale)))
    # Up-scaled small renders stay crisp pixels; down-scaled ones are filtered.
    picture = picture.resize(size, Image.Resampling.NEAREST if scale > 1 else Image.Resampling.LANCZOS)
    square = Image.new("RGB", (THUMB_PX, THUMB_PX), THUMB_BACKGROUND)
    square.paste(picture, ((THUMB_PX - size[0]) // 2, (THUMB_PX - size[1]) // 2))
    return square


def placeholder(row: "SubmissionRow") -> Image.Image:
    """A labelled grey square for a submission without an image (a cross, its status, the first
    error)."""
    square = Image.new("RGB", (THUMB_PX, THUMB_PX), PLACEHOLDER)
    draw = ImageDraw.Draw(square)
    draw.line((0, 0, THUMB_PX - 1, THUMB_PX - 1), fill=PLACEHOLDER_INK, width=1)
    draw.line((0, THUMB_PX - 1, THUMB_PX - 1, 0), fill=PLACEHOLDER_INK, width=1)
    badge = STATUS_COLOURS.get(row.status, INK)
    margin = 6
    draw.rectangle((margin, THUMB_PX // 2 - 12, THUMB_PX - margin, THUMB_PX // 2 + 12),
                   fill=PLACEHOLDER)
    headline = {"invalid": "invalid scene", "failed": "render failed",
                "canceled": "canceled"}.get(row.status, "no image yet")
    draw_label(draw, (margin + 2, THUMB_PX // 2 - 11), headline, THUMB_PX - 2 * margin - 4,
               fill=badge)
    if row.errors:
        draw_label(draw, (margin + 2, THUMB_PX // 2 + 1), row.errors[0], THUMB_PX - 2 * margin - 4,
                   fill=INK, face=font(SHEET_FONT_PX - 2))
    return square


def _badge(draw: ImageDraw.ImageDraw, xy: tuple[int, int], row: "SubmissionRow") -> None:
    """The status badge and the score beside it."""
    face = font()
    x, y = xy
    w = int(draw.textlength(row.status, font=face)) + 8
    draw.rounded_rectangle((x, y, x + w, y + SHEET_FONT_PX + 3), radius=3,
                           fill=STATUS_COLOURS.get(row.status, INK))
    draw.text((x + 4, y + 1), row.status, font=face, fill=BADGE_INK)
    if row.score is not None:
        draw_label(draw, (x + w + 4, y + 1), f"score {row.score:g}", THUMB_PX - w - 4)


def _facts(row: "SubmissionRow") -> str:
    """The third label line: what a grader looks at next (FLIP, an early stop, bad samples)."""
    facts = []
    if row.flip is not None:
        facts.append(f"FLIP {row.flip:.3f}")
    if row.stop_reason and row.stop_reason not in ("spp", "failed", "canceled"):
        facts.append(row.stop_reason)
    if row.invalid_samples:
        facts.append(f"{row.invalid_samples} invalid samples")
    if row.status == "invalid":
        facts.append(f"{len(row.errors)} error{'s' if len(row.errors) != 1 else ''}")
    return " · ".join(facts)


def contact_sheet(rows: list["SubmissionRow"], thumbnails: dict[str, np.ndarray | None], *,
                  title: str) -> Image.Image:
    """The sheet, one cell per row in the rows' order."""
    columns, _, width, height = layout(len(rows))
    sheet = Image.new("RGB", (width, height), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    tally = {}
    for row in rows:
        tally[row.status] = tally.get(row.status, 0) + 1
    heading = f"{title} · {len(rows)} submissions: " + ", ".join(
        f"{n} {status}" for status, n in sorted(tally.items(), key=lambda kv: -kv[1]))
    draw_label(draw, (SHEET_PADDING_PX, (SHEET_TITLE_PX - SHEET_FONT_PX) // 2 + 2), heading,
               width - 2 * SHEET_PADDING_PX, face=font(SHEET_FONT_PX + 2))
    for index, row in enumerate(rows):
        x, y = cell_origin(index, columns)
        image = thumbnails.get(row.student)
        try:
            cell = thumbnail(image) if image is not None else placeholder(row)
        except Exception:  # an image that will not convert still gets its labelled cell
            cell = placeholder(row)
        sheet.paste(cell, (x, y))
        line = SHEET_FONT_PX + 4
        draw_label(draw, (x, y + THUMB_PX + 3), row.student, THUMB_PX)
        _badge(draw, (x, y + THUMB_PX + 3 + line), row)
        draw_label(draw, (x, y + THUMB_PX + 5 + 2 * line), _facts(row), THUMB_PX, fill=FACT_INK)
    return sheet
