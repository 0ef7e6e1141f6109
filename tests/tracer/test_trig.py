"""cos_sin_turns (tracer.kernels.trig) against long double: the samplers' azimuths."""
import math

import numpy as np
from numba import njit

from tracer.kernels.trig import cos_sin_turns

#: Half a unit in the last place of 1.0: the error of a correctly rounded value near 1.
HALF_ULP_OF_ONE = 2.0 ** -53
#: The worst error allowed, in those units: libm's cos(2 pi t) of a double t is off by up to 6,
#: because 2 pi t is rounded before the cosine sees it (measured below).
MAX_ERROR = 2.0


@njit
def _many(t):
    c = np.empty_like(t)
    s = np.empty_like(t)
    for i in range(t.size):
        c[i], s[i] = cos_sin_turns(t[i])
    return c, s


def _reference(t):
    t = t.astype(np.longdouble)
    turn = 2 * np.longdouble("3.14159265358979323846264338327950288")
    return np.cos(turn * t), np.sin(turn * t)


def test_within_two_half_ulps_of_long_double():
    rng = np.random.default_rng(7)
    t = np.concatenate([rng.random(400_000),  # a sampler's u in [0, 1)
                        rng.uniform(-3.0, 3.0, 100_000),  # other turns (an environment cell's)
                        np.arange(0, 4097) / 4096.0,  # binary fractions, the octant edges among them
                        [np.nextafter(1.0, 0.0), np.nextafter(0.5, 0.0), np.nextafter(0.25, 1.0)]])
    c, s = _many(t)
    rc, rs = _reference(t)
    assert float(np.max(np.abs(c - rc))) <= MAX_ERROR * HALF_ULP_OF_ONE
    assert float(np.max(np.abs(s - rs))) <= MAX_ERROR * HALF_ULP_OF_ONE
    # Near 0 the sine's error is relative too (its Taylor series starts at x exactly).
    small = (np.abs(t) > 1e-300) & (np.abs(t) < 1e-3)
    tiny = np.concatenate([t[small], 10.0 ** -np.arange(4, 300, 7.0)])
    _, s = _many(tiny)
    _, rs = _reference(tiny)
    assert float(np.max(np.abs((s - rs) / rs))) <= MAX_ERROR * 2.0 ** -52


def test_quarter_turns_are_exact():
    c, s = _many(np.array([0.0, 0.25, 0.5, 0.75, 1.0, -0.25, 2.5]))
    assert c.tolist() == [1.0, 0.0, -1.0, 0.0, 1.0, 0.0, -1.0]
    assert s.tolist() == [0.0, 1.0, 0.0, -1.0, 0.0, -1.0, 0.0]


def test_libm_of_a_rounded_angle_is_worse():
    """Why MAX_ERROR is not a loose bound: math.cos(2 pi t) itself is off by more."""
    t = np.random.default_rng(8).random(200_000)
    rc, _ = _reference(t)
    libm = np.array([math.cos(2.0 * math.pi * x) for x in t])
    assert float(np.max(np.abs(libm - rc))) > MAX_ERROR * HALF_ULP_OF_ONE
