import numpy as np

from tracer import read_image, to_display, write_image


def test_exr_round_trip_is_exact(tmp_path):
    img = np.random.default_rng(0).random((7, 9, 3)) * 100
    write_image(tmp_path / "a.exr", img)
    back = read_image(tmp_path / "a.exr")
    assert back.shape == (7, 9, 3)
    assert np.array_equal(back, img.astype(np.float32))


def test_png_is_srgb_with_exposure(tmp_path):
    img = np.full((2, 3, 3), 0.5)
    write_image(tmp_path / "a.png", img)
    back = read_image(tmp_path / "a.png")
    assert np.allclose(back * 255, 188, atol=0.6)  # sRGB(0.5) = 0.7354
    assert to_display(img, exposure=1.0).max() == 255
    assert to_display(np.array([[[np.nan, -1.0, 1e9]]])).tolist() == [[[0, 0, 255]]]
