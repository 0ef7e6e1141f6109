"""The thin lens (Mitsuba 3's ``thinlens``): rays from a point on the aperture disk through the
point of the focal plane (at focus_distance along the view direction) that the pinhole ray
through the same image point meets. Points on the focal plane stay sharp; a point at distance
z images to a disk of diameter 2 a |z - f| / z on that plane (a = aperture radius)."""

from . import codes
from .jit import kernel
from .trig import cos_sin_turns
from .vec import madd, normalize, sub


@kernel
def concentric_disk(u1, u2):
    """A point uniform on the unit disk (Shirley and Chiu's concentric map: it keeps a 2D
    point set's stratification)."""
    a = 2.0 * u1 - 1.0
    b = 2.0 * u2 - 1.0
    if a == 0.0 and b == 0.0:
        return 0.0, 0.0
    # The azimuth in turns (cos_sin_turns): pi/4 (b / a) is 1/8 (b / a) of a turn.
    if abs(a) > abs(b):
        r = a
        turns = 0.125 * (b / a)
    else:
        r = b
        turns = 0.25 - 0.125 * (a / b)
    c, s = cos_sin_turns(turns)
    return r * c, r * s


@kernel
def thin_lens_ray(fparams, o, d, u1, u2):
    """(origin, unit direction) of the thin lens's ray for the pinhole's unit direction d from
    the camera position o, the aperture point from (u1, u2)."""
    f = codes.P_CAM_FORWARD
    cos_f = d[0] * fparams[f] + d[1] * fparams[f + 1] + d[2] * fparams[f + 2]
    focus = madd(o, d, fparams[codes.P_FOCUS] / cos_f)
    lx, ly = concentric_disk(u1, u2)
    r, u = codes.P_LENS_RIGHT, codes.P_LENS_UP
    lens = (o[0] + fparams[r] * lx + fparams[u] * ly,
            o[1] + fparams[r + 1] * lx + fparams[u + 1] * ly,
            o[2] + fparams[r + 2] * lx + fparams[u + 2] * ly)
    return lens, normalize(sub(focus, lens))
