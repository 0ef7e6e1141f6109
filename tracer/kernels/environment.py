"""The environment: lookup, sampling and density of a lat-long map (tracer.environment says
the mapping and builds the tables). A constant sky is a one-texel map.

Arrays (tracer.environment.environment_arrays): frame[9] (world = R local, row-major), texels
(H, W, 3), row_cdf (nr,), row_cos (nr + 1,), col_cdf (nr, W), cell_pdf (nr, W).

Shared (compiled once, called by every variant): they run once per ray that leaves the scene
and once per environment light sample, not in the tight loops.
"""
import math

from .codes import STACK_SLOT
from .jit import kernel, shared_kernel
from .trig import cos_sin_turns

#: Where the environment's arrays lie in the kernels' geometry (after with_stack's stack); one
#: name each: a tuple index must be a constant, and Numba folds a global, not a sum.
ENV_FRAME = STACK_SLOT + 1
ENV_TEXELS = STACK_SLOT + 2
ENV_ROW_CDF = STACK_SLOT + 3
ENV_ROW_COS = STACK_SLOT + 4
ENV_COL_CDF = STACK_SLOT + 5
ENV_CELL_PDF = STACK_SLOT + 6

INV_TWO_PI = 1.0 / (2.0 * math.pi)
INV_PI = 1.0 / math.pi


@kernel
def to_local(frame, d):
    """R^T d: a world direction in the map's frame."""
    return (frame[0] * d[0] + frame[3] * d[1] + frame[6] * d[2],
            frame[1] * d[0] + frame[4] * d[1] + frame[7] * d[2],
            frame[2] * d[0] + frame[5] * d[1] + frame[8] * d[2])


@kernel
def to_world(frame, d):
    return (frame[0] * d[0] + frame[1] * d[1] + frame[2] * d[2],
            frame[3] * d[0] + frame[4] * d[1] + frame[5] * d[2],
            frame[6] * d[0] + frame[7] * d[1] + frame[8] * d[2])


@kernel
def direction_uv(x, y, z):
    """Mitsuba's envmap (u, v) of a unit local direction: u in [0, 1), v in [0, 1]."""
    u = math.atan2(x, -z) * INV_TWO_PI
    if u < 0.0:
        u += 1.0
    if u >= 1.0:
        u = 0.0
    v = math.acos(min(1.0, max(-1.0, y))) * INV_PI
    return u, v


@kernel
def first_above(cdf, u):
    """The first index k with u < cdf[k] (cdf ascending, last entry 1). Binary search."""
    lo = 0
    hi = cdf.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if u < cdf[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@shared_kernel
def env_radiance(frame, texels, dx, dy, dz):
    """Bilinear radiance of the map towards world direction d: texel centres at u = (i + 1/2) / W
    (wrapping) and v = j / (H - 1)."""
    x, y, z = to_local(frame, (dx, dy, dz))
    u, v = direction_uv(x, y, z)
    h, w = texels.shape[0], texels.shape[1]
    fx = u * w - 0.5
    i0 = int(math.floor(fx))
    tx = fx - i0
    i0 %= w
    i1 = (i0 + 1) % w
    if h > 1:
        fy = v * (h - 1)
        j0 = min(int(fy), h - 2)
        ty = fy - j0
        j1 = j0 + 1
    else:
        j0, j1, ty = 0, 0, 0.0
    a = (1.0 - tx) * (1.0 - ty)
    b = tx * (1.0 - ty)
    c = (1.0 - tx) * ty
    e = tx * ty
    return (a * texels[j0, i0, 0] + b * texels[j0, i1, 0] + c * texels[j1, i0, 0] + e * texels[j1, i1, 0],
            a * texels[j0, i0, 1] + b * texels[j0, i1, 1] + c * texels[j1, i0, 1] + e * texels[j1, i1, 1],
            a * texels[j0, i0, 2] + b * texels[j0, i1, 2] + c * texels[j1, i0, 2] + e * texels[j1, i1, 2])


@shared_kernel
def env_pdf(frame, texels, col_cdf, cell_pdf, dx, dy, dz):
    """Solid-angle density with which env_sample picks world direction d."""
    x, y, z = to_local(frame, (dx, dy, dz))
    u, v = direction_uv(x, y, z)
    nr, w = cell_pdf.shape[0], cell_pdf.shape[1]
    # Cells lie between texel centres: column c spans u in [(c + 1/2) / W, (c + 3/2) / W).
    c = int(math.floor(u * w - 0.5)) % w
    r = min(int(v * nr), nr - 1)
    return cell_pdf[r, c]


@shared_kernel
def env_sample(frame, row_cdf, row_cos, col_cdf, cell_pdf, u1, u2):
    """A world direction from the map's distribution and its solid-angle density: a row by
    u2, a cell of it by u1, then uniform in solid angle inside the cell (both samples reused,
    rescaled, for the position inside it)."""
    nr, w = cell_pdf.shape[0], cell_pdf.shape[1]
    r = first_above(row_cdf, u2)
    lo = row_cdf[r - 1] if r > 0 else 0.0
    fv = (u2 - lo) / (row_cdf[r] - lo) if row_cdf[r] > lo else 0.5
    c = first_above(col_cdf[r], u1)
    lo = col_cdf[r, c - 1] if c > 0 else 0.0
    fu = (u1 - lo) / (col_cdf[r, c] - lo) if col_cdf[r, c] > lo else 0.5
    fu = min(max(fu, 0.0), 1.0)
    fv = min(max(fv, 0.0), 1.0)
    cos_t = row_cos[r] + (row_cos[r + 1] - row_cos[r]) * fv
    sin_t = math.sqrt(max(0.0, 1.0 - cos_t * cos_t))
    cos_phi, sin_phi = cos_sin_turns((c + 0.5 + fu) / w)
    local = (sin_t * sin_phi, cos_t, -sin_t * cos_phi)
    return to_world(frame, local), cell_pdf[r, c]
