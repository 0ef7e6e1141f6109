"""3-vector algebra on float64 tuples."""
import math

from .jit import kernel


@kernel
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@kernel
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@kernel
def scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@kernel
def mul(a, b):
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


@kernel
def madd(a, b, s):
    """a + b * s"""
    return (a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s)


@kernel
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@kernel
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@kernel
def normalize(a):
    return scale(a, 1.0 / math.sqrt(dot(a, a)))


@kernel
def max_abs(a):
    return max(abs(a[0]), abs(a[1]), abs(a[2]))


@kernel
def max_component(a):
    return max(a[0], a[1], a[2])


@kernel
def orthonormal_basis(n):
    """Two unit vectors completing the unit vector n to a right-handed frame, without a branch on
    a threshold (Duff et al. 2017, "Building an Orthonormal Basis, Revisited")."""
    sign = math.copysign(1.0, n[2])
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    u = (1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0])
    v = (b, sign + n[1] * n[1] * a, -n[1])
    return u, v


@kernel
def from_local(u, v, n, x, y, z):
    """The world vector x u + y v + z n."""
    return (u[0] * x + v[0] * y + n[0] * z, u[1] * x + v[1] * y + n[1] * z,
            u[2] * x + v[2] * y + n[2] * z)
