"""A Canvas gradebook import CSV: Student, ID, SIS User ID, SIS Login ID, Section, then one
column of the assignment's points (Canvas matches rows by ID or SIS Login ID; a second row
"Points Possible" as Canvas's own export writes it). Without a roster the student id is the SIS
Login ID and the name; a roster CSV (columns student, name, id, sis_user_id, sis_login_id,
section) fills in what Canvas knows."""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Iterable

from tracer import write_durably

from service.course.report import SubmissionRow, guard_cell

HEADER = ("Student", "ID", "SIS User ID", "SIS Login ID", "Section")


def read_roster(path: str | Path) -> dict[str, dict[str, str]]:
    with open(path, encoding="utf-8-sig", newline="") as f:
        return {r["student"]: r for r in csv.DictReader(f)}


def write_csv(path: str | Path, rows: Iterable[SubmissionRow], *, assignment_name: str,
              max_score: float, roster: dict[str, dict[str, str]] | None = None) -> None:
    roster = roster or {}
    write_durably(path, lambda tmp: _write(tmp, rows, assignment_name, max_score, roster))


def _write(path: Path, rows, assignment_name: str, max_score: float, roster: dict) -> None:
    # A lone surrogate (an undecodable zip name) is written as its escape, as report.csv does.
    with open(path, "w", encoding="utf-8", errors="backslashreplace", newline="") as f:
        w = csv.writer(f)
        w.writerow((*HEADER, assignment_name))
        w.writerow(("    Points Possible", "", "", "", "", f"{max_score:g}"))
        for row in rows:
            r = roster.get(row.student, {})
            cells = (r.get("name") or row.student, r.get("id", ""), r.get("sis_user_id", ""),
                     r.get("sis_login_id") or row.student, r.get("section", ""))
            score = "" if row.score is None else f"{row.score:g}"
            w.writerow((*(guard_cell(c) for c in cells), score))
