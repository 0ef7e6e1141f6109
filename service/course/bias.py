"""Bias told from noise: a student's own render against paintfarm's reference of the same scene.

A Monte Carlo render differs from the reference by noise (which shrinks with spp) and, if the
renderer is wrong, by bias (which does not). FLIP or relMSE cannot tell these apart: a correct
4 spp render scores worse than a biased 256 spp one. So the image is cut into blocks of
BIAS_BLOCK_PX x BIAS_BLOCK_PX pixels and each block's mean difference to the reference, per
colour channel, is tested against the noise both images carry: Welch's unequal-variance t-test
(as Nori's `ttest` scenes test a BSDF against its reference, here the two "samples" are the
block's pixels of the student's image and of the reference).

- The reference's noise is known: the film's per-pixel variance of the mean.
- The student's noise is a provided per-pixel variance image (variance of the mean) when the
  submission has one, else it is estimated from the image itself: the within-block spread of the
  residual (student - reference), less the reference's part. The reference removes the image's
  structure, so edges and texture are not mistaken for noise (neighbouring-pixel differences
  would count every edge as noise and miss bias near edges); under "no bias" the residual's
  within-block spread is exactly the two images' noise.
- Many blocks x 3 channels are many tests: at 5% each, a correct 64x64 render would fail one
  of 192 tests almost surely. The p-values are corrected by Benjamini-Hochberg at
  BIAS_FALSE_ALARM (the false discovery rate). Why BH and not Bonferroni: the verdict is "fail
  when any block is rejected", and when the render is correct (every null true) BH rejects
  anything with probability at most BIAS_FALSE_ALARM, exactly Bonferroni's guarantee, so a
  correct render fails no more often; but a wrong renderer's bias is usually spread over many
  blocks, and there BH rejects far more of them (a fuller bias map, fewer missed bugs).
- A block whose two images are identical (black background, both 0) has no noise and no
  difference: it is no test at all (p = 1).

The verdict: unbiased (pass) when no block is rejected. The map: the student's image in grey,
blocks too bright tinted red and too dark blue, by how strongly they are rejected.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from service.config import (BIAS_BLOCK_PX, BIAS_FALSE_ALARM, BIAS_MIN_REFERENCE_DOF,
                            BIAS_NOISE_POOL_BLOCKS, BIAS_VARIANCE_FLOOR)


@dataclass(frozen=True)
class BiasResult:
    #: True when no block is rejected: the differences are explained by noise.
    unbiased: bool
    #: Blocks (of all tested) with at least one channel rejected.
    biased_blocks: int
    blocks: int
    #: The smallest corrected p-value (BH-adjusted), 1.0 when nothing was tested.
    min_p: float
    #: Mean signed relative difference over the rejected blocks (how far off the bias is).
    bias_relative: float
    #: H x W x 3 uint8: the student's image in grey, biased blocks tinted.
    bias_map: np.ndarray
    #: per block (rows, cols): -1 too dark, 0 consistent, +1 too bright.
    block_sign: np.ndarray
    #: Whose noise was used: "provided variance" or "estimated from the image".
    noise: str
    block_px: int

    def summary(self) -> str:
        verdict = ("consistent with the reference: the differences are noise" if self.unbiased
                   else f"biased: {self.biased_blocks} of {self.blocks} blocks differ from the "
                        f"reference by more than their noise (mean relative difference "
                        f"{self.bias_relative:+.1%})")
        return (f"{verdict}; Welch's t-test per {self.block_px}x{self.block_px} block and channel, "
                f"Benjamini-Hochberg at {BIAS_FALSE_ALARM:g} (smallest adjusted p {self.min_p:.3g}); "
                f"student's noise {self.noise}")


def _blocks(a: np.ndarray, px: int) -> np.ndarray:
    """(rows, cols, px*px, 3) of the whole blocks of an H x W x 3 array (a ragged edge is cut)."""
    h, w = a.shape[0] // px * px, a.shape[1] // px * px
    a = a[:h, :w]
    return a.reshape(h // px, px, w // px, px, 3).transpose(0, 2, 1, 3, 4).reshape(
        h // px, w // px, px * px, 3)


def _pool(a: np.ndarray) -> np.ndarray:
    """Each block's value averaged with its neighbours (BIAS_NOISE_POOL_BLOCKS blocks a side,
    clipped at the image's edge): (rows, cols, 3) -> (rows, cols, 3)."""
    k = BIAS_NOISE_POOL_BLOCKS // 2
    rows, cols = a.shape[:2]
    out = np.empty_like(a)
    for i in range(rows):
        for j in range(cols):
            out[i, j] = a[max(0, i - k):i + k + 1, max(0, j - k):j + k + 1].mean(axis=(0, 1))
    return out


def _pooled_spread(diff: np.ndarray) -> tuple[np.ndarray, int]:
    """The residual's per-pixel variance around each block's own mean, pooled over the
    neighbouring blocks, and about how many pixels it rests on. Pooled, not per block: with
    fireflies (a skewed distribution) a block without one has both a low mean and a low spread,
    and its own spread would make a correct 4 spp render look biased; its neighbours' spread
    carries the fireflies it happened to miss."""
    n = diff.shape[2]
    if n < 2:
        return np.zeros(diff.shape[:2] + (3,)), 1
    own = diff.var(axis=2, ddof=1)
    pooled = _pool(own)
    size = min(BIAS_NOISE_POOL_BLOCKS, diff.shape[0]) * min(BIAS_NOISE_POOL_BLOCKS, diff.shape[1])
    return pooled, n * size


def benjamini_hochberg(p: np.ndarray) -> np.ndarray:
    """BH-adjusted p-values (reject where adjusted <= the FDR level), any shape."""
    flat = p.ravel()
    m = flat.size
    if m == 0:
        return p.copy()
    order = np.argsort(flat)
    ranked = flat[order] * m / np.arange(1, m + 1)
    adjusted = np.minimum.accumulate(ranked[::-1])[::-1]
    out = np.empty_like(flat)
    out[order] = np.minimum(adjusted, 1.0)
    return out.reshape(p.shape)


def bias_test(image: np.ndarray, reference: np.ndarray, reference_variance: np.ndarray,
              image_variance: np.ndarray | None = None, *, reference_dof: float | None = None,
              block_px: int = BIAS_BLOCK_PX, alpha: float = BIAS_FALSE_ALARM) -> BiasResult:
    """Is image (H x W x 3 linear) the reference's expected value plus noise?

    reference_variance: the reference's per-pixel variance of the mean (H x W x 3).
    image_variance: the student's, if known; else estimated (module docstring).
    reference_dof: degrees of freedom of a block's reference variance (pixels x (spp - 1) for
    independent samples; about the block's pixel count for the film's two-halves estimate of QMC
    samplers); default BIAS_MIN_REFERENCE_DOF."""
    image = np.asarray(image, np.float64)
    reference = np.asarray(reference, np.float64)
    reference_variance = np.maximum(np.asarray(reference_variance, np.float64), 0.0)
    if image.shape != reference.shape or reference_variance.shape != reference.shape:
        raise ValueError(f"image: shape {image.shape} differs from the reference's "
                         f"{reference.shape} (or its variance's {reference_variance.shape})")
    px = max(1, min(block_px, image.shape[0], image.shape[1]))
    s, r, vr = _blocks(image, px), _blocks(reference, px), _blocks(reference_variance, px)
    n = s.shape[2]
    diff = s - r
    d_mean = diff.mean(axis=2)                                   # (rows, cols, 3)
    vr_mean = vr.mean(axis=2)                                    # mean per-pixel variance
    if image_variance is not None:
        vs_mean = _blocks(np.maximum(np.asarray(image_variance, np.float64), 0.0), px).mean(axis=2)
        dof_s = np.full(d_mean.shape, np.inf)
        noise = "from the provided variance image"
    else:
        spread, pooled = _pooled_spread(diff)
        vs_mean = np.maximum(spread - _pool(vr_mean), BIAS_VARIANCE_FLOOR * spread)
        dof_s = np.full(d_mean.shape, float(max(pooled - 1, 1)))
        noise = "estimated from the image (residual spread within each block)"
    dof_r = float(reference_dof) if reference_dof else BIAS_MIN_REFERENCE_DOF
    se2_s, se2_r = vs_mean / n, vr_mean / n
    se2 = se2_s + se2_r
    tested = se2 > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(tested, d_mean / np.sqrt(se2), 0.0)
        dof = np.where(tested, se2 ** 2 / (se2_s ** 2 / dof_s + se2_r ** 2 / dof_r), 1.0)
    dof = np.nan_to_num(dof, nan=1.0, posinf=1e9)
    # Imported here, not at the top: scipy.stats costs about a second to import, and every
    # `paintfarm serve` imports this module (the batch watcher) whether it grades or not.
    from scipy import stats

    p = np.where(tested, 2.0 * stats.t.sf(np.abs(t), np.maximum(dof, 1.0)), 1.0)
    # An exact difference with no noise at all (identical except a block): biased for sure.
    exact = ~tested & (np.abs(d_mean) > 0)
    p = np.where(exact, 0.0, p)
    adjusted = benjamini_hochberg(p)
    rejected = adjusted <= alpha                                 # (rows, cols, 3)
    block_rej = rejected.any(axis=2)
    signal = np.maximum(r.mean(axis=2), 1e-12)
    rel = np.where(rejected, d_mean / signal, 0.0)
    rel_mean = float(rel[rejected].mean()) if rejected.any() else 0.0
    sign_sum = np.where(rejected, np.sign(d_mean), 0.0).sum(axis=2)
    block_sign = np.where(block_rej, np.where(sign_sum >= 0, 1, -1), 0).astype(np.int8)
    strength = np.clip(-np.log10(np.maximum(adjusted.min(axis=2), 1e-12)) / 6.0, 0.25, 1.0)
    return BiasResult(unbiased=not bool(block_rej.any()), biased_blocks=int(block_rej.sum()),
                      blocks=int(block_rej.size), min_p=float(adjusted.min()) if adjusted.size
                      else 1.0, bias_relative=rel_mean,
                      bias_map=_map(image, block_sign, np.where(block_rej, strength, 0.0), px),
                      block_sign=block_sign, noise=noise, block_px=px)


def _map(image: np.ndarray, sign: np.ndarray, strength: np.ndarray, px: int) -> np.ndarray:
    """The student's image as grey display values with rejected blocks tinted (red: too
    bright, blue: too dark)."""
    from tracer import to_display
    grey = to_display(np.asarray(image, np.float32)).astype(np.float64).mean(axis=2) / 255.0
    out = np.repeat(grey[:, :, None] * 0.6 + 0.2, 3, axis=2)
    rows, cols = sign.shape
    tint = {1: np.array([1.0, 0.1, 0.1]), -1: np.array([0.1, 0.3, 1.0])}
    for i in range(rows):
        for j in range(cols):
            if sign[i, j]:
                k = strength[i, j]
                block = out[i * px:(i + 1) * px, j * px:(j + 1) * px]
                block[:] = block * (1 - k) + tint[int(sign[i, j])] * k
    return np.round(np.clip(out, 0, 1) * 255).astype(np.uint8)
