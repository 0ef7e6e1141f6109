"""The denoised preview: OIDN on the current image, a PNG of its own, less noisy than the raw PNG."""
import numpy as np
import pytest

from tests.service.conftest import room, wait_job
from tracer import read_image

pytest.importorskip("pyoidn", reason="the optional denoiser (paintfarm[denoise], in the test extra)")


def png_pixels(content: bytes, tmp_path, name: str) -> np.ndarray:
    p = tmp_path / f"{name}.png"
    p.write_bytes(content)
    return read_image(p)[..., :3].astype(np.float64)


def test_denoised_preview_is_closer_to_the_converged_image(server, tmp_path):
    with server.client() as c:
        noisy = c.post("/jobs", json={"scene": room(64, 48, spp=4)}).json()
        clean = c.post("/jobs", json={"scene": room(64, 48, spp=1024, seed=1)}).json()
        wait_job(c, noisy["id"])
        wait_job(c, clean["id"])
        assert noisy["links"]["image_denoised_png"] == f"/jobs/{noisy['id']}/denoised.png"
        raw = c.get(f"/jobs/{noisy['id']}/image.png")
        den = c.get(f"/jobs/{noisy['id']}/denoised.png")
        assert den.status_code == 200 and den.headers["x-paintfarm-denoised"] == "oidn"
        assert den.headers["etag"] != raw.headers["etag"]
        again = c.get(f"/jobs/{noisy['id']}/denoised.png", headers={"If-None-Match": den.headers["etag"]})
        assert again.status_code == 304
        ref = png_pixels(c.get(f"/jobs/{clean['id']}/image.png").content, tmp_path, "ref")
        a, b = png_pixels(raw.content, tmp_path, "raw"), png_pixels(den.content, tmp_path, "den")
        assert a.shape == b.shape == ref.shape == (48, 64, 3)
        # 4 spp against 1024 spp: the denoiser removes most of the difference.
        mse_raw, mse_denoised = np.mean((a - ref) ** 2), np.mean((b - ref) ** 2)
        print(f"MSE to 1024 spp: raw {mse_raw:.2g}, denoised {mse_denoised:.2g}, "
              f"{mse_raw / mse_denoised:.1f}x lower")
        assert mse_denoised < 0.5 * mse_raw
        # The EXR stays the film's own estimate.
        assert c.get(f"/jobs/{noisy['id']}/image.exr").headers.get("x-paintfarm-denoised") is None
        assert c.get("/jobs/0000/denoised.png").status_code == 404
