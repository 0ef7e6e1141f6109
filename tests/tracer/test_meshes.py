"""The scene format's triangles and meshes: inline, files (trimesh), transforms, limits, and
every bad mesh answered with its field."""
import json
import os
import struct

import numpy as np
import pytest
import trimesh

from tracer import SceneError, compile_scene, load_scene, parse_scene

WHITE = {"type": "diffuse", "albedo": 0.5}
QUAD = {"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
        "faces": [[0, 1, 2, 3]], "material": WHITE}


def with_object(obj, base_dir=None):
    return parse_scene({"objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1,
                                     "material": WHITE}, obj]}, base_dir=base_dir)


def errors(obj, base_dir=None) -> list[str]:
    with pytest.raises(SceneError) as err:
        with_object(obj, base_dir)
    return err.value.errors


def test_quads_split_and_transform_applied_in_order():
    obj = dict(QUAD, transform={"scale": [2, 3, 1], "rotate": [0, 0, 90], "translate": [1, 0, 0]})
    tris = with_object(obj).objects[1].triangles()
    assert tris.shape == (2, 3, 3)
    # scale (1,0,0) -> (2,0,0); rotate 90 about z -> (0,2,0); translate -> (1,2,0)
    np.testing.assert_allclose(tris[0, 1], [1, 2, 0], atol=1e-12)
    # (0,1,0) -> (0,3,0) -> (-3,0,0) -> (-2,0,0)
    np.testing.assert_allclose(tris[1, 2], [-2, 0, 0], atol=1e-12)
    # rotate about X, then Y, then Z: (1,0,0) with rotate [0, 90, 90]: Y takes it to (0,0,-1),
    # Z leaves that alone.
    obj = dict(QUAD, transform={"rotate": [0, 90, 90]})
    np.testing.assert_allclose(with_object(obj).objects[1].triangles()[0, 1], [0, 0, -1], atol=1e-12)


def test_mirroring_scale_keeps_the_winding_outward():
    up = compile_scene(with_object(QUAD)).geometry[6][0].reshape(3, 3)
    flipped = compile_scene(with_object(dict(QUAD, transform={"scale": [-1, 1, 1]}))).geometry[6][0]
    n = lambda t: np.cross(t[1] - t[0], t[2] - t[0])
    assert n(up)[2] > 0 and n(flipped.reshape(3, 3))[2] > 0


def test_degenerate_triangles_are_dropped_with_a_warning():
    obj = {"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]],
           "faces": [[0, 1, 2], [0, 1, 3], [1, 1, 2]], "material": WHITE}
    c = compile_scene(with_object(obj))
    assert len(c.geometry[6]) == 1
    assert "dropped 2 degenerate triangles (zero area or NaN)" in c.warnings


@pytest.mark.parametrize("obj,field", [
    ({"type": "mesh", "faces": [[0, 1, 2]], "material": WHITE}, "objects[1].vertices"),
    ({"type": "mesh", "vertices": [[0, 0, 0]] * 3, "material": WHITE}, "objects[1].faces"),
    (dict(QUAD, faces=[[0, 1, 4]]), "objects[1].faces[0]: index 4 is out of range (4 vertices)"),
    (dict(QUAD, faces=[[0, 1]]), "objects[1].faces[0]: must have 3 or 4"),
    (dict(QUAD, faces=[[0, 1, 2, 3, 0]]), "objects[1].faces[0]: must have 3 or 4"),
    (dict(QUAD, faces=[[0, -1, 2]]), "objects[1].faces[0][1]: must be >= 0"),
    (dict(QUAD, vertices=[[0, 0, 0], [1, 0, 0], [1e300, 1, 0], [0, 1, 0]]), "objects[1].vertices"),
    (dict(QUAD, transform={"scale": 0}), "objects[1].transform.scale: must be non-zero"),
    (dict(QUAD, transform={"shear": 1}), "objects[1].transform.shear: unknown field"),
    (dict(QUAD, file="a.obj"), "objects[1].file: give either file or vertices"),
    ({"type": "triangle", "vertices": [[0, 0, 0], [1, 0, 0]], "material": WHITE},
     "objects[1].vertices[2]"),
    ({"type": "triangle", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "material": "nope"},
     "objects[1].material: unknown material"),
    ({"type": "mesh", "file": "model.obj", "material": WHITE},
     "objects[1].file: mesh files are only allowed in scene files, batch submissions and jobs "
     "posted with their files (multipart); or use inline vertices/faces"),
])
def test_bad_inline_meshes_name_their_field(obj, field):
    assert any(e.startswith(field) for e in errors(obj)), errors(obj)


def test_triangle_limits_name_their_setting(monkeypatch, tmp_path):
    monkeypatch.setenv("PAINTFARM_MAX_TRIANGLES", "3")
    big = dict(QUAD, faces=[[0, 1, 2, 3], [0, 1, 2, 3]])
    assert errors(big) == ["objects[1].faces: 4 triangles exceed the limit of 3 (PAINTFARM_MAX_TRIANGLES)"]
    with pytest.raises(SceneError) as err:
        parse_scene({"objects": [QUAD, QUAD]})
    assert err.value.errors == ["objects: 4 triangles exceed the limit of 3 per scene "
                                "(PAINTFARM_MAX_TRIANGLES)"]
    monkeypatch.delenv("PAINTFARM_MAX_TRIANGLES")
    trimesh.creation.box().export(tmp_path / "box.obj")
    monkeypatch.setenv("PAINTFARM_MAX_FILE_TRIANGLES", "11")
    (e,) = errors({"type": "mesh", "file": "box.obj", "material": WHITE}, tmp_path)
    assert e.startswith("objects[1].file: ") and "12 triangles" in e and "PAINTFARM_MAX_FILE_TRIANGLES" in e
    monkeypatch.setenv("PAINTFARM_MAX_MESH_FILE_BYTES", "10")
    (e,) = errors({"type": "mesh", "file": "box.obj", "material": WHITE}, tmp_path)
    assert e.startswith("objects[1].file: ") and "PAINTFARM_MAX_MESH_FILE_BYTES" in e


def test_bad_mesh_files_name_their_field(tmp_path):
    base = tmp_path / "submission"
    base.mkdir()
    trimesh.creation.box().export(tmp_path / "outside.obj")
    (base / "escape.obj").symlink_to(tmp_path / "outside.obj")
    (base / "notes.txt").write_text("hello")
    (base / "garbage.obj").write_text("this is not a mesh\n")
    (base / "garbage.ply").write_text("this is not a ply either\n")
    (base / "folder.obj").mkdir()
    cases = {
        str(tmp_path / "outside.obj"): "must be a relative path",
        "../outside.obj": "leaves the scene's folder",
        "escape.obj": "leaves the scene's folder",
        "missing.obj": "does not exist",
        "folder.obj": "does not exist (or is not a file)",
        "notes.txt": "must be one of .obj, .ply",
        "garbage.obj": "holds no triangles",
        "garbage.ply": "cannot read 'garbage.ply' as a mesh",
    }
    for name, rule in cases.items():
        (e,) = errors({"type": "mesh", "file": name, "material": WHITE}, base)
        assert e.startswith("objects[1].file: ") and rule in e, (name, e)


def test_obj_with_texture_coordinates_and_mixed_binary_ply(tmp_path):
    mesh = trimesh.creation.box()
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(0).random((len(mesh.vertices), 2)))
    mesh.export(tmp_path / "textured.obj")
    assert "vt " in (tmp_path / "textured.obj").read_text()
    obj = with_object({"type": "mesh", "file": "textured.obj", "material": WHITE}, tmp_path)
    assert obj.objects[1].triangles().shape == (12, 3, 3)
    # A binary PLY with a triangle and a quad (trimesh alone cannot read it).
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], np.float32)
    header = (b"ply\nformat binary_little_endian 1.0\nelement vertex 5\nproperty float x\n"
              b"property float y\nproperty float z\nelement face 2\n"
              b"property list uchar int vertex_indices\nend_header\n")
    body = v.tobytes() + struct.pack("<B3i", 3, 1, 4, 2) + struct.pack("<B4i", 4, 0, 1, 2, 3)
    (tmp_path / "mixed.ply").write_bytes(header + body)
    tris = with_object({"type": "mesh", "file": "mixed.ply", "material": WHITE}, tmp_path).objects[1].triangles()
    assert tris.shape == (3, 3, 3)
    np.testing.assert_array_equal(tris[0], v[[1, 4, 2]])


def test_scene_file_round_trip_keeps_the_file_name(tmp_path):
    """load_scene resolves mesh files in the scene's folder; the dumped record keeps "file" as
    written, and parse_scene(record, base_dir=folder) restores the same triangles."""
    folder = tmp_path / "course" / "alice"
    (folder / "models").mkdir(parents=True)
    trimesh.creation.icosphere(subdivisions=1).export(folder / "models" / "ball.obj")
    scene = {"objects": [{"type": "mesh", "file": "models/ball.obj", "material": WHITE,
                          "transform": {"scale": 0.5, "translate": [0, 0, -3]}}]}
    (folder / "scene.json").write_text(json.dumps(scene))
    loaded = load_scene(folder / "scene.json")
    record = loaded.model_dump(mode="json")
    assert record["objects"][0]["file"] == "models/ball.obj"
    assert len(json.dumps(record)) < 1000
    restored = parse_scene(json.loads(json.dumps(record)), base_dir=folder)
    np.testing.assert_array_equal(restored.objects[0].triangles(), loaded.objects[0].triangles())
    assert restored.objects[0].triangles().shape == (80, 3, 3)
    with pytest.raises(SceneError) as err:
        parse_scene(record)  # as plain JSON posted to /jobs
    assert err.value.errors[0].startswith("objects[0].file: mesh files are only allowed")


def test_compiling_never_reads_the_file(tmp_path):
    trimesh.creation.box().export(tmp_path / "box.obj")
    scene = with_object({"type": "mesh", "file": "box.obj", "material": WHITE}, tmp_path)
    os.remove(tmp_path / "box.obj")
    assert len(compile_scene(scene).geometry[6]) == 12


def test_inline_meshes_gives_a_scene_the_service_accepts(tmp_path):
    from tracer import inline_meshes
    trimesh.creation.box().export(tmp_path / "box.obj")
    scene = with_object({"type": "mesh", "file": "box.obj", "material": WHITE,
                         "transform": {"rotate": [10, 20, 30]}}, tmp_path)
    data = inline_meshes(scene)
    assert "file" not in data["objects"][1] and "transform" not in data["objects"][1]
    again = parse_scene(json.loads(json.dumps(data)))
    np.testing.assert_array_equal(again.objects[1].triangles(), scene.objects[1].triangles())
