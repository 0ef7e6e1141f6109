"""Bias told from noise (service/course/bias.py): six deliberately wrong renderers fail, correct
renders at 4, 16 and 256 spp pass, on two scenes; the test's pieces on images with known answers.

The images come from tests/service/bias_pt.py (a small numpy path tracer whose bugs are flags),
rendered by tests/data/make_bias_fixtures.py into tests/data/bias/<scene>.npz; one test renders a
fixture image again and asks for the same bits, so the fixtures are what the script makes.
"""
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from service.config import BIAS_FALSE_ALARM
from service.course.bias import benjamini_hochberg, bias_test
from tests.service import bias_pt

DATA = Path(__file__).resolve().parents[1] / "data" / "bias"
SCENES = ("two_lights", "corner")


def fixture(scene: str) -> dict:
    return dict(np.load(DATA / f"{scene}.npz"))


def judge(d: dict, image: np.ndarray, variance=None):
    # The reference's variance rests on REFERENCE_SPP samples in each of a block's 64 pixels.
    return bias_test(image, d["reference"], d["reference_variance"], variance,
                     reference_dof=64 * (int(d["reference_spp"]) - 1))


@pytest.mark.parametrize("scene", SCENES)
def test_six_wrong_renderers_fail_and_correct_renders_pass(scene):
    d = fixture(scene)
    for spp in (4, 16, 256):
        result = judge(d, d[f"correct_{spp}"])
        assert result.unbiased, f"{scene}: the correct {spp} spp render was judged biased: " \
                                f"{result.summary()}"
    for bug in bias_pt.BUGS:
        result = judge(d, d[bug])
        assert not result.unbiased, f"{scene}: the {bug} render passed: {result.summary()}"
        assert result.biased_blocks >= 1 and result.min_p <= BIAS_FALSE_ALARM
        assert result.bias_map.shape == (32, 32, 3) and result.bias_map.dtype == np.uint8


@pytest.mark.parametrize("scene", SCENES)
def test_correct_renders_pass_with_their_own_variance_too(scene):
    d = fixture(scene)
    for spp in (16, 256):
        assert judge(d, d[f"correct_{spp}"], d[f"correct_{spp}_variance"]).unbiased


def test_the_bias_of_each_bug_points_the_right_way():
    """Missing cosine, double gamma and double counting without MIS brighten; a lost light and
    roulette survivors not reweighted darken."""
    d = fixture("two_lights")
    for bug, sign in (("missing_cosine", 1), ("double_gamma", 1), ("no_mis", 1),
                      ("lost_light", -1), ("biased_rr", -1)):
        result = judge(d, d[bug])
        assert np.sign(result.bias_relative) == sign, (bug, result.bias_relative)


def test_the_fixtures_are_what_the_script_renders():
    from tests.data.make_bias_fixtures import CORRECT_SEED, SIZE
    d = fixture("two_lights")
    for spp in (4, 16):
        mean, var = bias_pt.render("two_lights", SIZE, SIZE, spp, CORRECT_SEED + spp)
        assert np.array_equal(mean.astype(np.float32), d[f"correct_{spp}"])
        assert np.array_equal(var.astype(np.float32), d[f"correct_{spp}_variance"])


def test_correct_renders_at_many_seeds_are_not_false_alarms():
    """At a 0.1% false-alarm level, ten independent correct 4 spp renders all pass (the
    probability that any fails is about 1%; the seeds are fixed, so the test cannot flake)."""
    d = fixture("corner")
    for seed in range(100, 110):
        mean, _ = bias_pt.render("corner", 32, 32, 4, seed)
        assert judge(d, mean).unbiased, seed


def test_a_biased_block_is_found_and_mapped():
    """A flat reference with known noise; the student's image is noise plus +30% in one block
    and -30% in another: exactly those two blocks are rejected, red and blue on the map."""
    rng = np.random.default_rng(5)
    ref = np.full((32, 32, 3), 0.5)
    ref_var = np.full_like(ref, 1e-6)
    sigma = 0.05
    image = ref + rng.normal(0, sigma, ref.shape)
    image[8:16, 16:24] *= 1.3
    image[24:32, 0:8] *= 0.7
    r = bias_test(image, ref + rng.normal(0, 1e-3, ref.shape), ref_var)
    assert not r.unbiased and r.biased_blocks == 2
    expected = np.zeros((4, 4), np.int8)
    expected[1, 2], expected[3, 0] = 1, -1
    assert np.array_equal(r.block_sign, expected)
    red = r.bias_map[8:16, 16:24].reshape(-1, 3).mean(axis=0)
    blue = r.bias_map[24:32, 0:8].reshape(-1, 3).mean(axis=0)
    grey = r.bias_map[0:8, 0:8].reshape(-1, 3).mean(axis=0)
    assert red[0] > red[2] + 50 and blue[2] > blue[0] + 50 and abs(grey[0] - grey[2]) < 1
    assert "2 of 16 blocks" in r.summary() and "Benjamini-Hochberg" in r.summary()
    # The same noise without the two offsets: consistent.
    clean = ref + rng.normal(0, sigma, ref.shape)
    assert bias_test(clean, ref, ref_var).unbiased


def test_identical_images_and_black_blocks_are_consistent():
    ref = np.zeros((16, 16, 3))
    ref[:8] = 1.0
    r = bias_test(ref, ref, np.zeros_like(ref))
    assert r.unbiased and r.min_p == 1.0
    shifted = ref.copy()
    shifted[8:] = 0.1       # an exact difference where neither image has noise: biased
    assert not bias_test(shifted, ref, np.zeros_like(ref)).unbiased


def test_benjamini_hochberg_agrees_with_scipy():
    p = np.random.default_rng(1).uniform(size=200) ** 3
    assert np.allclose(benjamini_hochberg(p), stats.false_discovery_control(p, method="bh"))


def test_images_of_other_shapes_are_refused():
    with pytest.raises(ValueError, match="shape"):
        bias_test(np.zeros((8, 8, 3)), np.zeros((8, 9, 3)), np.zeros((8, 9, 3)))
