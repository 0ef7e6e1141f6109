"""Image textures as arrays: reading image files (OpenImageIO), decoding sRGB, the texel limit.

Files resolve in the scene's folder under the same rules and wording as mesh files
(tracer.meshes.resolve_inside). An image becomes (height, width, 3) float32 linear RGB, row 0 its
top: 8- and 16-bit images are sRGB-decoded unless ``raw``, float images (EXR, HDR, float TIFF)
are linear; alpha is dropped and grey spread to RGB. A reflectance outside [0, 1] is an error
naming the file. Texels cost TEXEL_BYTES each in every worker; a scene holds at most
constants.MAX_TEXELS (PAINTFARM_MAX_TEXELS) of them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import constants as C
from .meshes import checked_file, limit

#: Bytes per texel in the compiled scene (float32 RGB).
TEXEL_BYTES = 12


def max_texels() -> int:
    return limit(C.MAX_TEXELS, C.MAX_TEXELS_ENV)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB transfer function's inverse (IEC 61966-2-1), as Mitsuba decodes 8-bit bitmaps."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def load_image(base_dir: Path, name: str, raw: bool) -> np.ndarray:
    """(height, width, 3) float32 linear RGB of an image file inside base_dir, or ValueError."""
    path = checked_file(base_dir, name, C.IMAGE_FILE_SUFFIXES, C.MAX_IMAGE_FILE_BYTES, C.MAX_IMAGE_FILE_BYTES_ENV)
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ValueError(f"cannot read {name!r} as an image: {oiio.geterror()}")
    try:
        spec = inp.spec()
        texels = spec.width * spec.height
        if texels > max_texels():
            raise ValueError(f"{name!r} has {texels} texels, more than the limit of "
                             f"{max_texels()} per scene ({C.MAX_TEXELS_ENV})")
        floating = spec.format.basetype in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
        pixels = inp.read_image(0, 0, 0, min(spec.nchannels, 3), "float")
    finally:
        inp.close()
    if pixels is None:
        raise ValueError(f"cannot read {name!r} as an image: {oiio.geterror()}")
    pixels = np.asarray(pixels, dtype=np.float64).reshape(spec.height, spec.width, -1)
    if pixels.shape[2] < 3:
        pixels = np.repeat(pixels[:, :, :1], 3, axis=2)  # grey (and grey + alpha)
    if not floating and not raw:
        pixels = srgb_to_linear(pixels)
    if not np.isfinite(pixels).all() or pixels.min() < 0.0 or pixels.max() > 1.0:
        raise ValueError(f"{name!r} has values outside [0, 1] (range {np.nanmin(pixels):g} .. "
                         f"{np.nanmax(pixels):g}); a reflectance must lie in [0, 1]")
    return np.ascontiguousarray(pixels, dtype=np.float32)
