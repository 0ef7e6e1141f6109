"""Integrity hints: copies that rename materials, reorder keys and objects; near copies; copies
of an example scene; renders that match too closely; the column and the section of a batch."""
import json
import os
import shutil

import numpy as np

from service.course.integrity import canonical, example_scenes, find, near_key
from service.course.report import read_csv
from tests.service.conftest import ROOT
from tests.service.test_batches import paintfarm
from tracer import load_scene

COURSE = ROOT / "examples" / "course"


def rendered(path):
    """A scene as a batch writes it (validated, defaults filled in)."""
    return load_scene(path).model_dump(mode="json")


def disguised(scene: dict) -> dict:
    """The same scene with its materials renamed, its objects reversed and its keys reordered."""
    names = {m: f"mat{i}" for i, m in enumerate(scene["materials"])}
    out = {"render": scene["render"], "objects": [], "camera": dict(reversed(scene["camera"].items())),
           "materials": {names[m]: v for m, v in scene["materials"].items()}, "name": "mine, honest"}
    for obj in reversed(scene["objects"]):
        obj = dict(reversed(obj.items()))
        if isinstance(obj["material"], str):
            obj["material"] = names[obj["material"]]
        out["objects"].append(obj)
    return out


def test_copies_are_found_through_renaming_and_reordering():
    ada = rendered(COURSE / "ada.json")
    assert canonical(disguised(ada)) == canonical(ada)
    other = rendered(COURSE / "bjørn" / "scene.json")
    hints = find({"ada": ada, "zoe": disguised(ada), "bjørn": other}, {}, examples={})
    assert set(hints) == {"ada", "zoe"}
    assert hints["zoe"][0].startswith("the same scene as ada")


def test_near_copies_and_example_scenes():
    ada = rendered(COURSE / "ada.json")
    nudged = json.loads(json.dumps(ada))
    nudged["objects"][0]["center"][0] += 0.02
    assert canonical(nudged) != canonical(ada) and near_key(nudged) == near_key(ada)
    moved = json.loads(json.dumps(ada))
    moved["objects"][0]["center"][0] += 0.5
    hints = find({"ada": ada, "nia": nudged, "max": moved}, {}, examples={})
    assert hints["nia"] == [h for h in hints["nia"] if h.startswith("a near copy of ada")] and hints["nia"]
    assert "max" not in hints
    examples = example_scenes()
    cornell = examples["example cornell"]
    assert find({"kim": disguised(cornell)}, {}, examples)["kim"][0].startswith(
        "the same scene as example cornell")


def test_renders_that_match_too_closely():
    rng = np.random.default_rng(3)
    base = rng.uniform(0.2, 0.8, (16, 16, 3))
    hints = find({}, {"a": base, "b": base.copy(), "c": base + rng.normal(0, 0.05, base.shape)},
                 examples={})
    assert set(hints) == {"a", "b"} and "render matches b's" in hints["a"][0]


def test_a_batch_lists_copies_in_a_column_and_a_section(tmp_path):
    sub = tmp_path / "in"
    sub.mkdir()
    shutil.copy(COURSE / "ada.json", sub / "ada.json")
    shutil.copy(COURSE / "jo.json", sub / "jo.json")
    (sub / "zoe.json").write_text(json.dumps(disguised(json.loads((COURSE / "ada.json").read_text()))))
    out = tmp_path / "out"
    paintfarm("batch", str(sub), "-o", str(out), "--spp", "4", "--size", "24x24", "--workers", "2",
              "--quiet")
    rows = {r["student"]: r for r in read_csv(out / "report.csv")}
    assert rows["zoe"]["integrity"].startswith("the same scene as ada")
    assert rows["ada"]["integrity"].startswith("the same scene as zoe")
    assert rows["jo"]["integrity"] == ""
    page = (out / "index.html").read_text()
    assert "<h2>Integrity</h2>" in page and "never a verdict" in page
