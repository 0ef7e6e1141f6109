"""An assignment's tests applied to one submission's row: a score and an output per test.

A pure function of the row (status, figures against the reference, scene features, the bias
verdict) and the assignment, so a regrade with other thresholds needs no render. Each result is
a dict in the shape every output format starts from (Gradescope's test: name, score, max_score,
status, visibility, output).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

from service.course.assignment import Assignment, TestSpec

if TYPE_CHECKING:
    from service.course.report import SubmissionRow


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.4g}"


def _lines(title: str, items) -> str:
    items = list(items)
    return title + "".join(f"\n  {item}" for item in items)


def _count(items: list, noun: str) -> str:
    return f"{len(items)} {noun}{'' if len(items) == 1 else 's'}"


def _not_rendered(row: "SubmissionRow") -> str | None:
    if row.status == "invalid":
        return "not rendered: the scene is invalid"
    if row.status == "failed":
        return _lines("the render failed:", row.errors or ["(no error recorded)"])
    if row.status == "canceled":
        return "the render was canceled before it finished"
    if row.status != "done":
        return "not rendered yet"
    return None


def partial_credit(value: float, full_at: float, zero_at: float, higher_is_better: bool) -> float:
    """1 at or better than full_at, 0 at or worse than zero_at, linear between."""
    if higher_is_better:
        value, full_at, zero_at = -value, -full_at, -zero_at
    if value <= full_at:
        return 1.0
    if value >= zero_at:
        return 0.0
    return (zero_at - value) / (zero_at - full_at)


def _fraction(spec: TestSpec, row: "SubmissionRow") -> tuple[float, str]:
    """(fraction of the points earned in [0, 1], what to tell the student)."""
    rule = spec.rule
    kind = rule.kind
    if kind == "valid_scene":
        if row.status != "invalid":
            return 1.0, _lines("the scene is valid", (f"warning: {w}" for w in row.warnings))
        return 0.0, _lines(f"the scene is invalid ({_count(row.errors, 'error')}):", row.errors)
    if kind == "feature":
        if row.features is None:
            return 0.0, "not checked: the scene is invalid"
        have = row.features.get(rule.feature, 0)
        wants = []
        ok = True
        if rule.at_least is not None:
            wants.append(f"at least {rule.at_least}")
            ok &= have >= rule.at_least
        if rule.below is not None:
            wants.append(f"fewer than {rule.below}")
            ok &= have < rule.below
        return (1.0 if ok else 0.0), (f"the scene has {have} {rule.feature} (wanted "
                                      f"{' and '.join(wants)})")
    if row.student_image and kind in ("no_invalid_samples", "within_budget"):
        return 1.0, "the student's own render: not rendered by paintfarm"
    if kind == "unbiased":
        if row.bias_unbiased is None:
            return 0.0, "not tested: " + (_not_rendered(row) or
                                          "there is no student image or reference to compare")
        return (1.0 if row.bias_unbiased else 0.0), row.bias_summary or ""
    why = _not_rendered(row)
    if why and kind != "matches_reference":
        return 0.0, why
    if kind == "no_invalid_samples":
        if row.invalid_samples:
            return 0.0, (f"{row.invalid_samples} invalid samples (NaN, infinite or negative "
                         f"radiance) were dropped: look for a division by zero or a bad normal")
        return 1.0, "no invalid samples"
    if kind == "within_budget":
        if row.stop_reason == "time_limit":
            return 0.0, (f"stopped at the time limit after {_fmt(row.seconds)} s with {row.spp} "
                         f"spp: the scene is too slow for the budget")
        if row.stop_reason == "core_budget":
            return 0.0, (f"stopped at its budget after {_fmt(row.core_seconds)} core-seconds "
                         f"with {row.spp} spp: the scene is too slow for the budget")
        return 1.0, f"rendered within the budget ({row.spp} spp in {_fmt(row.seconds)} s)"
    # matches_reference
    value = {"flip": row.flip, "relmse": row.relmse_ref, "psnr": row.psnr}[rule.metric]
    if value is None:
        return 0.0, "not compared: there is no image to compare"
    figures = (f"FLIP {_fmt(row.flip)}, relMSE {_fmt(row.relmse_ref)}, PSNR {_fmt(row.psnr)} dB "
               f"against the reference")
    if spec.points == 0:
        return 1.0, figures + " (no pass threshold: not scored)"
    frac = partial_credit(value, rule.full_at, rule.zero_at, rule.metric == "psnr")
    name = {"flip": "FLIP", "relmse": "relMSE", "psnr": "PSNR"}[rule.metric]
    if rule.full_at == rule.zero_at:
        where = (f"within the threshold {rule.full_at:g}" if frac == 1 else
                 f"{'below' if rule.metric == 'psnr' else 'above'} the threshold {rule.full_at:g}")
    else:
        where = (f"{name} {_fmt(value)}: full credit at {rule.full_at:g}, none at "
                 f"{rule.zero_at:g}: {frac:.0%} of the points")
    return frac, f"{figures}: {where}"


def grade_tests(assignment: Assignment, row: "SubmissionRow") -> list[dict]:
    results = []
    for spec in assignment.tests:
        frac, output = _fraction(spec, row)
        score = round(spec.points * frac, 6)
        results.append({"name": spec.name, "score": score, "max_score": spec.points,
                        "status": "passed" if frac >= 1.0 else "failed",
                        "visibility": spec.visibility, "output": output})
    return results
