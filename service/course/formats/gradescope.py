"""Gradescope's autograder results.json, exactly as gradescope/autograder_samples docs/specs.md
gives it: score, execution_time, output (+ output_format), tests[] of name, score, max_score,
status, visibility, output, and leaderboard[] when the assignment asks. Nothing outside the
spec (PrairieLearn's ``gradable`` belongs to formats/prairielearn.py)."""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from service.course.assignment import Assignment
    from service.course.report import SubmissionRow

#: The output fields are Markdown (Gradescope renders "md"; our text is plain lines, which
#: Markdown shows as they are once each line break is a hard one).
OUTPUT_FORMAT = "md"


def _md(text: str) -> str:
    """Plain lines as Markdown: a hard line break (two spaces) at each line's end."""
    return "  \n".join(text.splitlines())


def leaderboard(row: "SubmissionRow") -> list[dict]:
    """Render time (lower is better) and FLIP against the reference (lower is better)."""
    entries = [{"name": "render time (s)", "value": round(row.seconds, 3) if row.seconds is not
                None else 0.0, "order": "asc"}]
    if row.flip is not None:
        entries.append({"name": "FLIP", "value": round(row.flip, 6), "order": "asc"})
    return entries


def results(row: "SubmissionRow", assignment: "Assignment") -> dict:
    from service.course.report import summary
    from service.course.scoring import grade_tests
    tests = grade_tests(assignment, row)
    out = {"score": round(sum(t["score"] for t in tests), 6),
           "execution_time": round(row.seconds, 3) if row.seconds is not None else 0.0,
           "output": _md(summary(row)), "output_format": OUTPUT_FORMAT,
           "test_output_format": OUTPUT_FORMAT,
           "tests": [{**t, "output": _md(t["output"])} for t in tests]}
    if assignment.leaderboard:
        out["leaderboard"] = leaderboard(row)
    return out
