"""Assignment files: validation with field paths, weighted tests with partial credit, scene
features read from the scene model, the flags' shorthand, and the published JSON Schema."""
import json
from pathlib import Path

import pytest
from pydantic import BaseModel

from service.course.assignment import (AssignmentError, json_schema, load_assignment,
                                       parse_assignment, scene_features, shorthand)
from service.course.report import SubmissionRow, results_json, score
from service.course.scoring import grade_tests, partial_credit
from tests.service.conftest import ROOT
from tracer import load_scene

EXAMPLE = ROOT / "examples" / "assignment.toml"
COURSE = ROOT / "examples" / "course"


def minimal(**extra):
    return {"tests": [{"name": "valid", "rule": {"kind": "valid_scene"}}], **extra}


def errors_of(data) -> list[str]:
    with pytest.raises(AssignmentError) as info:
        parse_assignment(data)
    return info.value.errors


def test_the_example_assignment_file_loads():
    a, base = load_assignment(EXAMPLE)
    assert base == EXAMPLE.parent and a.leaderboard and a.budget.spp == 8
    assert a.reference.scene == "course/ada.json"
    assert [t.points for t in a.tests] == [1, 1, 1, 1, 1, 1, 2, 4] and a.max_score == 12
    assert a.tests[-1].visibility == "after_due_date"


def test_errors_name_the_field_path_and_the_rule():
    bad = {"budget": {"spp": 0, "colour": 1},
           "tests": [{"name": "a", "points": -1, "rule": {"kind": "valid_scene"}},
                     {"name": "b", "rule": {"kind": "matches_reference", "metric": "flip",
                                            "full_at": 0.5, "zero_at": 0.1}},
                     {"name": "c", "rule": {"kind": "feature", "feature": "glsas"}},
                     {"name": "d", "visibility": "later", "rule": {"kind": "nope"}}]}
    errs = errors_of(bad)
    assert "budget.spp: Input should be greater than or equal to 1" in errs
    assert "budget.colour: unknown field (not part of the assignment format)" in errs
    assert "tests[0].points: Input should be greater than or equal to 0" in errs
    assert any(e.startswith("tests[1].rule.zero_at: must be above or equal to full_at") for e in errs)
    assert any(e.startswith("tests[2].rule.feature: unknown feature 'glsas' (known: ") for e in errs)
    assert any(e.startswith("tests[3].visibility: ") for e in errs)
    assert any(e.startswith("tests[3].rule: ") for e in errs)


def test_rules_that_need_a_reference_say_so():
    errs = errors_of(minimal(tests=[{"name": "m", "rule": {"kind": "matches_reference",
                                                            "full_at": 0.1, "zero_at": 0.2}}]))
    assert errs == ["tests[0].rule: matches_reference needs a [reference]"]
    errs = errors_of(minimal(reference={"scene": "x.json"},
                             tests=[{"name": "u", "rule": {"kind": "unbiased"}}]))
    assert errs[0].startswith("tests[0].rule: unbiased grades a student's own render")
    assert errors_of(minimal(reference={"scene": "x.json", "job": "j"}))[0].startswith(
        "reference: give exactly one of file, scene, job, own_scene (got scene, job)")
    assert errors_of(minimal(tests=[{"name": "a", "rule": {"kind": "valid_scene"}},
                                    {"name": "a", "rule": {"kind": "valid_scene"}}])) == [
        "tests[1].name: 'a' is used twice"]
    assert errors_of(b"{not json")[0].startswith("(assignment): not valid JSON")


def test_toml_errors_and_unreadable_files(tmp_path):
    (tmp_path / "a.toml").write_text("tests = [", encoding="utf-8")
    with pytest.raises(AssignmentError) as info:
        load_assignment(tmp_path / "a.toml")
    assert info.value.errors[0].startswith("(assignment): not valid TOML")
    with pytest.raises(AssignmentError) as info:
        load_assignment(tmp_path / "missing.toml")
    assert "cannot read" in info.value.errors[0]


@pytest.mark.parametrize("value,expected", [(0.05, 1.0), (0.01, 1.0), (0.275, 0.5), (0.5, 0.0),
                                            (0.9, 0.0), (0.1625, 0.75)])
def test_partial_credit_is_linear_between_the_two_thresholds(value, expected):
    assert partial_credit(value, 0.05, 0.5, False) == pytest.approx(expected)


def test_partial_credit_for_psnr_where_higher_is_better():
    assert partial_credit(40, 35, 20, True) == 1.0
    assert partial_credit(20, 35, 20, True) == 0.0
    assert partial_credit(30, 35, 20, True) == pytest.approx(10 / 15)


def test_weighted_tests_score_a_row_with_their_points_and_visibility():
    a = parse_assignment({"reference": {"job": "ref"}, "leaderboard": True, "tests": [
        {"name": "valid", "points": 2, "rule": {"kind": "valid_scene"}},
        {"name": "close", "points": 4, "visibility": "after_due_date",
         "rule": {"kind": "matches_reference", "metric": "relmse", "full_at": 0.01, "zero_at": 0.11}},
        {"name": "glass", "points": 3, "visibility": "hidden",
         "rule": {"kind": "feature", "feature": "glass"}}]})
    row = SubmissionRow(student="s", status="done", spp=8, seconds=2.0, flip=0.2,
                        relmse_ref=0.06, psnr=30.0, features={"glass": 0, "objects": 3})
    tests = {t["name"]: t for t in grade_tests(a, row)}
    assert tests["valid"]["score"] == 2 and tests["valid"]["status"] == "passed"
    assert tests["close"]["score"] == pytest.approx(2.0) and tests["close"]["status"] == "failed"
    assert "50% of the points" in tests["close"]["output"]
    assert tests["close"]["visibility"] == "after_due_date"
    assert tests["glass"]["score"] == 0 and "has 0 glass" in tests["glass"]["output"]
    res = results_json(row, with_reference=True, pass_flip=None, assignment=a)
    assert res["score"] == pytest.approx(4.0)
    assert res["leaderboard"] == [{"name": "render time (s)", "value": 2.0, "order": "asc"},
                                  {"name": "FLIP", "value": 0.2, "order": "asc"}]
    scored = score(row, with_reference=True, pass_flip=None, assignment=a)
    assert scored.score == pytest.approx(4.0) and scored.max_score == 9 and len(scored.tests) == 3


def test_the_flags_are_the_shorthand_of_a_three_test_assignment():
    a = shorthand(with_reference=True, pass_flip=0.1)
    assert [(t.name, t.points) for t in a.tests] == [("scene is valid", 1), (
        "renders without invalid samples", 1), ("matches the reference", 1)]
    assert [t.points for t in shorthand(with_reference=True, pass_flip=None).tests] == [1, 1, 0]
    assert len(shorthand(with_reference=False, pass_flip=None).tests) == 2


def test_scene_features_of_the_example_course():
    ada = scene_features(load_scene(COURSE / "ada.json"))
    assert ada["glass"] == 1 and ada["mirror"] == 1 and ada["emitter"] == 1
    assert ada["objects"] == 10 and ada["sphere"] == 4 and ada["plane"] == 6
    assert ada["triangles"] == 0 and "mesh" not in ada
    lena = scene_features(load_scene(COURSE / "lena" / "scene.json"))
    assert lena["mesh"] == 1 and lena["triangles"] == 4


def test_scene_features_read_the_model_generically():
    """A material type the scene format does not have yet (a rough conductor with a texture)
    is counted without any change to scene_features: it walks the model's data."""
    class Checker(BaseModel):
        type: str = "checkerboard"
        scale: float = 4.0

    class Conductor(BaseModel):
        type: str = "conductor"
        roughness: float = 0.3
        albedo: Checker = Checker()
        emission: float = 0.0

    class Disk(BaseModel):
        type: str = "disk"
        material: str = "metal"

    class FakeScene:
        objects = [Disk(), Disk()]

        @staticmethod
        def material_of(obj):
            return Conductor()

    f = scene_features(FakeScene())
    assert f == {"disk": 2, "conductor": 2, "checkerboard": 2, "texture": 2, "rough": 2,
                 "objects": 2, "triangles": 0}


def test_the_published_schema_is_up_to_date():
    published = json.loads((ROOT / "docs" / "assignment.schema.json").read_text())
    assert published == json_schema(), \
        "run: python -m service.course.assignment > docs/assignment.schema.json"
    import jsonschema
    jsonschema.validate(json.loads(json.dumps(minimal())), published)
