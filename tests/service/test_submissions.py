"""Reading a course's submissions: every error class per submission, and hostile zips (zip slip,
symlinks, zip bombs) refused without writing a byte outside the batch's folder."""
import json
import os
from pathlib import Path

import pytest

from service.course.batches import BatchOptions, prepare, submission_seed
from service.config import Settings
from service.course.submissions import BatchInputError, read_submissions
from tests.helpers import zip_bytes
from tests.service.conftest import ROOT, room

COURSE = ROOT / "examples" / "course"


def settings(**kw) -> Settings:
    return Settings(data_dir=Path("/nonexistent"), workers=1, prewarm=False, **kw)


def read(source, tmp_path, **kw):
    subs = read_submissions(source, tmp_path / "batch" / "input", settings(**kw))
    return {s.student: s for s in subs}


def rows(source, tmp_path, options=None, **kw):
    """{student: (errors, notes, scene)} after validation."""
    s = settings(**kw)
    out = {}
    for sub in read_submissions(source, tmp_path / "batch" / "input", s):
        p = prepare(sub, options or BatchOptions(), s)
        out[sub.student] = (p.errors, p.notes, p.scene)
    return out


def files_outside(tmp_path: Path, inside: Path) -> list[Path]:
    return [p for p in tmp_path.rglob("*") if p.is_file() and inside not in p.parents
            and p.suffix != ".zip"]


def test_every_error_class_of_the_example_course_is_one_submission_s_result(tmp_path):
    r = rows(COURSE, tmp_path)
    assert sorted(r) == ["ada", "bjørn", "chen", "dmitri", "eve", "farah", "gus", "hana", "ivan",
                         "jo", "kofi", "lena", "mallory", "nora", "oscar"]
    valid = {k for k, (errors, _, _) in r.items() if not errors}
    # jo's file starts with a UTF-8 BOM; kofi brings a sky map; nora an OBJ with vt and a PNG
    # texture; oscar metals
    assert valid == {"ada", "bjørn", "chen", "jo", "kofi", "lena", "nora", "oscar"}
    assert r["mallory"][0] == ["scene.objects[9].file: '../lena/tetra.obj' leaves the scene's folder"]
    assert r["dmitri"][0] == ["scene: not valid JSON (line 202 column 2: Expecting property name "
                              "enclosed in double quotes)"]
    assert sorted(r["eve"][0]) == ["scene.materials.wall.albedo: albedo must lie in [0, 1]",
                                   "scene.objects[0].radius: must be > 0.0",
                                   "scene.objects[2].colour: unknown field (not part of the scene format)"]
    assert r["farah"][0] == ["submission: 2 scene files (draft.json, final.json); expected exactly one"]
    assert r["gus"][0] == ["scene: the scene file is empty"]
    assert r["hana"][0][0].startswith("scene: not UTF-8 text (byte 0xe9 at offset")
    assert r["ivan"][0] == ["submission: no scene file (expected one .json file in the folder)"]


def test_the_same_errors_as_posting_the_scene_to_jobs(server):
    """"exactly as /jobs reports them": the eve submission posted as a job gets the same lines."""
    scene = json.loads((COURSE / "eve.json").read_text())
    with server.client() as c:
        answer = c.post("/jobs", json={"scene": scene}).json()["errors"]
    assert sorted(answer) == sorted(rows(COURSE, Path(server.data_dir).parent / "r")["eve"][0])


def test_budget_caps_spp_and_size_keep_aspect_and_say_so(tmp_path):
    r = rows(COURSE, tmp_path, BatchOptions(spp=16, size="200x200"))
    errors, notes, scene = r["chen"]
    assert not errors
    assert (scene.render.width, scene.render.height, scene.render.spp) == (200, 150, 16)
    assert notes == ["spp capped from 4096 to 16 (--spp 16)",
                     "size capped from 1024x768 to 200x150 (--size 200x200)"]
    assert rows(COURSE, tmp_path / "b", BatchOptions(spp=64))["ada"][1] == []  # 32 <= 64: no cap


def test_seed_derives_from_the_batch_seed_and_the_student_alone(tmp_path):
    a = rows(COURSE, tmp_path / "a", BatchOptions(seed=7))
    b = rows(COURSE, tmp_path / "b", BatchOptions(seed=7, spp=8))
    c = rows(COURSE, tmp_path / "c", BatchOptions(seed=8))
    assert a["ada"][2].render.seed == b["ada"][2].render.seed == submission_seed(7, "ada")
    assert a["ada"][2].render.seed != a["jo"][2].render.seed
    assert a["ada"][2].render.seed != c["ada"][2].render.seed


def test_limits_name_their_setting(tmp_path):
    r = rows(COURSE, tmp_path, max_pixels=100 * 100, max_spp=1000)
    assert r["chen"][0] == [
        "scene.render: 1024x768 = 786432 pixels exceeds the limit of 10000 (setting PAINTFARM_MAX_PIXELS)",
        "scene.render.spp: 4096 exceeds the limit of 1000 (setting PAINTFARM_MAX_SPP)"]
    assert not r["ada"][0]


def make_zip(path: Path, entries: dict, symlinks=()) -> Path:
    path.write_bytes(zip_bytes(entries, symlinks))
    return path


GOOD = json.dumps(room(8, 8, spp=2))


def test_zip_slip_absolute_names_and_symlinks_are_refused_per_submission(tmp_path):
    z = make_zip(tmp_path / "evil.zip", {
        "alice.json": GOOD,
        "../escaped.json": GOOD,
        "/tmp/absolute.json": GOOD,
        "mallory/../../../slipped.json": GOOD,
        "C:\\windows.json": GOOD,
        "bob/scene.json": GOOD,
    }, symlinks=[("trudy/scene.json", "/etc/passwd"), ("link.json", "../../etc/passwd")])
    subs = read(z, tmp_path)
    assert files_outside(tmp_path, tmp_path / "batch") == []
    assert not (tmp_path / "escaped.json").exists() and not Path("/tmp/absolute.json").exists()
    assert not subs["alice"].errors and not subs["bob"].errors
    assert subs["mallory"].errors == ["mallory/../../../slipped.json: path escapes its folder "
                                      "('..' or an empty component)"]
    assert "symbolic link refused" in subs["trudy"].errors[0]
    assert "symbolic link refused" in subs["link"].errors[0]
    assert any("absolute path refused" in e for e in subs["/tmp/absolute.json"].errors)
    assert any("absolute path refused" in e for e in subs["C:\\windows.json"].errors)
    assert any("path escapes" in e for e in subs["../escaped.json"].errors)
    for name in ("mallory", "trudy", "link", "../escaped.json"):
        assert subs[name].scene_file is None


def test_zip_bomb_entry_is_refused_by_its_ratio_and_the_rest_is_read(tmp_path):
    z = make_zip(tmp_path / "bomb.zip", {"alice.json": GOOD,
                                         "boom/scene.json": GOOD,
                                         "boom/mesh.obj": b"\0" * (64 << 20)})
    assert os.path.getsize(z) < 1 << 20
    subs = read(z, tmp_path)
    assert not subs["alice"].errors
    assert subs["boom"].errors == ["boom/mesh.obj: compressed more than 200:1, refused as a zip bomb "
                                   "(setting PAINTFARM_BATCH_MAX_COMPRESSION_RATIO)"]
    assert not list((tmp_path / "batch").rglob("mesh.obj"))  # never left on disk


def test_batch_wide_caps_stop_the_batch_and_name_their_setting(tmp_path):
    z = make_zip(tmp_path / "many.zip", {f"s{i}.json": GOOD for i in range(30)})
    with pytest.raises(BatchInputError, match="PAINTFARM_BATCH_MAX_ENTRIES"):
        read(z, tmp_path, batch_max_entries=20)
    with pytest.raises(BatchInputError, match="PAINTFARM_BATCH_MAX_TOTAL_BYTES"):
        read(z, tmp_path, batch_max_total_bytes=10 * len(GOOD))
    with pytest.raises(BatchInputError, match="PAINTFARM_BATCH_MAX_SUBMISSIONS"):
        read(z, tmp_path, batch_max_submissions=29)
    big = make_zip(tmp_path / "big.zip", {"a.json": GOOD, "b/scene.json": GOOD, "b/m.obj": os.urandom(5000)})
    subs = read(big, tmp_path, batch_max_file_bytes=4000)
    assert subs["b"].errors == ["b/m.obj: larger than 4000 bytes (setting PAINTFARM_BATCH_MAX_FILE_BYTES)"]
    assert not subs["a"].errors
    (tmp_path / "junk.zip").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(BatchInputError, match="input: "):
        read(tmp_path / "junk.zip", tmp_path)
    with pytest.raises(BatchInputError, match="does not exist"):
        read(tmp_path / "missing", tmp_path)


def test_a_wrapping_folder_macosx_and_dot_files_are_looked_through(tmp_path):
    z = make_zip(tmp_path / "wrapped.zip", {"course/alice.json": GOOD, "course/bob/scene.json": GOOD,
                                            "course/bob/.DS_Store": "x", "__MACOSX/course/._alice.json": "x",
                                            "course/.hidden.json": GOOD, ".git/config": "x"})
    subs = read(z, tmp_path)
    assert sorted(subs) == ["alice", "bob"] and not any(s.errors for s in subs.values())


def test_a_folder_input_never_follows_symlinks(tmp_path):
    src = tmp_path / "src"
    (src / "bob").mkdir(parents=True)
    (src / "alice.json").write_text(GOOD)
    secret = tmp_path / "secret.json"
    secret.write_text(GOOD)
    (src / "bob" / "scene.json").symlink_to(secret)
    (src / "eve.json").symlink_to(secret)
    subs = read(src, tmp_path)
    assert not subs["alice"].errors
    assert "symbolic link refused" in subs["bob"].errors[0]
    assert "symbolic link refused" in subs["eve"].errors[0]


def test_hostile_student_ids_get_rows_not_folders_outside(tmp_path):
    z = make_zip(tmp_path / "ids.zip", {"=cmd|' /C calc'!A0.json": GOOD,
                                        "<script>alert(1)</script>.json": GOOD,
                                        "😀 ünïcødé 学生.json": GOOD, "CON.json": GOOD})
    subs = read(z, tmp_path)
    assert len(subs) == 4 and not any(s.errors for s in subs.values())
    for s in subs.values():
        assert tmp_path / "batch" / "input" in s.scene_file.parents


def test_ids_that_differ_only_in_case_or_normalisation_are_both_refused_by_name(tmp_path):
    """Unpacked on macOS or Windows, 'Ada' and 'ada' (or bjørn in NFC and NFD) would be one
    folder of results.zip: neither is graded, and each row names the other."""
    import unicodedata
    src = tmp_path / "src"
    src.mkdir()
    nfc, nfd = unicodedata.normalize("NFC", "bjørné"), unicodedata.normalize("NFD", "bjørné")
    assert nfc != nfd
    for student in ("Ada", "ada", nfc, nfd, "chen"):
        (src / f"{student}.json").write_text(json.dumps(room()))
    got = rows(src, tmp_path)
    assert set(got) == {"Ada", "ada", nfc, nfd, "chen"}
    for student in ("Ada", "ada"):
        errors, _, scene = got[student]
        assert scene is None and any("'Ada', 'ada'" in e and "case" in e for e in errors), errors
    for student in (nfc, nfd):
        errors, _, scene = got[student]
        assert scene is None and any("normalisation" in e for e in errors), errors
    assert got["chen"][0] == [] and got["chen"][2] is not None
