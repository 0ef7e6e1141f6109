"""Images out (and in): EXR holds linear radiance; PNG holds a display image (exposure, sRGB)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from . import constants as C


class ImageError(RuntimeError):
    pass


def to_display(linear: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """Linear radiance -> 8-bit sRGB: scale by 2^exposure, clamp to [0, 1], sRGB transfer."""
    x = np.clip(np.nan_to_num(linear * (2.0 ** exposure), nan=0.0, posinf=1.0), 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


def write_image(path: str | Path, linear: np.ndarray, exposure: float = 0.0) -> None:
    """Write an (h, w, 3) linear image. .exr: float linear; .png (or other LDR): sRGB 8-bit."""
    path = str(path)
    ext = Path(path).suffix.lower()
    if ext == ".exr":
        pixels = np.ascontiguousarray(linear, dtype=np.float32)
        spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, "float")
        spec.attribute("compression", "zip")
    else:
        pixels = np.ascontiguousarray(to_display(linear, exposure))
        spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, "uint8")
        spec.attribute("png:filter", C.PNG_FILTERS)
        spec.attribute("png:compressionLevel", C.PNG_COMPRESSION_LEVEL)
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise ImageError(f"cannot write {path}: {oiio.geterror()}")
    try:
        if not (out.open(path, spec) and out.write_image(pixels)):
            raise ImageError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()


def encode_image(linear: np.ndarray, fmt: str, exposure: float = 0.0) -> bytes:
    """The bytes of an image file of format 'exr' or 'png' (through a temporary file: OIIO's
    writers are file based)."""
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"image.{fmt}"
        write_image(path, linear, exposure)
        return path.read_bytes()


def read_image(path: str | Path) -> np.ndarray:
    """An image file as (h, w, channels) float32."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ImageError(f"cannot read {path}: {oiio.geterror()}")
    try:
        return inp.read_image("float")
    finally:
        inp.close()
