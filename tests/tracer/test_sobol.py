"""The default sampler: Owen-scrambled Sobol' padded by dimension pairs (tracer/kernels/sobol.py).

What is checked: the unscrambled points are Sobol's (against scipy); every pair of every pixel,
and every half of its samples, is a (0, k, 2)-net for every prefix of 2^k samples (stratified and
progressive); over pixels each sample is uniform in each pair (unbiased); distinct pairs do not
correlate (Halton's failure); low discrepancy against random points."""
import numpy as np
import pytest
from scipy import stats
from scipy.stats import qmc

from tracer.kernels import codes
from tracer.kernels.sampling import pixel_key, sample_dim, sample_key, seed_key
from tracer.kernels.sobol import sobol_dim, sobol_points


def _pix(seed, pixel):
    return np.uint64(pixel_key(np.uint64(seed_key(seed)), pixel))


def _points(pk, pair, samples):
    """(n, 2) values of dimensions 2 pair, 2 pair + 1 for the given sample indices."""
    return np.array([[sobol_dim(pk, s, 2 * pair), sobol_dim(pk, s, 2 * pair + 1)] for s in samples])


def _is_net(points):
    """Whether n = 2^k points have exactly one point in every elementary interval of volume 1/n
    (every 2^a x 2^(k-a) grid): a (0, k, 2)-net in base 2."""
    n = len(points)
    k = n.bit_length() - 1
    assert n == 1 << k
    for a in range(k + 1):
        cells = np.floor(points[:, 0] * 2**a).astype(np.int64) * 2**(k - a) + \
            np.floor(points[:, 1] * 2**(k - a)).astype(np.int64)
        if len(np.unique(cells)) != n:
            return False
    return True


def test_unscrambled_points_are_sobols():
    # scipy enumerates Sobol' in Gray-code order: its point i is ours at index i ^ (i >> 1).
    expected = qmc.Sobol(d=2, scramble=False).random(1024)
    ours = np.array([[v / 2.0**64 for v in sobol_points(np.uint64(i ^ (i >> 1)))]
                     for i in range(1024)])
    assert np.array_equal(ours, expected)


@pytest.mark.parametrize("pair", [0, 1, 3, 40, 500])
def test_every_prefix_of_each_half_is_a_net(pair):
    for pixel in (0, 12345):
        pk = _pix(7, pixel)
        for half in (0, 1):
            samples = 2 * np.arange(256) + half
            pts = _points(pk, pair, samples)
            for k in range(1, 9):
                assert _is_net(pts[:2**k]), (pixel, half, k)
            # Progressive: a prefix of 48 samples is a net of 32 followed by a net of 16.
            assert _is_net(pts[32:48]) and _is_net(pts[64:128])
    # The power of the check: random points are not nets.
    assert not _is_net(np.random.default_rng(1).random((64, 2)))


def test_in_range_at_any_sample_index():
    pk = _pix(1, 2)
    for s in (0, 1, 2**32 - 1, 2**32, 2**53 + 1, 2**62, 2**63 - 1):
        for dim in (0, 1, 2, 3, 511):
            assert 0.0 <= sobol_dim(pk, s, dim) < 1.0


def test_halves_are_scrambled_independently():
    pk = _pix(3, 99)
    even, odd = _points(pk, 0, range(0, 64, 2)), _points(pk, 0, range(1, 64, 2))
    assert not np.array_equal(np.sort(even, axis=0), np.sort(odd, axis=0))
    assert not _is_net(np.concatenate([even[:16], odd[:16]]))  # two nets, not one


@pytest.mark.parametrize("pair", [0, 4, 300])
@pytest.mark.parametrize("sample", [0, 1, 77, 2**40 + 3])
def test_uniform_over_pixels_in_every_pair(pair, sample):
    # Unbiasedness: over pixels, any one sample is uniform on the square of each pair.
    pts = np.array([[sobol_dim(_pix(11, p), sample, 2 * pair), sobol_dim(_pix(11, p), sample, 2 * pair + 1)]
                    for p in range(4096)])
    assert pts.min() >= 0.0 and pts.max() < 1.0
    observed, _, _ = np.histogram2d(pts[:, 0], pts[:, 1], bins=8, range=[[0, 1], [0, 1]])
    assert stats.chisquare(observed.ravel()).pvalue > 1e-4


def test_pairs_do_not_correlate():
    # Within one pixel, dimension 0 against dimensions of other pairs: |r| ~ 1/sqrt(n).
    n = 1024
    pk = _pix(5, 17)
    x = np.array([sobol_dim(pk, s, 0) for s in range(n)])
    for dim in (2, 3, 4, 9, 60, 301):
        y = np.array([sobol_dim(pk, s, dim) for s in range(n)])
        assert abs(np.corrcoef(x, y)[0, 1]) < 4.5 / np.sqrt(n), dim
    # The same check catches Halton's windowing in neighbouring high prime bases.
    keys = (pk, np.uint64(sample_key(pk, 0)))
    h = [np.array([sample_dim(codes.SAMPLER_HALTON, keys[0], keys[1], s, d) for s in range(n)])
         for d in (100, 101)]
    assert abs(np.corrcoef(h[0], h[1])[0, 1]) > 3 * 4.5 / np.sqrt(n)


def test_lower_discrepancy_than_random():
    n = 256
    pk = _pix(2, 4)
    ours = [qmc.discrepancy(_points(pk, pair, range(0, 2 * n, 2))) for pair in (0, 7)]
    both_halves = qmc.discrepancy(_points(pk, 0, range(2 * n)))
    rng = np.random.default_rng(0)
    random = np.median([qmc.discrepancy(rng.random((n, 2))) for _ in range(20)])
    assert max(ours) < 0.1 * random
    assert both_halves < 0.1 * random
