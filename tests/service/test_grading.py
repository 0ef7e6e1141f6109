"""Grading against a reference: relMSE exactly as tracer.relmse, HDR-FLIP from flip-evaluator,
PSNR on the display images, resizing, and references that would break FLIP."""
import math

import flip_evaluator
import numpy as np
import pytest

from service.config import PSNR_IDENTICAL_DB
from service.course.grading import ReferenceImageError, check_reference, grade, load_reference, psnr
from tracer import relmse, to_display, write_image

W, H = 64, 48


def gradient(w=W, h=H) -> np.ndarray:
    """A smooth linear image with a little of everything: dark, mid and bright, three hues."""
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x / w, y / h, 0.2 + 0.6 * (x + y) / (w + h)], axis=-1).astype(np.float32)


def test_identical_images_grade_perfect():
    ref = gradient()
    g = grade(ref.copy(), ref)
    assert g.relmse == 0.0
    assert g.flip == pytest.approx(0.0, abs=1e-7)
    assert g.psnr == PSNR_IDENTICAL_DB
    assert g.note is None
    assert g.flip_map.shape == (H, W, 3) and g.flip_map.dtype == np.uint8


def test_relmse_of_a_known_perturbation_is_analytic():
    # A constant image c + d against a constant reference c: relMSE = d^2 / (c^2 + 0.01).
    c, d = 0.5, 0.1
    ref = np.full((H, W, 3), c, np.float32)
    g = grade(ref + np.float32(d), ref)
    assert g.relmse == pytest.approx(d * d / (c * c + 0.01), rel=1e-5)
    # A 10% brighter gradient: relMSE = mean((0.1 R)^2 / (R^2 + 0.01)), and tracer.relmse's.
    ref = gradient()
    image = ref * np.float32(1.1)
    expected = np.mean((0.1 * ref.astype(np.float64)) ** 2 / (ref.astype(np.float64) ** 2 + 0.01))
    g = grade(image, ref)
    assert g.relmse == pytest.approx(expected, rel=1e-4)
    assert g.relmse == relmse(image, ref)


def test_flip_is_flip_evaluators_hdr_flip_and_grows_with_the_error():
    ref = gradient()
    small, large = grade(ref * np.float32(1.05), ref), grade(ref * np.float32(1.5), ref)
    _, direct, _ = flip_evaluator.evaluate(ref, ref * np.float32(1.05), "HDR")
    assert small.flip == pytest.approx(direct, rel=1e-6)
    assert 0 < small.flip < large.flip < 1


def test_flip_map_shows_where_the_images_differ():
    ref = gradient()
    image = ref.copy()
    image[:, : W // 4] *= 3.0          # the left quarter is wrong, the rest right
    g = grade(image, ref)
    luminance = g.flip_map.astype(float).sum(axis=2)
    assert luminance[:, : W // 8].mean() > 5 * luminance[:, W // 2:].mean()


def test_psnr_is_on_the_display_images():
    a = np.full((8, 8, 3), 100, np.uint8)
    assert psnr(a, a + 5) == pytest.approx(10 * math.log10(255 ** 2 / 25))
    ref = gradient()
    image = ref * np.float32(0.8)
    assert grade(image, ref).psnr == pytest.approx(psnr(to_display(image), to_display(ref)))


def test_an_image_of_another_size_is_resized_and_the_note_says_so():
    c, d = 0.5, 0.1
    ref = np.full((H, W, 3), c, np.float32)
    small = np.full((H // 2, W // 2, 3), c + d, np.float32)
    g = grade(small, ref)
    assert g.note == f"image resized from {W // 2}x{H // 2} to the reference's {W}x{H} to compare"
    assert g.flip_map.shape == (H, W, 3)
    # A constant image stays constant through the filtered resize: the analytic relMSE holds.
    assert g.relmse == pytest.approx(d * d / (c * c + 0.01), rel=1e-4)
    stretched = grade(np.full((H, W // 2, 3), c, np.float32), ref)
    assert "aspect ratios differ" in stretched.note


def test_black_references_do_not_end_the_process():
    # flip-evaluator exits the process when the reference's exposure range is empty (all black).
    black = np.zeros((H, W, 3), np.float32)
    g = grade(gradient(), black)
    assert 0 < g.flip <= 1 and math.isfinite(g.relmse)
    g = grade(black, black)
    assert g.flip == 0 and g.relmse == 0 and g.psnr == PSNR_IDENTICAL_DB
    tiny = np.full((H, W, 3), 1e-9, np.float32)
    assert grade(tiny, tiny).flip == 0


def test_non_finite_images_are_graded_not_crashed_on():
    ref = gradient()
    image = ref.copy()
    image[0, 0] = np.nan
    image[1, 1] = np.inf
    image[2, 2] = -1.0
    g = grade(image, ref)
    assert math.isfinite(g.flip) and math.isfinite(g.relmse) and g.flip > 0
    assert g.note == "2 NaN or infinite pixels counted as black"
    mended = ref.copy()
    mended[0, 0] = mended[1, 1] = mended[2, 2] = 0.0
    assert g.relmse == pytest.approx(relmse(mended, ref), rel=1e-6)


def test_load_reference_reads_exr_as_linear_rgb(tmp_path):
    ref = gradient() * np.float32(4.0)   # HDR: above 1
    write_image(tmp_path / "ref.exr", ref)
    loaded = load_reference(tmp_path / "ref.exr")
    assert loaded.dtype == np.float32 and loaded.shape == (H, W, 3)
    np.testing.assert_array_equal(loaded, ref)


def test_a_png_reference_is_decoded_from_srgb_to_linear(tmp_path):
    ref = gradient() * np.float32(0.9)
    write_image(tmp_path / "ref.png", ref)       # 8-bit sRGB: to_display
    loaded = load_reference(tmp_path / "ref.png")
    # Back to linear within an 8-bit step, and to the very same display image.
    np.testing.assert_allclose(loaded, ref, atol=0.005)
    np.testing.assert_array_equal(to_display(loaded), to_display(ref))


def test_bad_references_are_refused_with_the_rule(tmp_path):
    with pytest.raises(ReferenceImageError, match="^reference: cannot read"):
        load_reference(tmp_path / "missing.exr")
    bad = gradient()
    bad[3, 3, 1] = np.nan
    with pytest.raises(ReferenceImageError, match="^reference: has NaN or infinite pixels"):
        check_reference(bad)
    with pytest.raises(ReferenceImageError, match="^reference: has negative pixels"):
        check_reference(-gradient())
    grey = check_reference(np.full((4, 5), 0.25, np.float32))
    assert grey.shape == (4, 5, 3) and np.all(grey == 0.25)
    rgba = check_reference(np.ones((4, 5, 4), np.float32))
    assert rgba.shape == (4, 5, 3)
