"""The rough BSDFs (rough conductor, rough dielectric) in world space, for the integrator:
the local frame about the normal, and dispatch on the material kind. Arguments are numbers
and tuples only (no arrays), so calling these adds no reference counting to the path loop.

Both are called, not inlined (``jit.shared_kernel``): compiled once, kept on disk and shared by
every kernel variant, where inlined they were copied into each of their five call sites of
every variant with conductors or rough glass. The kernel of ../shared/scenes/materials.json
compiled in 60.0 s of CPU inlined and 31.2 s called, and traced 1.05x the samples/s
(bench/compile_time.py, bench/kernel_ab.py; docs/performance.md). Called, the last multiply
of a result can no longer fuse with the caller's add, so images of these materials differ
from the inlined kernels' in the last bits (no stored image depended on them).

n is the normal on the side the ray arrives from; wo points back along the arriving ray;
eta_rel = n(other side) / n(arriving side) (dielectrics only); spec tints the result.
"""
from .. import codes
from ..jit import shared_kernel
from ..vec import dot, from_local, mul, orthonormal_basis
from .conductor import conductor_eval, conductor_sample
from .dielectric import dielectric_eval, dielectric_sample


@shared_kernel
def glossy_eval(kind, alpha, eta_rel, eta, k, spec, n, wo, wi):
    """(f |cos wi| per channel, pdf of glossy_sample) for world directions wo, wi."""
    u, v = orthonormal_basis(n)
    lo = (dot(wo, u), dot(wo, v), dot(wo, n))
    li = (dot(wi, u), dot(wi, v), dot(wi, n))
    if kind == codes.MAT_CONDUCTOR:
        f, pdf = conductor_eval(alpha, eta, k, lo, li)
        return mul(f, spec), pdf
    g, pdf = dielectric_eval(alpha, eta_rel, lo, li)
    return mul((g, g, g), spec), pdf


@shared_kernel
def glossy_sample(kind, alpha, eta_rel, eta, k, spec, n, wo, u1, u2, u_choice):
    """(wi, weight = f |cos wi| / pdf per channel, pdf, refracted) in world space."""
    u, v = orthonormal_basis(n)
    lo = (dot(wo, u), dot(wo, v), dot(wo, n))
    if kind == codes.MAT_CONDUCTOR:
        li, w, pdf = conductor_sample(alpha, eta, k, lo, u1, u2)
        return from_local(u, v, n, li[0], li[1], li[2]), mul(w, spec), pdf, False
    li, g, pdf, refracted = dielectric_sample(alpha, eta_rel, lo, u1, u2, u_choice)
    return from_local(u, v, n, li[0], li[1], li[2]), mul((g, g, g), spec), pdf, refracted
