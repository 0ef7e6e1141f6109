"""Chi-square tests of the sampling routines and checks of the sample generators."""
import math

import numpy as np
import pytest
from scipy import stats

from tracer.kernels import codes
from tracer.kernels.bsdf import sample_diffuse
from tracer.kernels.lights import cone_one_minus_cos, sample_cone
from tracer.kernels.sampling import pixel_key, radical_inverse, sample_dim, sample_key, seed_key

N_THETA, N_PHI = 10, 20


def _chi2_hemisphere(directions, pdf_cos):
    """Chi-square of directions (z up) binned in (cos theta, phi) against the density."""
    cos = directions[:, 2]
    phi = np.mod(np.arctan2(directions[:, 1], directions[:, 0]), 2 * math.pi)
    observed, _, _ = np.histogram2d(cos, phi, bins=[N_THETA, N_PHI], range=[[0, 1], [0, 2 * math.pi]])
    edges = np.linspace(0, 1, N_THETA + 1)
    # Integrate the density over each bin: d omega = d(cos) d phi.
    mass = np.array([pdf_cos(edges[i], edges[i + 1]) for i in range(N_THETA)]) * (2 * math.pi / N_PHI)
    expected = np.repeat(mass[:, None], N_PHI, axis=1) * len(directions)
    return stats.chisquare(observed.ravel(), expected.ravel())


def _sample(mode, n=200_000, seed=1):
    rng = np.random.default_rng(seed)
    u = rng.random((n, 2))
    out = np.empty((n, 3))
    weights = np.empty(n)
    for k in range(n):
        d, w, pdf, cos = sample_diffuse((0.0, 0.0, 1.0), u[k, 0], u[k, 1], mode)
        out[k] = d
        weights[k] = w * pdf
    return out, weights


def test_cosine_hemisphere_chi2():
    dirs, wp = _sample(codes.DIFFUSE_COSINE)
    # pdf = cos/pi: integral over cos in [a, b] of c/pi dc = (b^2 - a^2) / (2 pi)
    result = _chi2_hemisphere(dirs, lambda a, b: (b * b - a * a) / (2 * math.pi))
    assert result.pvalue > 1e-3, result
    # weight * pdf = f * cos = cos / pi (for unit albedo): the weight is exact.
    np.testing.assert_allclose(wp, dirs[:, 2] / math.pi, rtol=1e-12)


def test_uniform_hemisphere_chi2():
    dirs, wp = _sample(codes.DIFFUSE_UNIFORM)
    result = _chi2_hemisphere(dirs, lambda a, b: (b - a) / (2 * math.pi))
    assert result.pvalue > 1e-3, result
    np.testing.assert_allclose(wp, dirs[:, 2] / math.pi, rtol=1e-12)


def test_wrong_density_is_rejected():
    # The test has power: cosine samples are not uniform.
    dirs, _ = _sample(codes.DIFFUSE_COSINE, n=50_000)
    assert _chi2_hemisphere(dirs, lambda a, b: (b - a) / (2 * math.pi)).pvalue < 1e-6


def test_sampled_directions_are_unit_and_on_the_hemisphere_of_any_normal():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        d, _, _, cos = sample_diffuse(tuple(n), rng.random(), rng.random(), codes.DIFFUSE_COSINE)
        assert abs(np.linalg.norm(d) - 1.0) < 1e-12
        assert np.dot(d, n) == pytest.approx(cos, abs=1e-12)
        assert cos >= 0.0


def test_cone_sampling_chi2():
    sin2 = 0.3
    omc = cone_one_minus_cos(sin2)
    rng = np.random.default_rng(5)
    n = 100_000
    cos = np.empty(n)
    for k in range(n):
        d = sample_cone((0.0, 0.0, 1.0), omc, rng.random(), rng.random())
        cos[k] = d[2]
    lo = 1.0 - omc
    observed, edges = np.histogram(cos, bins=20, range=(lo, 1.0))
    assert stats.chisquare(observed, np.full(20, n / 20)).pvalue > 1e-3
    assert cone_one_minus_cos(1e-30) == pytest.approx(0.5e-30, rel=1e-12)


def test_radical_inverse_exact_and_in_range():
    assert radical_inverse(2, 1) == 0.5
    assert radical_inverse(2, 3) == 0.75
    assert radical_inverse(3, 1) == pytest.approx(1 / 3)
    assert radical_inverse(3, 5) == pytest.approx(2 / 3 + 1 / 9)
    for base in (2, 3, 5, 1619):
        for index in (2**23, 2**32 - 1, 2**32, 2**40 + 12345):
            assert 0.0 <= radical_inverse(base, index) < 1.0


def _keys(seed, pixel, sample):
    """Numba returns uint64 as a Python int; keep the type for the next call."""
    pk = np.uint64(pixel_key(np.uint64(seed_key(seed)), pixel))
    return pk, np.uint64(sample_key(pk, sample))


@pytest.mark.parametrize("sampler", [codes.SAMPLER_RANDOM, codes.SAMPLER_HALTON, codes.SAMPLER_SOBOL])
def test_samplers_uniform_in_every_dimension(sampler):
    # Over pixels, any one sample of any dimension is uniform: what makes the estimate unbiased.
    n = 4096
    for dim in (0, 1, 2, 9, 40, 255, 300):
        for s in (0, 1, 7, 2**31 + 5):
            u = np.array([sample_dim(sampler, *_keys(7, p, s), s, dim) for p in range(n)])
            assert u.min() >= 0.0 and u.max() < 1.0
            assert stats.kstest(u, "uniform").pvalue > 1e-4, (dim, s)


def test_random_sampler_uniform_within_a_pixel():
    n = 4096
    for dim in (0, 5, 300):
        u = np.array([sample_dim(codes.SAMPLER_RANDOM, *_keys(7, 3, s), s, dim) for s in range(n)])
        assert stats.kstest(u, "uniform").pvalue > 1e-4


def test_halton_stratifies_within_a_pixel():
    # Each half of the samples is a rotated Halton sequence: 2 * 3^4 samples of dimension 1
    # (base 3) put exactly 2 samples in each of 81 strata of [0, 1).
    n = 2 * 81
    u = np.array([sample_dim(codes.SAMPLER_HALTON, *_keys(7, 3, s), s, 1) for s in range(n)])
    for half in (u[0::2], u[1::2]):
        shift = half[0]  # index 0 maps to the rotation itself
        strata = np.floor(np.mod(half - shift, 1.0) * 81 + 1e-9).astype(int)
        assert sorted(strata) == list(range(81))


def test_samples_depend_only_on_seed_pixel_index_dimension():
    a = sample_dim(codes.SAMPLER_RANDOM, *_keys(1, 5, 9), 9, 3)
    b = sample_dim(codes.SAMPLER_RANDOM, *_keys(1, 5, 9), 9, 3)
    c = sample_dim(codes.SAMPLER_RANDOM, *_keys(2, 5, 9), 9, 3)
    d = sample_dim(codes.SAMPLER_RANDOM, *_keys(1, 6, 9), 9, 3)
    e = sample_dim(codes.SAMPLER_RANDOM, *_keys(1, 5, 9), 9, 4)
    assert a == b and len({a, c, d, e}) == 4


def test_python_and_kernel_seed_hash_agree():
    from tracer.compile import seed_key as python_seed_key
    for seed in (0, 1, 12345, 2**63 - 1):
        assert python_seed_key(seed) == int(seed_key(seed))
