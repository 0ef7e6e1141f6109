"""Sample generators. A sample value depends only on (seed, pixel, sample index, dimension), so
images do not depend on tiling, worker count or finishing order (pbrt-v4's StartPixelSample).

- sobol (the default): Owen-scrambled Sobol' padded by dimension pairs; see kernels/sobol.py.
- random: SplitMix64 outputs. The state for a (pixel, sample) is a hash of both; dimension d is
  the (d+1)-th output of that stream, computed directly (SplitMix64 is counter-based).
- halton: the radical inverse in the d-th prime base of the sample index, shifted per pixel and
  per dimension by a random offset (Cranley-Patterson rotation) so that neither pixels nor
  dimensions are correlated. Even and odd sample indices form two independently rotated Halton
  sequences, so the film can estimate its own error from two independent halves.
- painterly: the lecture's sampler: Halton in bases 2 and 3 for every dimension of every pixel,
  with no randomisation. Dimensions and pixels are correlated on purpose (the painterly look);
  the estimate is biased.
"""
import numpy as np

from .. import constants as C
from . import codes
from .jit import kernel, shared_kernel
from .sobol import sobol_dim, sobol_pair

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
MIX1 = np.uint64(0xBF58476D1CE4E5B9)
MIX2 = np.uint64(0x94D049BB133111EB)
PIXEL_STREAM = np.uint64(0xD1B54A32D192ED03)
SAMPLE_STREAM = np.uint64(0x8CB92BA72F3D8DD7)
HALF_STREAM = np.uint64(0xA0761D6478BD642F)
S30, S27, S31, S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
ONE = np.uint64(1)
UNIT = 2.0 ** -53


def _primes(n):
    found = []
    k = 2
    while len(found) < n:
        if all(k % p for p in found if p * p <= k):
            found.append(k)
        k += 1
    return np.array(found, dtype=np.int64)


PRIMES = _primes(C.HALTON_DIMENSIONS)
PAINTERLY_BASES = np.array(C.PAINTERLY_BASES, dtype=np.int64)


@kernel
def mix64(z):
    """SplitMix64's finaliser: a bijective, avalanching hash of a uint64."""
    z = (z ^ (z >> S30)) * MIX1
    z = (z ^ (z >> S27)) * MIX2
    return z ^ (z >> S31)


@kernel
def to_unit(z):
    """The top 53 bits of z as a float64 in [0, 1)."""
    return np.float64(z >> S11) * UNIT


@kernel
def seed_key(seed):
    return mix64(np.uint64(seed) + GOLDEN)


@shared_kernel
def pixel_key(seed_hash, pixel_index):
    return mix64(seed_hash ^ mix64(np.uint64(pixel_index) * PIXEL_STREAM + ONE))


@shared_kernel
def sample_key(pix_key, sample_index):
    return mix64(pix_key + mix64(np.uint64(sample_index) * SAMPLE_STREAM + ONE))


@kernel
def random_dim(key, dim):
    """Output dim+1 of the SplitMix64 stream whose state is key."""
    return to_unit(mix64(key + np.uint64(dim + 1) * GOLDEN))


@kernel
def radical_inverse(base, index):
    """index's digits in base, mirrored about the radix point: in [0, 1), exact digits (no drift,
    unlike an incremental float Halton), for any index below 2^63."""
    inv_base = 1.0 / base
    reversed_digits = 0
    inv_base_m = 1.0
    while index > 0:
        nxt = index // base
        reversed_digits = reversed_digits * base + (index - nxt * base)
        inv_base_m *= inv_base
        index = nxt
    return min(reversed_digits * inv_base_m, C.ONE_MINUS_EPSILON)


@kernel
def one_dim(sampler, pix_key, smp_key, sample_index, dim):
    """Dimension dim of sample sample_index of the pixel whose hash is pix_key; in [0, 1)."""
    if sampler == codes.SAMPLER_SOBOL:
        return sobol_dim(pix_key, sample_index, dim)
    if sampler == codes.SAMPLER_RANDOM or (sampler == codes.SAMPLER_HALTON
                                           and dim >= C.HALTON_DIMENSIONS):
        return random_dim(smp_key, dim)
    if sampler == codes.SAMPLER_HALTON:
        half = np.uint64(sample_index & 1)
        u = radical_inverse(PRIMES[dim], sample_index >> 1)
        shift = random_dim(pix_key ^ (half * HALF_STREAM), dim)
        x = u + shift
        if x >= 1.0:
            x -= 1.0
        return min(x, C.ONE_MINUS_EPSILON)
    return radical_inverse(PAINTERLY_BASES[dim & 1], sample_index + 1 + (dim >> 1))


@shared_kernel
def sample_dim(sampler, pix_key, smp_key, sample_index, dim):
    """Dimension dim of sample sample_index of the pixel whose hash is pix_key; in [0, 1)."""
    return one_dim(sampler, pix_key, smp_key, sample_index, dim)


@shared_kernel
def sample_pair(sampler, pix_key, smp_key, sample_index, dim):
    """(sample_dim of dim, of dim + 1) for an even dim, bit for bit, in one call: a pair is what
    a 2D warp reads (the pixel, a direction, a light point, the lens), and the Sobol' sampler
    derives both coordinates from one shuffled index and pair key (the sampler was 28% of the
    room's kernel time, perf; computing the pair's keys once per pair saves a third of it)."""
    if sampler == codes.SAMPLER_SOBOL:
        return sobol_pair(pix_key, sample_index, dim)
    return (one_dim(sampler, pix_key, smp_key, sample_index, dim),
            one_dim(sampler, pix_key, smp_key, sample_index, dim + 1))
