"""PrairieLearn's external-grading results.json (PrairieLearn docs/externalGrading.md,
"Grading results"): ``gradable`` (false, with ``format_errors``, for a scene that is invalid:
no points are awarded or lost and no attempt is used), ``score`` in [0, 1], ``message``,
``output``, ``tests`` with name, points, max_points, message, output, and ``images``: labelled
PNG data URIs of the render, the reference and the FLIP or bias map, downscaled until the whole
file stays under PRAIRIELEARN_MAX_BYTES (PrairieLearn refuses results over 1 MB)."""
from __future__ import annotations

import base64
import io
import json
from typing import TYPE_CHECKING

import numpy as np

from service.config import PRAIRIELEARN_IMAGE_PX, PRAIRIELEARN_MAX_BYTES

if TYPE_CHECKING:
    from service.course.assignment import Assignment
    from service.course.report import SubmissionRow


def _png_uri(picture: np.ndarray, px: int) -> str:
    from PIL import Image
    image = Image.fromarray(np.ascontiguousarray(picture, dtype=np.uint8), "RGB")
    image.thumbnail((px, px), Image.Resampling.BOX)
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def results(row: "SubmissionRow", assignment: "Assignment",
            images: dict[str, np.ndarray] | None = None) -> dict:
    """images: label -> H x W x 3 uint8 display image (render, reference, map), in order."""
    from service.course.report import summary
    from service.course.scoring import grade_tests
    tests = grade_tests(assignment, row)
    if row.status == "invalid":
        return {"gradable": False, "format_errors": list(row.errors) or ["the scene is invalid"],
                "message": summary(row)}
    total = assignment.max_score
    earned = sum(t["score"] for t in tests)
    out = {"gradable": True, "score": round(earned / total, 6) if total > 0 else 0.0,
           "message": summary(row),
           "output": "\n".join(f"{t['name']}: {t['score']:g}/{t['max_score']:g}" for t in tests),
           "tests": [{"name": t["name"], "points": t["score"], "max_points": t["max_score"],
                      "message": t["status"], "output": t["output"]} for t in tests]}
    px = PRAIRIELEARN_IMAGE_PX
    while images:
        out["images"] = [{"label": label, "url": _png_uri(picture, px)}
                         for label, picture in images.items()]
        if len(json.dumps(out).encode()) < PRAIRIELEARN_MAX_BYTES or px <= 16:
            break
        px //= 2
    if images and len(json.dumps(out).encode()) >= PRAIRIELEARN_MAX_BYTES:
        del out["images"]
    return out
