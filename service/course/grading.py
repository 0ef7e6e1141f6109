"""Grading a rendered image against a reference: relMSE, HDR-FLIP (with its error map) and PSNR.

relMSE is the project's own (tracer.relmse, on linear radiance). FLIP is NVIDIA's HDR-FLIP from
the flip-evaluator package, on linear radiance too (what a path tracer produces). PSNR is
computed on the display images (8-bit sRGB, tracer.to_display), the way people look at them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import flip_evaluator
import numpy as np
import OpenImageIO as oiio

from service.config import FLIP_BLACK_LUMINANCE, PSNR_IDENTICAL_DB
from tracer import read_image, relmse, to_display

if TYPE_CHECKING:
    from service.course.bias import BiasResult

#: Rec. 709 luminance weights (FLIP's own linear_rgb_to_luminance).
_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


class ReferenceImageError(ValueError):
    """A reference image that cannot be graded against (the message names the rule)."""


@dataclass(frozen=True)
class Grade:
    relmse: float
    flip: float
    #: dB; PSNR_IDENTICAL_DB for identical display images.
    psnr: float
    #: H x W x 3 uint8, the FLIP error map coloured with magma (as flip-evaluator gives it).
    flip_map: np.ndarray
    #: What the grader had to do to compare (a resize), or None.
    note: str | None = None
    #: A student's own render tested for bias against the reference (service.course.bias).
    bias: "BiasResult | None" = None


def load_reference(path: str | Path) -> np.ndarray:
    """A reference image file as H x W x 3 float32 linear radiance.

    EXR (or any float file) is linear already; an 8- or 16-bit file (PNG) holds sRGB display
    values and is decoded to linear (its highlights are clipped: prefer an EXR). Grey images
    are spread to three channels, alpha is dropped; NaN, infinite or negative pixels are
    refused (a reference must be a plain radiance image)."""
    try:
        pixels = read_image(path)
        inp = oiio.ImageInput.open(str(path))
        is_float = inp.spec().format in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
        inp.close()
    except Exception as exc:  # OIIO's errors name the file and the cause
        raise ReferenceImageError(f"reference: cannot read {path} ({exc})") from exc
    if not is_float:
        pixels = _srgb_to_linear(pixels)
    return check_reference(pixels)


def _srgb_to_linear(display: np.ndarray) -> np.ndarray:
    """The inverse of tracer.to_display's sRGB transfer (values in [0, 1])."""
    x = np.clip(display, 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


def check_reference(pixels: np.ndarray) -> np.ndarray:
    """An in-memory reference (e.g. a rendered --reference-scene) in the shape grade() wants."""
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[0] < 1 or pixels.shape[1] < 1:
        raise ReferenceImageError(f"reference: must be an image (got an array of shape {pixels.shape})")
    channels = pixels.shape[2]
    if channels == 1 or channels == 2:  # grey (+ alpha)
        pixels = np.repeat(pixels[:, :, :1], 3, axis=2)
    elif channels >= 3:
        pixels = pixels[:, :, :3]
    else:
        raise ReferenceImageError("reference: has no channels")
    if not np.all(np.isfinite(pixels)):
        raise ReferenceImageError("reference: has NaN or infinite pixels")
    if np.any(pixels < 0):
        raise ReferenceImageError("reference: has negative pixels (must be linear radiance >= 0)")
    return np.ascontiguousarray(pixels)


def grade(image: np.ndarray, reference: np.ndarray) -> Grade:
    """Compare a rendered image (H x W x 3 linear) with a reference (check_reference's shape).

    An image of another size is resized to the reference's (OIIO's filtered resize), and the
    note says so: a --size cap may have rendered a student's scene smaller than the reference."""
    reference = check_reference(reference)
    image, non_finite = _sanitise(image)
    notes = []
    if non_finite:
        notes.append(f"{non_finite} NaN or infinite pixels counted as black")
    (rh, rw), (ih, iw) = reference.shape[:2], image.shape[:2]
    if (ih, iw) != (rh, rw):
        image = resize(image, rw, rh)
        note = f"image resized from {iw}x{ih} to the reference's {rw}x{rh} to compare"
        if abs(iw * rh - ih * rw) > max(iw, ih, rw, rh):  # aspect differs by more than a pixel
            note += " (aspect ratios differ: the comparison is of a stretched image)"
        notes.append(note)
    flip_value, flip_map = _flip(reference, image)
    return Grade(relmse=relmse(image, reference), flip=flip_value,
                 psnr=psnr(to_display(image), to_display(reference)), flip_map=flip_map,
                 note="; ".join(notes) or None)


def resize(image: np.ndarray, width: int, height: int) -> np.ndarray:
    buf = oiio.ImageBufAlgo.resize(oiio.ImageBuf(np.ascontiguousarray(image, dtype=np.float32)),
                                   roi=oiio.ROI(0, width, 0, height, 0, 1, 0, 3))
    if buf.has_error:
        raise RuntimeError(f"resize to {width}x{height} failed: {buf.geterror()}")
    # A filtered resize rings (negative lobes): radiance stays >= 0.
    return np.maximum(buf.get_pixels(oiio.FLOAT).reshape(height, width, 3), 0.0)


def psnr(display: np.ndarray, display_reference: np.ndarray) -> float:
    """PSNR in dB of two 8-bit images; PSNR_IDENTICAL_DB when they are identical."""
    err = np.mean((display.astype(np.float64) - display_reference.astype(np.float64)) ** 2)
    if err == 0.0:
        return PSNR_IDENTICAL_DB
    return float(10.0 * math.log10(255.0 ** 2 / err))


def _sanitise(image: np.ndarray) -> tuple[np.ndarray, int]:
    """An H x W x 3 float32 image that FLIP and relMSE can take, and how many pixels had to be
    mended: NaN and infinite pixels become black (as the film drops such samples), negatives 0.
    Rendered images are finite already; this is for images from elsewhere."""
    image = np.asarray(image, dtype=np.float32)
    if image.ndim != 3 or image.shape[2] < 3:
        raise ValueError(f"image: must be H x W x 3 (got shape {image.shape})")
    image = image[:, :, :3]
    bad = ~np.all(np.isfinite(image), axis=2)
    image = np.where(bad[:, :, None], np.float32(0.0), np.maximum(image, np.float32(0.0)))
    return np.ascontiguousarray(image, dtype=np.float32), int(bad.sum())


def _peak_luminance(image: np.ndarray) -> float:
    return float(np.max(image.astype(np.float64) @ _LUMINANCE))


def _flip(reference: np.ndarray, image: np.ndarray) -> tuple[float, np.ndarray]:
    """Mean HDR-FLIP and its magma error map (uint8).

    flip-evaluator chooses the exposures from the reference and ends the whole process when the
    reference is black (start exposure infinite): there the range comes from the test image
    (FLIP's own choice for it), or is a single exposure 0 when both are black."""
    parameters: dict = {}
    if _peak_luminance(reference) < FLIP_BLACK_LUMINANCE:
        if _peak_luminance(image) < FLIP_BLACK_LUMINANCE:
            parameters = {"startExposure": 0.0, "stopExposure": 0.0}
        else:
            _, _, chosen = flip_evaluator.evaluate(image, image, "HDR", applyMagma=False,
                                                   computeMeanError=False)
            parameters = {"startExposure": chosen["startExposure"],
                          "stopExposure": chosen["stopExposure"]}
    error_map, mean, _ = flip_evaluator.evaluate(reference, image, "HDR", parameters=parameters)
    error_map = np.round(np.clip(np.nan_to_num(error_map), 0.0, 1.0) * 255.0).astype(np.uint8)
    return float(mean), error_map
