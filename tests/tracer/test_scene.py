"""Scene validation: every bad field is named with its rule; defaults are documented values."""
import json

import pytest

from tracer import SceneError, builtin_scenes, load_scene, parse_scene
from tracer.constants import DEFAULT_MAX_DEPTH

SPHERE = {"type": "sphere", "center": [0, 0, -3], "radius": 1.0, "material": {"type": "diffuse"}}


def _errors(data):
    with pytest.raises(SceneError) as info:
        parse_scene(data)
    return info.value.errors


BAD = [
    ({"objects": [{**SPHERE, "radius": -1}]}, "objects[0].radius: must be > 0"),
    ({"objects": [{**SPHERE, "radius": 0}]}, "objects[0].radius: must be > 0"),
    ({"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 0], "material": "m"}],
      "materials": {"m": {"type": "diffuse"}}}, "objects[0].normal: must be a non-zero"),
    ({"objects": [{**SPHERE, "material": "nope"}]}, "objects[0].material: unknown material 'nope'"),
    ({"objects": [{**SPHERE, "material": {"type": "glass", "ior": 0}}]}, "objects[0].material.ior: must be > 0"),
    ({"objects": [{**SPHERE, "material": {"type": "glass", "ior": -2}}]}, "objects[0].material.ior: must be > 0"),
    ({"objects": [{**SPHERE, "material": {"type": "diffuse", "albedo": [0.5, 1.5, 0]}}]},
     "objects[0].material.albedo: albedo must lie in [0, 1]"),
    ({"objects": [{**SPHERE, "material": {"type": "diffuse", "emission": -1}}]},
     "objects[0].material.emission: emission must be >= 0"),
    ({"objects": [{**SPHERE, "material": {"type": "diffuse", "emission": 1e300}}]},
     "objects[0].material.emission: emission must be <= 1e+100"),
    ({"objects": [{**SPHERE, "material": {"type": "plastic"}}]}, "objects[0].material"),
    ({"objects": [{**SPHERE, "colour": 1}]}, "objects[0].colour: unknown field"),
    ({"objects": [{"type": "cube"}]}, "objects[0]"),
    ({"camera": {"look_at": [0, 0, 0]}}, "camera.look_at: must differ from position"),
    ({"camera": {"up": [0, 0, 3]}}, "camera.up: must not be parallel"),
    ({"camera": {"fov": 0}}, "camera.fov: must be > 0"),
    ({"camera": {"fov": 180}}, "camera.fov: must be < 180"),
    ({"render": {"width": 0}}, "render.width: must be >= 1"),
    ({"render": {"height": -4}}, "render.height: must be >= 1"),
    ({"render": {"spp": 0}}, "render.spp: must be >= 1"),
    ({"render": {"sampler": "stratified"}}, "render.sampler"),
    ({"render": {"russian_roulette": {"stop_probability": 1.0}}},
     "render.russian_roulette.stop_probability: must be < 1"),
    ({"render": {"extra": 1}}, "render.extra: unknown field"),
    ('{"camera": {"fov": NaN}}', "camera.fov: must be a finite number"),
    ('{"camera": {"position": [0, Infinity, 0]}}', "camera.position[1]: must be a finite number"),
]


@pytest.mark.parametrize("data,expected", BAD)
def test_bad_field_is_named_with_its_rule(data, expected):
    errors = _errors(data)
    assert any(e.startswith(expected) for e in errors), errors


def test_every_error_is_reported_at_once():
    errors = _errors({"render": {"width": 0, "spp": 0}, "camera": {"fov": -1}})
    assert len(errors) == 3


def test_defaults_fill_what_a_scene_leaves_out():
    sc = parse_scene({})
    assert sc.camera.position == (0, 0, 0) and sc.camera.look_at == (0, 0, -1)
    assert sc.camera.fov == 90
    r = sc.render
    assert (r.width, r.height, r.spp, r.seed) == (256, 256, 64, 0)
    assert r.max_depth == DEFAULT_MAX_DEPTH
    assert r.russian_roulette.start_depth == 5


def test_builtin_scenes_load():
    assert {"smallpaint.json", "smallpaint_lecture.json"} <= set(builtin_scenes())
    room = load_scene()
    assert room.name == "smallpaint" and len(room.objects) == 10
    lecture = load_scene("smallpaint_lecture.json")
    r = lecture.render
    assert (r.sampler, r.diffuse_sampling, r.integrator) == ("random", "uniform", "path")
    assert (r.russian_roulette.mode, r.russian_roulette.stop_probability) == ("fixed", 0.1)
    assert lecture.materials["glass"].fresnel == "schlick"


def test_bad_file_is_reported(tmp_path):
    p = tmp_path / "s.json"
    p.write_text("{ nope")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene(p)
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "missing.json")
    p.write_text(json.dumps({"objects": [SPHERE]}))
    assert len(load_scene(p).objects) == 1


def test_fixed_roulette_warning_only_where_variance_is_infinite():
    from tests.helpers import furnace, scene
    from tracer import compile_scene
    assert compile_scene(furnace(0.96, russian_roulette={"mode": "fixed"})).warnings
    assert not compile_scene(furnace(0.94, russian_roulette={"mode": "fixed"})).warnings
    assert not compile_scene(furnace(0.96)).warnings  # throughput roulette: finite variance
    # The lecture's room: one mirror sphere of albedo 1 cannot reflect into itself.
    assert not compile_scene(load_scene("smallpaint_lecture.json")).warnings
    mirror = {"type": "mirror"}
    facing = scene([{"type": "plane", "point": [0, 0, -2], "normal": [0, 0, 1], "material": mirror},
                    {"type": "plane", "point": [0, 0, 2], "normal": [0, 0, -1], "material": mirror}],
                   russian_roulette={"mode": "fixed"})
    assert compile_scene(facing).warnings
