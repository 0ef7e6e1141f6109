"""The pinhole camera: a pixel position to a primary ray direction. Row 0 is the top row."""
from . import codes
from .jit import kernel
from .vec import fma, normalize


@kernel
def camera_direction(fparams, width, height, px, py):
    """Unit direction through image point (px, py), in pixels from the top-left corner."""
    x = 2.0 * px / width - 1.0
    y = 1.0 - 2.0 * py / height
    r, u, f = codes.P_CAM_RIGHT, codes.P_CAM_UP, codes.P_CAM_FORWARD
    return normalize((fma(fparams[u], y, fma(fparams[r], x, fparams[f])),
                      fma(fparams[u + 1], y, fma(fparams[r + 1], x, fparams[f + 1])),
                      fma(fparams[u + 2], y, fma(fparams[r + 2], x, fparams[f + 2]))))
