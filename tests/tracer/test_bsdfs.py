"""Unit tests of the microfacet BSDFs (tracer/kernels/bsdfs): equal to Mitsuba 3's eval and
pdf (a table it wrote, tests/data/make_bsdf_table.py), reciprocal, energy-conserving, pdfs that
integrate to what the sampler produces, and sampled directions distributed as the pdf says
(chi-square, as Mitsuba's test_chi2)."""
import math
from pathlib import Path

import numpy as np
import pytest
from numba import njit
from scipy import stats

from tracer.kernels.bsdfs.conductor import conductor_eval, conductor_sample, fresnel_conductor
from tracer.kernels.bsdfs.dielectric import dielectric_eval, dielectric_sample

TABLE = Path(__file__).resolve().parents[1] / "data" / "bsdf_mitsuba_table.npz"
GOLD = ((0.143036, 0.375307, 1.44205), (3.983, 2.38556, 1.60336))
WHITE = ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))  # Mitsuba's "none": F = 1
N_COS, N_PHI = 16, 16


@njit(cache=False)
def _conductor_many(alpha, eta, k, wo, wis):
    f = np.empty((wis.shape[0], 3))
    pdf = np.empty(wis.shape[0])
    for i in range(wis.shape[0]):
        v, p = conductor_eval(alpha, eta, k, (wo[0], wo[1], wo[2]), (wis[i, 0], wis[i, 1], wis[i, 2]))
        f[i, 0], f[i, 1], f[i, 2] = v
        pdf[i] = p
    return f, pdf


@njit(cache=False)
def _dielectric_many(alpha, eta, wo, wis):
    f = np.empty(wis.shape[0])
    pdf = np.empty(wis.shape[0])
    for i in range(wis.shape[0]):
        f[i], pdf[i] = dielectric_eval(alpha, eta, (wo[0], wo[1], wo[2]), (wis[i, 0], wis[i, 1], wis[i, 2]))
    return f, pdf


@njit(cache=False)
def _sample_many(kind, alpha, eta, wo, u):
    """Sampled (wi, weight[:, 0], pdf) for rows of u; kind 0 conductor (white), 1 dielectric."""
    n = u.shape[0]
    wi = np.empty((n, 3))
    weight = np.empty(n)
    pdf = np.empty(n)
    o = (wo[0], wo[1], wo[2])
    for i in range(n):
        if kind == 0:
            d, w, p = conductor_sample(alpha, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), o, u[i, 0], u[i, 1])
            weight[i] = w[0]
        else:
            d, w, p, _ = dielectric_sample(alpha, eta, o, u[i, 0], u[i, 1], u[i, 2])
            weight[i] = w
        wi[i, 0], wi[i, 1], wi[i, 2] = d
        pdf[i] = p
    return wi, weight, pdf


def _dir(cos_theta, phi=0.3):
    s = math.sqrt(max(0.0, 1.0 - cos_theta * cos_theta))
    return np.array([s * math.cos(phi), s * math.sin(phi), cos_theta])


def _sphere_grid(n_cos, n_phi, lo=-1.0):
    """Midpoints of an equal-area (cos theta, phi) grid on the sphere (or on z > lo), and the
    solid angle of each cell."""
    c = lo + (np.arange(n_cos) + 0.5) * (1.0 - lo) / n_cos
    p = (np.arange(n_phi) + 0.5) * 2 * math.pi / n_phi
    cc, pp = np.meshgrid(c, p, indexing="ij")
    s = np.sqrt(1 - cc ** 2)
    dirs = np.stack([s * np.cos(pp), s * np.sin(pp), cc], -1).reshape(-1, 3)
    return dirs, (1.0 - lo) * 2 * math.pi / (n_cos * n_phi)


def _eval(kind, alpha, eta, wo, wis):
    if kind == 0:
        f, pdf = _conductor_many(alpha, *WHITE, wo, wis)
        return f[:, 0], pdf
    return _dielectric_many(alpha, eta, wo, wis)


CASES = [(0, 0.3, 1.0, 0.8), (0, 0.8, 1.0, 0.2), (0, 1.0, 1.0, 0.95),
         (1, 0.3, 1.5, 0.7), (1, 0.6, 1.5, 0.15), (1, 0.4, 1 / 1.5, 0.9), (1, 0.4, 1 / 1.5, 0.3),
         (1, 1.0, 3.0, 0.5)]


def test_conductor_equals_mitsuba():
    rows = np.load(TABLE)["conductor"]
    for r in rows:
        eta, k = tuple(r[1:4]), tuple(r[4:7])
        f, pdf = _conductor_many(r[0], eta, k, r[7:10].copy(), r[10:13].reshape(1, 3).copy())
        np.testing.assert_allclose(f[0], r[13:16], rtol=5e-3, atol=1e-5)
        np.testing.assert_allclose(pdf[0], r[16], rtol=5e-3, atol=1e-5)


def test_rough_dielectric_equals_mitsuba():
    rows = np.load(TABLE)["dielectric"]
    assert np.count_nonzero(rows[:, 8] > 0) > len(rows) // 2  # the table tests non-zero values
    for r in rows:
        wo, wi, eta = r[2:5], r[5:8], r[1]
        if wo[2] < 0:  # arriving from inside: our frame puts the arriving side on +z
            wo, wi, eta = -wo, -wi, 1.0 / eta
        f, pdf = _dielectric_many(r[0], eta, wo.copy(), wi.reshape(1, 3).copy())
        np.testing.assert_allclose(f[0], r[8], rtol=5e-3, atol=1e-5)
        np.testing.assert_allclose(pdf[0], r[9], rtol=5e-3, atol=1e-5)


def test_smooth_conductor_fresnel_limits():
    # Normal incidence: |(n - 1) / (n + 1)|^2 for n = eta + i k; grazing: 1.
    for eta, k in zip(*GOLD):
        assert fresnel_conductor(1.0, eta, k) == pytest.approx(((eta - 1) ** 2 + k ** 2) / ((eta + 1) ** 2 + k ** 2))
        assert fresnel_conductor(0.0, eta, k) == pytest.approx(1.0)
    # k = 0 is a dielectric: matches the dielectric Fresnel term.
    from tracer.kernels.bsdf import fresnel_exact
    for c in (0.1, 0.5, 0.9):
        assert fresnel_conductor(c, 1.5, 0.0) == pytest.approx(fresnel_exact(c, 1 / 1.5)[0], rel=1e-9)


def test_reciprocity():
    rng = np.random.default_rng(3)
    for _ in range(200):
        alpha = rng.uniform(0.05, 1.0)
        a, b = rng.normal(size=(2, 3))
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        a[2], b[2] = abs(a[2]), abs(b[2])
        f_ab = _conductor_many(alpha, *GOLD, a, b.reshape(1, 3))[0][0] / b[2]
        f_ba = _conductor_many(alpha, *GOLD, b, a.reshape(1, 3))[0][0] / a[2]
        np.testing.assert_allclose(f_ab, f_ba, rtol=1e-9, atol=1e-300)
        # Dielectric, b below: f(a, b) / n_a^2 = f(b, a) / n_b^2 (radiance transport).
        eta = rng.choice([1.5, 1 / 1.5, 1.01, 10.0])
        b[2] = -b[2]
        f_ab = _dielectric_many(alpha, eta, a, b.reshape(1, 3))[0][0] / abs(b[2])
        f_ba = _dielectric_many(alpha, 1 / eta, -b, (-a).reshape(1, 3))[0][0] / abs(a[2])
        np.testing.assert_allclose(f_ab, f_ba / eta ** 2, rtol=1e-8, atol=1e-300)


@pytest.mark.parametrize("kind,alpha,eta,cos_o", CASES)
def test_energy_and_pdf_integral(kind, alpha, eta, cos_o):
    """The directional albedo is <= 1 and equals the sampler's mean weight; the pdf integrates
    to the fraction of samples the sampler returns (those it drops have weight 0). Refraction
    carries radiance, scaled by 1 / eta^2: energy is the albedo with that scale undone."""
    wo = _dir(cos_o)
    dirs, dw = _sphere_grid(1024, 512)
    f, pdf = _eval(kind, alpha, eta, wo, dirs)
    albedo, mass = f.sum() * dw, pdf.sum() * dw
    energy = np.sum(f * np.where(dirs[:, 2] < 0, eta ** 2, 1.0)) * dw
    wi, weight, p = _sample_many(kind, alpha, eta, wo, np.random.default_rng(5).random((200_000, 3)))
    valid = weight > 0
    assert energy <= 1.0 + 1e-3
    assert mass <= 1.0 + 1e-3
    assert mass == pytest.approx(valid.mean(), abs=4e-3)
    assert albedo == pytest.approx(weight.mean(), abs=4e-3 + 4 * weight.std() / math.sqrt(len(weight)))


@pytest.mark.parametrize("kind,alpha,eta,cos_o", CASES)
def test_sampled_directions_follow_the_pdf(kind, alpha, eta, cos_o):
    wo = _dir(cos_o)
    n = 200_000
    wi, weight, _ = _sample_many(kind, alpha, eta, wo, np.random.default_rng(11).random((n, 3)))
    wi = wi[weight > 0]
    # Bins in (cos theta, phi); the expected mass of each by a fine quadrature of the pdf.
    sub = 24
    dirs, dw = _sphere_grid(N_COS * sub, N_PHI * sub)
    _, pdf = _eval(kind, alpha, eta, wo, dirs)
    expected = pdf.reshape(N_COS, sub, N_PHI, sub).sum(axis=(1, 3)).ravel() * dw * n
    cos = np.clip(wi[:, 2], -1, 1 - 1e-12)
    phi = np.mod(np.arctan2(wi[:, 1], wi[:, 0]), 2 * math.pi)
    observed, _, _ = np.histogram2d(cos, phi, bins=[N_COS, N_PHI], range=[[-1, 1], [0, 2 * math.pi]])
    observed = observed.ravel()
    keep = expected > 5.0
    assert observed[~keep].sum() <= max(10.0, 3 * expected[~keep].sum() + 10)
    o, e = observed[keep], expected[keep]
    e = e * o.sum() / e.sum()
    p = stats.chisquare(o, e).pvalue
    assert p > 1e-3, p


def test_chi2_rejects_a_wrong_roughness():
    """The chi-square test has power: samples of alpha 0.3 against the pdf of alpha 0.33."""
    wo = _dir(0.8)
    n = 200_000
    wi, weight, _ = _sample_many(0, 0.3, 1.0, wo, np.random.default_rng(11).random((n, 3)))
    wi = wi[weight > 0]
    sub = 24
    dirs, dw = _sphere_grid(N_COS * sub, N_PHI * sub)
    _, pdf = _eval(0, 0.33, 1.0, wo, dirs)
    expected = pdf.reshape(N_COS, sub, N_PHI, sub).sum(axis=(1, 3)).ravel() * dw * n
    observed, _, _ = np.histogram2d(wi[:, 2], np.mod(np.arctan2(wi[:, 1], wi[:, 0]), 2 * math.pi),
                                    bins=[N_COS, N_PHI], range=[[-1, 1], [0, 2 * math.pi]])
    keep = expected > 5.0
    o, e = observed.ravel()[keep], expected[keep]
    assert stats.chisquare(o, e * o.sum() / e.sum()).pvalue < 1e-6


def test_total_internal_reflection_inside_rough_glass():
    """From inside glass (eta = 1/1.5) at grazing incidence most facets reflect totally: few
    refracted samples, reflected weights <= 1, refracted ones <= n^2 (radiance leaving glass),
    and nothing non-finite."""
    wo = _dir(0.05)
    wi, weight, pdf = _sample_many(1, 0.1, 1 / 1.5, wo, np.random.default_rng(2).random((50_000, 3)))
    assert np.isfinite(wi).all() and np.isfinite(weight).all() and np.isfinite(pdf).all()
    assert (weight[wi[:, 2] > 0] <= 1.0 + 1e-12).all()
    assert (weight <= 1.5 ** 2 + 1e-12).all()
    assert np.mean(wi[weight > 0, 2] < 0) < 0.05


@pytest.mark.parametrize("alpha", [1e-4, 1.0])
@pytest.mark.parametrize("cos_o", [1.0, 1e-6, 0.5])
def test_extreme_roughness_and_grazing_stay_finite(alpha, cos_o):
    for kind, eta in ((0, 1.0), (1, 1.5), (1, 1 / 1.5), (1, 1.0001), (1, 10.0)):
        wo = _dir(cos_o)
        wi, weight, pdf = _sample_many(kind, alpha, eta, wo, np.random.default_rng(1).random((20_000, 3)))
        assert np.isfinite(wi).all() and np.isfinite(weight).all() and np.isfinite(pdf).all()
        assert (weight >= 0).all() and (weight <= max(1.0, 1 / eta ** 2) + 1e-9).all()
        f, p = _eval(kind, alpha, eta, wo, wi)
        assert np.isfinite(f).all() and np.isfinite(p).all()
