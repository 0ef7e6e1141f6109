"""A batch row's errors name the field, as /jobs does: NaN and Infinity included."""
from service.config import Settings
from service.course.batches import BatchOptions, prepare
from service.course.submissions import Submission


def prepared(tmp_path, text: str):
    folder = tmp_path / "s"
    folder.mkdir(exist_ok=True)
    (folder / "scene.json").write_text(text, encoding="utf-8")
    return prepare(Submission("s", folder=folder, scene_file=folder / "scene.json"),
                   BatchOptions(), Settings.from_env(data_dir=tmp_path / "d", prewarm=False))


def test_a_nan_in_a_scene_names_its_field(tmp_path):
    p = prepared(tmp_path, '{"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],'
                           ' "material": {"type": "diffuse"}}, {"type": "plane", "point": [0, 0, 0],'
                           ' "normal": [0, 0, 1], "material": {"type": "diffuse"}},'
                           ' {"type": "sphere", "center": [0, 0, 0], "radius": NaN,'
                           ' "material": {"type": "diffuse"}}]}')
    assert p.errors == ["scene.objects[2].radius: must be a finite number (NaN and Infinity are "
                        "not allowed)"]
    p = prepared(tmp_path, '{"camera": {"fov": Infinity}}')
    assert p.errors == ["scene.camera.fov: must be a finite number (NaN and Infinity are not "
                        "allowed)"]
    p = prepared(tmp_path, '{"render": {"spp": -Infinity}}')
    assert len(p.errors) == 1 and p.errors[0].startswith("scene.render.spp: ")
