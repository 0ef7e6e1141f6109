"""The environment (issue 18): Mitsuba's lat-long mapping, the sampling distribution against its
density (chi-square), furnaces under a constant sky, MIS against BSDF sampling alone, a sun
1e5 times the sky, and the file rules.

Renders share two feature sets: a diffuse plane under a sky with NEE (p_d_n_v) and without
(p_d_v, also what BSDF-only sampling compiles to)."""
import math

import numpy as np
import pytest
from scipy import stats

from tests.helpers import render, zscore
from tracer import Film, SceneError, compile_scene, parse_scene, render_tile, write_image
from tracer.environment import cell_tables
from tracer.kernels.environment import direction_uv, env_pdf, env_radiance, env_sample
from tracer.meshes import rotation

GROUND = {"type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
          "material": {"type": "diffuse", "albedo": 0.6}}
#: Looking straight down at the plane with a narrow view: every pixel sees the plane.
DOWN = {"position": [0, 1, 0], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov": 20}


def write_map(folder, texels, name="sky.exr"):
    write_image(folder / name, np.asarray(texels, dtype=np.float32))
    return name


def ground_scene(folder, environment, spp=32, size=8, **render_opts):
    data = {"camera": DOWN, "objects": [GROUND], "environment": environment,
            "render": {"width": size, "height": size, "spp": spp, **render_opts}}
    return parse_scene(data, base_dir=folder)


def tables(texels, rotate=(0, 0, 0)):
    texels = np.asarray(texels, dtype=np.float64)
    row_cdf, row_cos, col_cdf, cell_pdf, _, _ = cell_tables(texels)
    return np.ascontiguousarray(rotation(rotate).reshape(9)), texels, row_cdf, row_cos, col_cdf, cell_pdf


def sun_map(w=64, h=32, sun=1e5, sky=1.0):
    t = np.full((h, w, 3), sky, dtype=np.float64)
    t[h // 4, w // 3] = sun  # one texel, 45 degrees up
    return t


def upper_irradiance(texels, rotate=(0, 0, 0), n=400):
    """(1/pi) * integral over the upper hemisphere of L cos: what a white diffuse plane facing +y
    reflects, by midpoint quadrature in (phi, cos theta) of the bilinear lookup."""
    frame, tex = tables(texels, rotate)[:2]
    total = np.zeros(3)
    for i in range(n):
        cos_t = (i + 0.5) / n
        sin_t = math.sqrt(1.0 - cos_t * cos_t)
        for k in range(2 * n):
            phi = 2.0 * math.pi * (k + 0.5) / (2 * n)
            total += np.array(env_radiance(frame, tex, sin_t * math.cos(phi), cos_t,
                                           sin_t * math.sin(phi))) * cos_t
    return total * (1.0 / n) * (2.0 * math.pi / (2 * n)) / math.pi


def test_mapping_directions_are_mitsubas():
    # -z u = 0, +x u = 0.25, +z u = 0.5, -x u = 0.75, +y the top row (v = 0), -y the bottom.
    for d, uv in [((0, 0, -1), (0.0, 0.5)), ((1, 0, 0), (0.25, 0.5)), ((0, 0, 1), (0.5, 0.5)),
                  ((-1, 0, 0), (0.75, 0.5))]:
        assert np.allclose(direction_uv(*map(float, d)), uv, atol=1e-12), d
    assert direction_uv(0.0, 1.0, 0.0)[1] == 0.0 and direction_uv(0.0, -1.0, 0.0)[1] == 1.0
    # Texel centres: u = (i + 1/2) / W, v = j / (H - 1); values from Mitsuba 3.9.1's envmap
    # (the texel (i, j) holding (i, j, 1/2)) at (u, v) = (0.3, 0.25), (0.01, 0.5), (0.125, 0.999).
    w, h = 8, 4
    t = np.zeros((h, w, 3))
    t[..., 0] = np.arange(w)[None, :]
    t[..., 1] = np.arange(h)[:, None]
    t[..., 2] = 0.5
    frame, tex = tables(t)[:2]

    def at(u, v):
        phi, theta = 2 * math.pi * u, math.pi * v
        return env_radiance(frame, tex, math.sin(phi) * math.sin(theta), math.cos(theta),
                            -math.cos(phi) * math.sin(theta))

    assert np.allclose(at(0.3, 0.25), (1.9, 0.75, 0.5))
    assert np.allclose(at(0.01, 0.5), (2.94, 1.5, 0.5))  # wraps between the last column and the first
    assert np.allclose(at(0.125, 0.999), (0.5, 2.997, 0.5))


def test_rotation_turns_the_map():
    t = np.zeros((3, 4, 3))
    t[:, :2] = 1.0  # columns centred at u = 1/8 and 3/8: 1 at +x (u = 1/4)
    frame, tex = tables(t, rotate=(0, 90, 0))[:2]
    # Rotated 90 degrees about +y, the map's +x lies along world -z, its -x along world +z.
    assert env_radiance(frame, tex, 0.0, 0.0, -1.0)[0] == pytest.approx(1.0)
    assert env_radiance(frame, tex, 0.0, 0.0, 1.0)[0] == pytest.approx(0.0)


@pytest.mark.parametrize("shape", [(6, 8), (1, 1), (1, 5), (2, 3)])
def test_sampling_density_matches_its_pdf_chi_square(shape):
    rng = np.random.default_rng(5)
    h, w = shape
    texels = rng.random((h, w, 3)) ** 3 + 0.01
    texels[0, 0] = 20.0
    frame, tex, row_cdf, row_cos, col_cdf, cell_pdf = tables(texels, rotate=(10, 20, 30))
    n = 60_000
    u = rng.random((n, 2))
    nb_phi, nb_cos = 12, 8
    dirs, pdfs, again = np.empty((n, 3)), np.empty(n), np.empty(n)
    for k in range(n):  # the kernels' own functions, one sample at a time as a path takes them
        d, pdfs[k] = env_sample(frame, row_cdf, row_cos, col_cdf, cell_pdf, u[k, 0], u[k, 1])
        dirs[k] = d
        again[k] = env_pdf(frame, tex, col_cdf, cell_pdf, d[0], d[1], d[2])
    np.testing.assert_allclose(again, pdfs, rtol=1e-9)
    x, y, z = (dirs @ rotation((10, 20, 30))).T  # R^T d: into the map's frame
    phi = np.arctan2(x, -z) % (2 * math.pi)
    counts = np.zeros((nb_cos, nb_phi))
    np.add.at(counts, (np.minimum(((1 - y) / 2 * nb_cos).astype(int), nb_cos - 1),
                       np.minimum((phi / (2 * math.pi) * nb_phi).astype(int), nb_phi - 1)), 1)
    # Expected: the density integrated exactly over each bin. In the map's frame it is constant
    # on each cell, a rectangle in (phi, cos theta) (solid angle = dphi dcos): sum the overlaps.
    def overlap(a0, a1, b0, b1):
        return max(0.0, min(a1, b1) - max(a0, b0))

    expected = np.zeros_like(counts)
    nr = cell_pdf.shape[0]
    for r in range(nr):
        for c in range(w):
            p0 = 2 * math.pi * (c + 0.5) / w
            p1 = 2 * math.pi * (c + 1.5) / w
            parts = [(p0, min(p1, 2 * math.pi))] + ([(0.0, p1 - 2 * math.pi)] if p1 > 2 * math.pi else [])
            for i in range(nb_cos):
                dc = overlap(row_cos[r + 1], row_cos[r], 1 - 2 * (i + 1) / nb_cos, 1 - 2 * i / nb_cos)
                for j in range(nb_phi):
                    dp = sum(overlap(q0, q1, 2 * math.pi * j / nb_phi, 2 * math.pi * (j + 1) / nb_phi)
                             for q0, q1 in parts)
                    expected[i, j] += cell_pdf[r, c] * dc * dp
    assert expected.sum() == pytest.approx(1.0, rel=1e-9)
    expected *= n / expected.sum()
    keep = expected > 5
    chi2 = (((counts - expected) ** 2) / expected)[keep].sum()
    p = stats.chi2.sf(chi2, keep.sum() - 1)
    assert p > 1e-3, (chi2, keep.sum())


def test_the_pdf_is_positive_wherever_the_lookup_is():
    rng = np.random.default_rng(2)
    t = np.zeros((8, 16, 3))
    t[3, 7] = 1.0  # one bright texel: its bilinear footprint must be sampleable
    frame, tex, _, _, col_cdf, cell_pdf = tables(t)
    for d in rng.normal(size=(20000, 3)):
        d = d / np.linalg.norm(d)
        if max(env_radiance(frame, tex, *d)) > 0.0:
            assert env_pdf(frame, tex, col_cdf, cell_pdf, *d) > 0.0


@pytest.mark.parametrize("integrator", ["nee", "path"])
def test_furnace_plane_under_a_constant_sky(tmp_path, integrator):
    # A diffuse plane sees the upper hemisphere of a constant sky L: it reflects albedo * L.
    sc = ground_scene(tmp_path, {"radiance": [1.0, 2.0, 0.5]}, spp=64, integrator=integrator,
                      sampler="random")
    film = render(sc)
    img = film.image()
    expected = 0.6 * np.array([1.0, 2.0, 0.5])
    for c in range(3):
        mean = img[..., c].mean()
        se = math.sqrt(film.variance_of_mean(True)[..., c].mean() / img[..., c].size)
        assert abs(mean - expected[c]) < 5 * se + 1e-12, (c, mean, expected[c], se)


def test_constant_sky_with_nee_is_exact_for_a_plane(tmp_path):
    # NEE + MIS under a constant sky: a light sample below the horizon is rejected, one above
    # carries a weight; the estimate is unbiased, each pixel within noise of albedo * L.
    sc = ground_scene(tmp_path, {"radiance": 1.0}, spp=256)
    film = render(sc)
    assert abs(zscore(film, 0.6, independent=False)) < 5.0


def test_mis_equals_bsdf_only_in_the_mean_and_beats_it(tmp_path):
    name = write_map(tmp_path, sun_map(sun=1e3))
    sc = ground_scene(tmp_path, {"file": name, "rotate": [0, 30, 0]}, spp=64, sampler="random")
    mis = render(sc)
    bsdf_sc = ground_scene(tmp_path, {"file": name, "rotate": [0, 30, 0]}, spp=64, sampler="random",
                           seed=7)
    compiled = compile_scene(bsdf_sc, sample_environment=False)
    assert not compiled.features.nee and compiled.features.environment
    bsdf = Film(compiled.width, compiled.height)
    bsdf.store(render_tile(compiled, 0, 0, compiled.width, compiled.height, 0, compiled.spp))
    m1, m2 = mis.image().mean(), bsdf.image().mean()
    v1 = mis.variance_of_mean(True).mean() / mis.image()[..., 0].size
    v2 = bsdf.variance_of_mean(True).mean() / bsdf.image()[..., 0].size
    assert abs(m1 - m2) / math.sqrt(v1 + v2) < 5.0, (m1, m2)
    assert v1 < v2 / 10.0, (v1, v2)  # a small sun: sampling it pays an order of magnitude
    exact = 0.6 * upper_irradiance(sun_map(sun=1e3), rotate=(0, 30, 0), n=200).mean()
    assert abs(m1 - exact) / math.sqrt(v1) < 5.0, (m1, exact)


def test_a_sun_1e5_times_the_sky_stays_honest(tmp_path):
    """MIS bounds each sample: a light sample carries at most f cos L / p_light <= (albedo/pi)
    x 4 x integral(L) / P(env) (the lookup in a cell is at most 4x its corners' mean, which the
    density follows); a BSDF sample that hits the sun carries a weight p_bsdf^2 / (p_bsdf^2 +
    p_light^2). So the per-pixel spread stays near the mean, and the mean stays exact."""
    texels = sun_map(sun=1e5)
    name = write_map(tmp_path, texels)
    sc = ground_scene(tmp_path, {"file": name}, spp=64, sampler="random")
    film = render(sc)
    exact = 0.6 * upper_irradiance(texels, n=200)
    img = film.image()
    var = film.variance_of_mean(True)
    for c in range(3):
        se = math.sqrt(var[..., c].mean() / img[..., c].size)
        assert abs(img[..., c].mean() - exact[c]) < 5 * se, (c, img[..., c].mean(), exact[c], se)
    # No fireflies: each pixel's relative standard error of its 64-sample mean stays small
    # (BSDF sampling alone would see the sun in ~1 sample of 4000 per pixel: 1.6e4 rel. variance).
    rel = np.sqrt(var[..., 1]) / img[..., 1]
    assert rel.max() < 0.25, rel.max()


def test_black_map_renders_black(tmp_path):
    name = write_map(tmp_path, np.zeros((4, 8, 3)))
    sc = ground_scene(tmp_path, {"file": name}, spp=4)
    compiled = compile_scene(sc)
    assert compiled.features.environment and not compiled.features.nee
    img = render(sc).image()
    assert np.array_equal(img, np.zeros_like(img))


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 1)])
def test_tiny_maps(tmp_path, shape):
    rng = np.random.default_rng(3)
    texels = rng.random((*shape, 3)) + 0.1
    name = write_map(tmp_path, texels)
    sc = ground_scene(tmp_path, {"file": name}, spp=64, sampler="random")
    film = render(sc)
    exact = 0.6 * upper_irradiance(texels.astype(np.float32), n=100)
    img = film.image()
    for c in range(3):
        se = math.sqrt(film.variance_of_mean(True)[..., c].mean() / img[..., c].size)
        assert abs(img[..., c].mean() - exact[c]) < 5 * se + 1e-9, (shape, c)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -1.0])
def test_bad_texels_are_an_error_naming_the_file(tmp_path, bad):
    t = np.ones((4, 8, 3))
    t[2, 5, 1] = bad
    name = write_map(tmp_path, t, "bad.exr")
    with pytest.raises(SceneError) as err:
        ground_scene(tmp_path, {"file": name})
    assert err.value.errors[0].startswith("environment.file: 'bad.exr' has 1 texels that are NaN")
    assert "row 2, column 5" in err.value.errors[0]


def test_file_rules_are_the_mesh_files(tmp_path, monkeypatch):
    write_map(tmp_path, np.ones((2, 4, 3)))
    cases = {
        "../sky.exr": "environment.file: '../sky.exr' leaves the scene's folder",
        "/etc/sky.exr": "environment.file: must be a relative path",
        "none.exr": "environment.file: 'none.exr' does not exist",
        "sky.txt": "environment.file: must be one of .exr, .hdr",
    }
    for name, start in cases.items():
        with pytest.raises(SceneError) as err:
            ground_scene(tmp_path, {"file": name})
        assert err.value.errors[0].startswith(start), err.value.errors
    # Posted JSON (no folder) may name the built-in maps only.
    assert parse_scene({"environment": {"file": "sky.exr"}}).environment.texels().shape == (32, 64, 3)
    with pytest.raises(SceneError) as err:
        parse_scene({"environment": {"file": "../environment.py"}})
    assert err.value.errors[0] == "environment.file: '../environment.py' leaves the scene's folder"
    monkeypatch.setenv("PAINTFARM_MAX_ENV_TEXELS", "7")
    with pytest.raises(SceneError) as err:
        ground_scene(tmp_path, {"file": "sky.exr"})
    assert err.value.errors[0] == ("environment.file: 'sky.exr' has 4x2 = 8 texels, more than the "
                                   "limit of 7 (PAINTFARM_MAX_ENV_TEXELS)")
    for env, msg in [({}, "environment.radiance: give either radiance"),
                     ({"radiance": 1, "file": "sky.exr"}, "environment.radiance: give either"),
                     ({"radiance": -1}, "environment.radiance: emission must be >= 0"),
                     ({"radiance": 1, "scale": 2}, "environment.scale: applies to a map"),
                     ({"radiance": 1, "sun": 2}, "environment.sun: unknown field")]:
        with pytest.raises(SceneError) as err:
            parse_scene({"environment": env})
        assert err.value.errors[0].startswith(msg), err.value.errors


def test_eight_bit_maps_are_srgb_decoded(tmp_path):
    import OpenImageIO as oiio
    pixels = np.full((2, 4, 3), 128, dtype=np.uint8)
    out = oiio.ImageOutput.create(str(tmp_path / "sky.png"))
    out.open(str(tmp_path / "sky.png"), oiio.ImageSpec(4, 2, 3, "uint8"))
    out.write_image(pixels)
    out.close()
    sc = ground_scene(tmp_path, {"file": "sky.png", "scale": 2.0})
    assert sc.environment.texels() == pytest.approx(2.0 * ((128 / 255 + 0.055) / 1.055) ** 2.4)


def test_environment_power_takes_part_in_the_light_choice(tmp_path):
    lamp = {"type": "sphere", "center": [0, 3, 0], "radius": 0.5,
            "material": {"type": "diffuse", "albedo": 0, "emission": 4.0}}
    data = {"camera": DOWN, "objects": [GROUND, lamp], "environment": {"radiance": 1.0}}
    compiled = compile_scene(parse_scene(data))
    prob = compiled.geometry[10]
    # Sphere: 4 pi r^2 x 4; sky: r_scene^2 x 4 pi x 1, r_scene half the diagonal of the box
    # around the camera (0, 1, 0) and the sphere (planes are unbounded: left out).
    r = 0.5 * np.linalg.norm(np.array([0.5, 3.5, 0.5]) - np.array([-0.5, 1.0, -0.5]))
    p_sphere, p_sky = 4 * math.pi * 0.25 * 4.0, r * r * 4 * math.pi
    assert prob == pytest.approx([p_sphere / (p_sphere + p_sky), p_sky / (p_sphere + p_sky)])


def test_the_builtin_sky_scene_uses_both_features():
    from tracer import load_scene
    compiled = compile_scene(load_scene("sky_dof.json"))
    f = compiled.features
    assert f.environment and f.thin_lens and f.nee and f.glass and f.mirror
    assert list(compiled.geometry[10]) == [1.0]  # the sky is its only light


@pytest.mark.slow
def test_env_dof_matches_mitsuba():
    """../shared/scenes/textures_env_dof.json without its textures (tests/data/env_dof: a sky
    with a sun, rotated; a mirror ball; an OBJ board; a thin lens) against Mitsuba 3.9.1 at
    64x48: the image mean within 1% in every channel, no 4x4 block off beyond noise."""
    from pathlib import Path

    from tests.tracer.test_triangle_lights import BLOCK_Z
    from tracer import load_scene
    from tracer.scene import Sampler
    data = Path(__file__).resolve().parents[1] / "data" / "env_dof"
    ref = np.load(data / "env_dof_64.npy").astype(np.float64)
    ref_var = np.load(data / "env_dof_64.var.npy").astype(np.float64)
    sc = load_scene(data / "env_dof.json")
    sc = sc.model_copy(update={"render": sc.render.model_copy(update={"sampler": Sampler.random})})
    film = render(sc)
    img, var = film.image(), film.variance_of_mean(True)
    ratio = img.mean(axis=(0, 1)) / ref.mean(axis=(0, 1))
    assert np.all(np.abs(ratio - 1.0) < 0.01), ratio
    for by in range(4):
        for bx in range(4):
            block = (slice(12 * by, 12 * by + 12), slice(16 * bx, 16 * bx + 16))
            n = 12 * 16
            for c in range(3):
                z = (img[block][..., c].mean() - ref[block][..., c].mean()) / np.sqrt(
                    (var[block][..., c].sum() + ref_var[block][..., c].sum()) / n ** 2)
                assert abs(z) < BLOCK_Z, (by, bx, c, z)


def test_a_scene_round_trips_through_its_json(tmp_path):
    # A job's record is the scene's model_dump: unset fields come back as null.
    write_map(tmp_path, np.ones((2, 4, 3)))
    for env in ({"radiance": [1, 2, 3]}, {"file": "sky.exr", "rotate": [0, 30, 0]}):
        sc = ground_scene(tmp_path, env)
        again = parse_scene(sc.model_dump(mode="json"), base_dir=tmp_path)
        assert again.model_dump() == sc.model_dump()
        assert np.array_equal(again.environment.texels(), sc.environment.texels())
    cam = parse_scene({"camera": {"aperture_radius": 0.1}}).camera
    assert parse_scene({"camera": cam.model_dump(mode="json")}).camera.focus == 1.0
