"""Owen-scrambled Sobol' samples, padded by dimension pairs: the default sampler.

Dimensions are taken in pairs (2k, 2k + 1). Each pair is the 2D Sobol' (0, 2)-sequence (van der
Corput in x, Sobol's second dimension in y), and every pair of every pixel gets its own
randomisation, a pure function of (pixel key, pair, sample index):

- the sample index is shuffled by a nested (Owen) permutation of its bits, a different one per
  pair: bit j of the shuffled index depends only on bits >= j of the index, so every aligned
  block of 2^k consecutive indices maps onto another aligned block, and any prefix of a pixel's
  samples is still a union of (0, k, 2)-nets (progressive: no sample count is fixed in advance).
  Different shuffles for different pairs decorrelate the pairs (pbrt-v4's PaddedSobolSampler
  does this with a permutation of a known sample count; the bit-nested permutation is what keeps
  it progressive, as in Burley 2020, "Practical Hash-based Owen Scrambling", JCGT 9(4));
- each coordinate is then Owen-scrambled (nested uniform scrambling of its binary digits), with
  its own seed: unbiased (each sample is uniform in [0, 1)^2), stratified, and never the prime
  base windowing of Halton (issue 10).

Both permutations are hash-based (Burley 2020): a function of a word whose bit k depends only on
bits 0..k is, applied to the bit-reversed digits, a nested scramble. We use the hash structure
and constants of N. Vegdahl's "Building a better LK hash" (2021) on 64-bit words: its low 32 bits
(the leading 32 digits, the ones that matter) are exactly the published 32-bit hash.

Sobol's second dimension needs no table: its generator matrix is Pascal's triangle mod 2, so by
Lucas' theorem output digit m is the XOR of the index bits k that contain m as a submask, a
superset sum computed in six shift-and-mask steps (tests check it against scipy's Sobol').

The error estimate: even and odd sample indices are two independently scrambled sequences (of
sample index // 2), exactly as the Halton sampler's halves, so the film's two-halves variance
estimate stays honest (tracer.film). All arithmetic is on uint64, so 2^64 samples per pixel.
"""
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from .jit import kernel

U = np.uint64
ONE = U(1)
GOLDEN = U(0x9E3779B97F4A7C15)
MIX1 = U(0xBF58476D1CE4E5B9)
MIX2 = U(0x94D049BB133111EB)
S30, S27, S31, S11, S16 = U(30), U(27), U(31), U(11), U(16)
UNIT = 2.0 ** -53
#: Distinguishes the two halves (even / odd sample indices) and the per-coordinate seeds.
HALF_STREAM = U(0xA0761D6478BD642F)
COORD_STREAM = U(0xE7037ED1A0B428DB)
#: Vegdahl's LK-hash constants (even multipliers: bit k of v * c depends on bits < k of v).
OWEN_C0 = U(0x3D20ADEA)
OWEN_C1 = U(0x05526C56)
OWEN_C2 = U(0x53A22864)
#: Masks of the superset-sum steps: bit positions whose (1 << b)-bit is 0, for b = 0..5.
SUPERSET_MASKS = tuple(U(m) for m in (0x5555555555555555, 0x3333333333333333, 0x0F0F0F0F0F0F0F0F,
                                      0x00FF00FF00FF00FF, 0x0000FFFF0000FFFF, 0x00000000FFFFFFFF))
M0, M1, M2, M3, M4, M5 = SUPERSET_MASKS
SH1, SH2, SH4, SH8, SH16, SH32 = U(1), U(2), U(4), U(8), U(16), U(32)


@intrinsic
def reverse_bits(typingctx, x):
    """The 64 bits of x in reverse order (LLVM's bitreverse: a byte swap and three mask steps)."""
    if x != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.bitreverse", [ir.IntType(64)])
        return builder.call(fn, [args[0]])

    return types.uint64(types.uint64), codegen


@kernel
def _mix64(z):
    """SplitMix64's finaliser (as kernels.sampling.mix64; repeated to keep this module whole)."""
    z = (z ^ (z >> S30)) * MIX1
    z = (z ^ (z >> S27)) * MIX2
    return z ^ (z >> S31)


@kernel
def nested_hash(v, seed):
    """A bijection of uint64 whose output bit k depends only on input bits 0..k and the seed."""
    v ^= v * OWEN_C0
    v += seed
    v *= (seed >> S16) | ONE
    v ^= v * OWEN_C1
    v ^= v * OWEN_C2
    return v


@kernel
def superset_xor(i):
    """Bit m of the result is the XOR of the bits k of i with k & m == m."""
    i ^= (i >> SH1) & M0
    i ^= (i >> SH2) & M1
    i ^= (i >> SH4) & M2
    i ^= (i >> SH8) & M3
    i ^= (i >> SH16) & M4
    i ^= (i >> SH32) & M5
    return i


@kernel
def sobol_points(index):
    """Point index of the unscrambled 2D Sobol' sequence, as two 64-bit binary fractions."""
    return reverse_bits(index), reverse_bits(superset_xor(index))


@kernel
def _pair_keys(pix_key, sample_index, pair):
    """(shuffled index, pair key) of pair pair of sample sample_index: even and odd sample
    indices are two independently scrambled sequences (of sample_index // 2)."""
    s = U(sample_index)
    key = pix_key ^ ((s & ONE) * HALF_STREAM)
    pair_key = _mix64(key + (U(pair) + ONE) * GOLDEN)
    # Nested in the index bits from the top, so aligned blocks stay aligned blocks.
    shuffled = reverse_bits(nested_hash(reverse_bits(s >> ONE), pair_key))
    return shuffled, pair_key


@kernel
def _coordinate(shuffled, pair_key, coord):
    """Coordinate coord (0: van der Corput, 1: Sobol's second) of the shuffled index's point,
    Owen-scrambled with its own seed, as a 64-bit binary fraction. (Owen scrambling of x is
    reverse_bits(nested_hash(reverse_bits(x))); x's digits reversed are the index's bits, or
    their superset sums: the inner reversal cancels.)"""
    seed = _mix64(pair_key ^ (U(coord) + ONE) * COORD_STREAM)
    digits = shuffled if coord == 0 else superset_xor(shuffled)
    return reverse_bits(nested_hash(digits, seed))


@kernel
def _to_unit(bits):
    """The top 53 bits as a float64 in [0, 1)."""
    return np.float64(bits >> S11) * UNIT


@kernel
def sobol_dim(pix_key, sample_index, dim):
    """Dimension dim of sample sample_index of the pixel whose hash is pix_key, in [0, 1)."""
    shuffled, pair_key = _pair_keys(pix_key, sample_index, dim >> 1)
    return _to_unit(_coordinate(shuffled, pair_key, dim & 1))


@kernel
def sobol_pair(pix_key, sample_index, dim):
    """Dimensions dim and dim + 1 (dim even: one pair) of sample sample_index: the two values of
    sobol_dim, bit for bit, with the pair's shuffled index and key computed once."""
    shuffled, pair_key = _pair_keys(pix_key, sample_index, dim >> 1)
    return (_to_unit(_coordinate(shuffled, pair_key, 0)),
            _to_unit(_coordinate(shuffled, pair_key, 1)))
