"""Texture coordinates (Mitsuba 3's conventions), the checkerboard and image lookups, and the
reading of image files (sRGB decoding, limits, the scene folder's rules)."""
import math

import numpy as np
import OpenImageIO as oiio
import pytest

from tracer import SceneError, compile_scene, parse_scene
from tracer.kernels import textures as T
from tracer.kernels.textures import plane_uv, sphere_uv, texture_value, triangle_uv
from tracer.textures import srgb_to_linear


def _image_params(w, h, filt=T.FILTER_NEAREST, wrap=T.WRAP_REPEAT, su=1.0, sv=1.0):
    row = np.zeros((1, T.N_TEX_PARAMS))
    row[0, T.T_KIND] = T.TEX_IMAGE
    row[0, T.T_SCALE_U], row[0, T.T_SCALE_V] = su, sv
    row[0, T.T_WIDTH], row[0, T.T_HEIGHT] = w, h
    row[0, T.T_FILTER], row[0, T.T_WRAP] = filt, wrap
    return row


def _lookup(params, texels, u, v):
    return np.array(texture_value(params, texels, 0, float(u), float(v), True, True))


def test_sphere_uv_is_mitsubas():
    c = (1.0, 2.0, 3.0)
    r = 2.0
    for d, uv in [((1, 0, 0), (0.0, 0.5)), ((0, 1, 0), (0.25, 0.5)), ((0, -1, 0), (0.75, 0.5)),
                  ((0, 0, 1), (None, 0.0)), ((0, 0, -1), (None, 1.0))]:
        p = tuple(ci + r * di for ci, di in zip(c, d))
        u, v = sphere_uv(*c, r, p)
        assert 0.0 <= u < 1.0
        if uv[0] is not None:
            assert u == pytest.approx(uv[0], abs=1e-12)
        assert v == pytest.approx(uv[1], abs=1e-12)


def test_plane_uv_frames():
    sc = parse_scene({"materials": {"c": {"type": "diffuse", "albedo": {"texture": "checkerboard"}}},
                      "objects": [
                          {"type": "plane", "point": [0, 1, 0], "normal": [0, 2, 0], "material": "c"},
                          {"type": "plane", "point": [0, 0, 0], "normal": [1, 0, 0], "material": "c"},
                          {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1], "material": "c",
                           "u_axis": [1, 1, 5]}]})
    frames = compile_scene(sc).materials[12]
    # normal +y: t = x, b = n x t = -z; normal +x: t = y (|n.x| > 0.9), b = z.
    np.testing.assert_allclose(frames[0], [0, 1, 0, 1, 0, 0, 0, 0, -1])
    np.testing.assert_allclose(frames[1], [0, 0, 0, 0, 1, 0, 0, 0, 1])
    s = 1 / math.sqrt(2)
    np.testing.assert_allclose(frames[2], [0, 0, 0, s, s, 0, -s, s, 0])
    u, v = plane_uv(frames, 0, (2.0, 1.0, 3.0))
    assert (u, v) == (2.0, -3.0)
    with pytest.raises(SceneError, match=r"objects\[0\].u_axis: must not be parallel"):
        parse_scene({"objects": [{"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
                                  "material": {"type": "diffuse"}, "u_axis": [0, 3, 0]}]})


def test_triangle_uv_barycentric_and_given():
    tris = np.array([[0.0, 0, 0, 2, 0, 0, 0, 3, 0]])
    bary = np.array([[0.0, 0, 1, 0, 0, 1]])
    given = np.array([[0.1, 0.2, 0.9, 0.2, 0.1, 0.8]])
    assert triangle_uv(tris, bary, 0, (2.0, 0.0, 0.0)) == pytest.approx((1.0, 0.0))
    assert triangle_uv(tris, bary, 0, (0.5, 0.75, 0.0)) == pytest.approx((0.25, 0.25))
    assert triangle_uv(tris, given, 0, (0.0, 3.0, 0.0)) == pytest.approx((0.1, 0.8))
    assert triangle_uv(tris, given, 0, (1.0, 0.0, 0.0)) == pytest.approx((0.5, 0.2))


def test_checkerboard_rule_and_scale():
    sc = parse_scene({"materials": {"c": {"type": "diffuse", "albedo": {
        "texture": "checkerboard", "color0": [1, 0, 0], "color1": [0, 0, 1], "scale": [2, 4]}}},
        "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1, "material": "c"}]})
    m = compile_scene(sc).materials
    params, texels = m[10], m[11]
    assert m[9][0] == 0 and compile_scene(sc).features.checkerboard
    # (u', v') = (2u, 4v): color0 where frac(u') > 1/2 and frac(v') > 1/2 agree (Mitsuba 3.9.1:
    # its checkerboard gives color0 at uv (0.25, 0.25) and (0.75, 0.75), color1 at (0.75, 0.25)).
    assert tuple(_lookup(params, texels, 0.1, 0.05)) == (1, 0, 0)   # (0.2, 0.2): agree -> color0
    assert tuple(_lookup(params, texels, 0.3, 0.05)) == (0, 0, 1)   # (0.6, 0.2): differ -> color1
    assert tuple(_lookup(params, texels, 0.3, 0.15)) == (1, 0, 0)   # (0.6, 0.6): agree
    assert tuple(_lookup(params, texels, -0.1, 0.05)) == (0, 0, 1)  # frac(-0.2) = 0.8
    for u in (1e12, -1e30, 1e300, math.inf, math.nan):
        assert np.isfinite(_lookup(params, texels, u, u)).all()


def test_image_lookup_filters_and_wraps():
    # 3 x 2 image, texel value = (x, y, 7): row 0 is the top.
    texels = np.array([(x, y, 7) for y in range(2) for x in range(3)], dtype=np.float32)
    near = _image_params(3, 2)
    assert tuple(_lookup(near, texels, 0.01, 0.01)) == (0, 0, 7)  # (0, 0): the top-left texel
    assert tuple(_lookup(near, texels, 0.99, 0.99)) == (2, 1, 7)
    assert tuple(_lookup(near, texels, 1.01, 0.2)) == (0, 0, 7)   # repeat
    clamp = _image_params(3, 2, wrap=T.WRAP_CLAMP)
    assert tuple(_lookup(clamp, texels, 5.0, -3.0)) == (2, 0, 7)
    mirror = _image_params(3, 2, wrap=T.WRAP_MIRROR)
    assert tuple(_lookup(mirror, texels, 1.1, 0.2)) == (2, 0, 7)  # mirrored: x = 3.3 -> texel 2
    assert tuple(_lookup(mirror, texels, 1.9, 0.2)) == (0, 0, 7)
    bil = _image_params(3, 2, filt=T.FILTER_BILINEAR, wrap=T.WRAP_CLAMP)
    # Texel centres at (i + 1/2) / w: exact there; halfway between two centres: their mean.
    np.testing.assert_allclose(_lookup(bil, texels, 1.5 / 3, 0.5 / 2), (1, 0, 7), atol=1e-12)
    np.testing.assert_allclose(_lookup(bil, texels, 1.0 / 3, 1.0 / 2), (0.5, 0.5, 7), atol=1e-12)
    for params in (near, clamp, mirror, bil, _image_params(3, 2, su=1e8, sv=1e-4)):
        for u in (1e15, -1e30, 1e300, -0.0, math.inf, -math.inf, math.nan):
            value = _lookup(params, texels, u, 0.3)
            assert np.isfinite(value).all() and value[2] == pytest.approx(7)


def test_tiny_and_huge_images():
    one = np.array([[0.25, 0.5, 0.75]], dtype=np.float32)
    for filt in (T.FILTER_NEAREST, T.FILTER_BILINEAR):
        for wrap in (T.WRAP_REPEAT, T.WRAP_CLAMP, T.WRAP_MIRROR):
            for u in (0.0, 0.5, -7.3, 1e9):
                np.testing.assert_allclose(_lookup(_image_params(1, 1, filt, wrap), one, u, u),
                                           one[0], rtol=1e-7)
    w = 1 << 16  # a 65536 x 1 strip: texel x holds x / w
    strip = np.repeat((np.arange(w, dtype=np.float32) / w)[:, None], 3, axis=1)
    near = _image_params(w, 1)
    for x in (0, 1, 12345, w - 1):
        assert _lookup(near, strip, (x + 0.5) / w, 0.5)[0] == pytest.approx(x / w)


def _write(path, pixels, fmt):
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], fmt)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    out.write_image(pixels)
    out.close()


def _material_scene(tex, base_dir):
    return parse_scene({"materials": {"t": {"type": "diffuse", "albedo": tex}},
                        "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1, "material": "t"}]},
                       base_dir=base_dir)


def test_image_files_decode_and_obey_the_rules(tmp_path, monkeypatch):
    grey = np.array([[[0], [128]], [[255], [64]]], dtype=np.uint8)  # 2 x 2, one channel
    _write(tmp_path / "g.png", grey, "uint8")
    rgba = np.zeros((1, 2, 4), dtype=np.uint16)
    rgba[0, 1] = (65535, 0, 32768, 1234)
    _write(tmp_path / "c.tif", rgba, "uint16")
    _write(tmp_path / "hot.exr", np.full((1, 1, 3), 1.5, dtype=np.float32), "float")
    _write(tmp_path / "ok.exr", np.full((1, 1, 3), 0.25, dtype=np.float32), "float")
    sc = _material_scene({"texture": "image", "file": "g.png"}, tmp_path)
    px = sc.materials["t"].albedo.texels()
    assert px.shape == (2, 2, 3) and px.dtype == np.float32
    np.testing.assert_allclose(px[0, 1], srgb_to_linear(np.array([128 / 255] * 3)), rtol=1e-6)
    raw = _material_scene({"texture": "image", "file": "g.png", "raw": True}, tmp_path)
    np.testing.assert_allclose(raw.materials["t"].albedo.texels()[0, 1], [128 / 255] * 3, rtol=1e-6)
    c = _material_scene({"texture": "image", "file": "c.tif"}, tmp_path).materials["t"].albedo.texels()
    np.testing.assert_allclose(c[0, 1], srgb_to_linear(np.array([1.0, 0.0, 32768 / 65535])), rtol=1e-5)
    ok = _material_scene({"texture": "image", "file": "ok.exr"}, tmp_path).materials["t"].albedo.texels()
    np.testing.assert_allclose(ok, 0.25)  # float images are linear
    errors = {
        "hot.exr": "'hot.exr' has values outside [0, 1]",
        "../x.png": "'../x.png' leaves the scene's folder",
        "/etc/x.png": "must be a relative path",
        "none.png": "'none.png' does not exist",
        "g.txt": "must be one of .png",
    }
    for name, message in errors.items():
        with pytest.raises(SceneError) as err:
            _material_scene({"texture": "image", "file": name}, tmp_path)
        assert err.value.errors[0].startswith("materials.t.albedo.file: " + message), err.value.errors
    with pytest.raises(SceneError, match="only allowed in scene files, batch submissions and jobs posted"):
        _material_scene({"texture": "image", "file": "g.png"}, None)
    monkeypatch.setenv("PAINTFARM_MAX_TEXELS", "3")
    with pytest.raises(SceneError, match=r"4 texels, more than the limit of 3 .*PAINTFARM_MAX_TEXELS"):
        _material_scene({"texture": "image", "file": "g.png"}, tmp_path)


def test_compiled_image_table(tmp_path):
    _write(tmp_path / "a.png", np.full((2, 3, 3), 255, dtype=np.uint8), "uint8")
    _write(tmp_path / "b.png", np.full((1, 2, 3), 0, dtype=np.uint8), "uint8")
    sc = parse_scene({"materials": {
        "a": {"type": "diffuse", "albedo": {"texture": "image", "file": "a.png", "wrap": "mirror"}},
        "b": {"type": "conductor", "specular_reflectance": {"texture": "image", "file": "b.png",
                                                            "filter": "nearest", "scale": [2, 3]}}},
        "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1, "material": "a"},
                    {"type": "sphere", "center": [0, 3, -3], "radius": 1, "material": "b"}]},
        base_dir=tmp_path)
    c = compile_scene(sc)
    mat_tex, params, texels = c.materials[9:12]
    assert c.features.images and not c.features.checkerboard
    assert list(mat_tex) == [0, 1] and texels.shape == (8, 3) and texels.dtype == np.float32
    assert list(params[:, T.T_OFFSET]) == [0, 6] and list(params[1, T.T_SCALE_U:T.T_SCALE_V + 1]) == [2, 3]
    assert params[0, T.T_WRAP] == T.WRAP_MIRROR and params[1, T.T_FILTER] == T.FILTER_NEAREST


def test_mesh_uvs_inline_and_obj_vt_flipped(tmp_path):
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 0.25\nf 1/1 2/2 3/3 4/4\n")
    sc = parse_scene({"objects": [{"type": "mesh", "file": "q.obj", "material": {"type": "diffuse"}}]},
                     base_dir=tmp_path)
    mesh = sc.objects[0]
    tris, uvs = mesh.triangles(), mesh.triangle_uvs()
    # Each corner keeps its vertex's vt, v flipped: (x, y) corner -> (vt_u, 1 - vt_v).
    expected = {(0, 0): (0, 1), (1, 0): (1, 1), (1, 1): (1, 0), (0, 1): (0, 0.75)}
    for t, uv in zip(tris.reshape(-1, 3), uvs.reshape(-1, 2)):
        assert tuple(uv) == pytest.approx(expected[(round(t[0]), round(t[1]))])
    inline = parse_scene({"objects": [{"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                       "faces": [[0, 1, 2]], "uvs": [[0.5, 0.5], [1, 0], [0, 1]],
                                       "material": {"type": "diffuse"}}]})
    np.testing.assert_allclose(inline.objects[0].triangle_uvs(), [[[0.5, 0.5], [1, 0], [0, 1]]])
    with pytest.raises(SceneError, match=r"uvs: must give one \[u, v\] per vertex"):
        parse_scene({"objects": [{"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                  "faces": [[0, 1, 2]], "uvs": [[0.5, 0.5]], "material": {"type": "diffuse"}}]})


@pytest.mark.parametrize("names", [("u", "v"), ("s", "t")])
def test_ply_uvs_as_written(tmp_path, names):
    a, b = names
    (tmp_path / "t.ply").write_text(
        f"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        f"property float {a}\nproperty float {b}\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 0 0.125 0.25\n1 0 0 0.375 0.5\n0 1 0 0.625 0.75\n3 0 1 2\n")
    sc = parse_scene({"objects": [{"type": "mesh", "file": "t.ply", "material": {"type": "diffuse"}}]},
                     base_dir=tmp_path)
    np.testing.assert_allclose(sc.objects[0].triangle_uvs(), [[[0.125, 0.25], [0.375, 0.5], [0.625, 0.75]]])
    with pytest.raises(SceneError, match="uvs: a mesh file brings its own texture coordinates"):
        parse_scene({"objects": [{"type": "mesh", "file": "t.ply", "uvs": [[0, 0]] * 3,
                                  "material": {"type": "diffuse"}}]}, base_dir=tmp_path)
