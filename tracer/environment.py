"""The environment (sky) as arrays: reading a lat-long map, and its sampling tables.

Mitsuba 3's ``envmap`` mapping, checked against Mitsuba 3.9.1: a direction d in the map's frame
(the scene's ``rotate`` undone) looks up u = atan2(d.x, -d.z) / 2pi (wrapped into [0, 1)),
v = acos(d.y) / pi, (0, 0) the image's top-left corner, bilinear, with texel centres at
u = (i + 1/2) / W (wrapping around in u) and v = j / (H - 1) (the top row is the +y pole, the
bottom row the -y pole; a one-row map is constant in v). So -z is u = 0, +x u = 0.25, +z u = 0.5,
-x u = 0.75. (Mitsuba 3.9.1 treats two-row maps differently from this rule, v * 2 instead of
v * 1: the one exception we found.)

Sampling (pbrt-v4's and Mitsuba's approach, in the piecewise-constant form): the sphere is cut
into the cells of the bilinear patches, between neighbouring texel centres: max(H - 1, 1) rows
of W cells, row r between theta = pi r / nr and pi (r + 1) / nr. Inside a cell the lookup is
the bilinear blend of its four corner texels, so its mean over the cell is their mean, and it
is positive somewhere in the cell exactly when that mean is. A cell is chosen with probability
proportional to that mean luminance times the cell's solid angle (the integral of sin theta:
luminance x sin theta), then a direction uniform in solid angle inside it (phi uniform, cos
theta uniform). The density is P(cell) / solid angle(cell): finite everywhere, no 1/sin theta
spike at the poles, and for a constant map (one texel: the ``radiance`` form) exactly uniform
over the sphere.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import constants as C
from .meshes import checked_file, limit, rotation


def max_texels() -> int:
    return limit(C.MAX_ENV_TEXELS, C.MAX_ENV_TEXELS_ENV)


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """The sRGB transfer function, inverted (IEC 61966-2-1)."""
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def load_env_file(base_dir: Path, name: str) -> np.ndarray:
    """The texels (H, W, 3) float64, linear, of an environment map inside base_dir: EXR or HDR
    as stored, an 8-bit format sRGB-decoded. ValueError naming the file and the rule."""
    import OpenImageIO as oiio
    path = checked_file(base_dir, name, C.ENV_FILE_SUFFIXES, C.MAX_ENV_FILE_BYTES, C.MAX_ENV_FILE_BYTES_ENV)
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise ValueError(f"cannot read {name!r} as an image: {oiio.geterror()}")
    try:
        spec = inp.spec()
        w, h, channels = spec.width, spec.height, spec.nchannels
        if w * h > max_texels():
            raise ValueError(f"{name!r} has {w}x{h} = {w * h} texels, more than the limit of "
                             f"{max_texels()} ({C.MAX_ENV_TEXELS_ENV})")
        pixels = inp.read_image(0, 0, 0, min(channels, 3), "float")
    finally:
        inp.close()
    if pixels is None or getattr(pixels, "size", 0) == 0:
        raise ValueError(f"cannot read {name!r} as an image: {oiio.geterror()}")
    texels = np.asarray(pixels, dtype=np.float64).reshape(h, w, -1)
    if texels.shape[2] == 1:  # grey: the same radiance in every channel
        texels = np.repeat(texels, 3, axis=2)
    elif texels.shape[2] == 2:  # grey + alpha
        texels = np.repeat(texels[:, :, :1], 3, axis=2)
    if path.suffix.lower() not in C.ENV_LINEAR_SUFFIXES:
        texels = srgb_to_linear(np.clip(texels, 0.0, 1.0))
    bad = ~(np.isfinite(texels) & (texels >= 0.0)).all(axis=2)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"{name!r} has {int(bad.sum())} texels that are NaN, infinite or negative "
                         f"(the first at row {row}, column {col}); radiance must be finite and >= 0")
    if texels.max(initial=0.0) > C.MAX_EMISSION:
        raise ValueError(f"{name!r} has texels above {C.MAX_EMISSION:g} (their squares must stay finite)")
    return np.ascontiguousarray(texels)


def luminance(texels: np.ndarray) -> np.ndarray:
    return texels @ np.asarray(C.LUMINANCE_WEIGHTS)


def cell_tables(texels: np.ndarray):
    """Sampling tables of texels (H, W, 3): (row_cdf (nr,), row_cos (nr + 1,): cos theta at the
    rows' edges, col_cdf (nr, W), cell_pdf (nr, W): the solid-angle density inside each cell,
    integral: the integral of luminance over the sphere, power: of the channels' mean)."""
    h, w = texels.shape[:2]
    nr = max(h - 1, 1)
    theta = np.pi * np.arange(nr + 1) / nr
    row_cos = np.cos(theta)
    row_cos[0], row_cos[-1] = 1.0, -1.0
    solid = (2.0 * np.pi / w) * (row_cos[:-1] - row_cos[1:])  # (nr,): each cell of the row
    top = np.arange(nr)
    bottom = np.minimum(top + 1, h - 1)
    right = (np.arange(w) + 1) % w

    def cell_mean(values):  # the mean of each cell's four corner texels: (nr, w)
        return 0.25 * (values[top][:, :] + values[top][:, right] + values[bottom][:, :]
                       + values[bottom][:, right])

    weight = cell_mean(luminance(texels)) * solid[:, None]
    total = float(weight.sum())
    power = float((cell_mean(texels.mean(axis=2)) * solid[:, None]).sum())
    if not (total > 0.0 and math.isfinite(total)):
        weight = np.broadcast_to(solid[:, None], (nr, w)).copy()  # black map: never sampled
        total_w = float(weight.sum())
    else:
        total_w = total
    prob = weight / total_w
    row_prob = prob.sum(axis=1)
    row_cdf = np.cumsum(row_prob)
    row_cdf[-1] = 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        col_cdf = np.cumsum(prob, axis=1) / row_prob[:, None]
    col_cdf[~np.isfinite(col_cdf)] = 1.0
    col_cdf[:, -1] = 1.0
    cell_pdf = prob / solid[:, None]
    return row_cdf, row_cos, np.ascontiguousarray(col_cdf), np.ascontiguousarray(cell_pdf), total, power


def environment_arrays(texels: np.ndarray | None, rotate, scene_radius: float, sample: bool):
    """(arrays appended to the kernels' geometry, the environment's power for the light choice).

    arrays = (frame[9]: the rotation, row-major (world = R local); texels (H, W, 3); row_cdf;
    row_cos; col_cdf; cell_pdf). No environment: empty arrays of the same kinds."""
    if texels is None:
        return (np.zeros(9), np.zeros((0, 0, 3)), np.zeros(0), np.zeros(0), np.zeros((0, 0)),
                np.zeros((0, 0))), 0.0
    row_cdf, row_cos, col_cdf, cell_pdf, _, power = cell_tables(texels)
    frame = np.ascontiguousarray(rotation(rotate).reshape(9), dtype=np.float64)
    radius = max(scene_radius, C.ENV_MIN_SCENE_RADIUS)
    env_power = radius * radius * power if sample else 0.0  # overflow: compile's uniform choice
    return (frame, np.ascontiguousarray(texels, dtype=np.float64), row_cdf, row_cos, col_cdf,
            cell_pdf), env_power
