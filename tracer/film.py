"""The film: per-pixel running sums for the whole image, the mean image, and error estimates."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import constants as C
from .durable import write_durably
from .tiles import Rect, TileResult, TileState


@dataclass
class Film:
    width: int
    height: int
    state: TileState = None
    rays: int = 0
    invalid: int = 0
    invalid_samples: list = field(default_factory=list)
    #: Samples per pixel and passes taken so far (kept with the sums, so that a record and its
    #: film can never disagree about how far a render got). spp_done is the sum of the passes'
    #: nominal spp: with adaptive sampling the spp of a uniform render of the same ray cost
    #: (pixels differ; mean_spp and taken say how many each took).
    spp_done: int = 0
    passes_done: int = 0
    #: (height, width) samples taken per pixel: its sample indices [0, taken) are in the sums,
    #: valid or not (state.count counts only the valid ones). The next pass continues from here.
    taken: np.ndarray = None
    #: (height, width) rays per sample of each pixel's last pass (its block's ray count spread
    #: over the block's pixels): the deterministic cost adaptive sampling weighs samples by.
    ray_cost: np.ndarray = None
    #: The adaptive allocation basis of the next pass (tracer.adaptive.read_plan, read from the
    #: film two passes back), kept so that a resumed render allocates as an unbroken one; None:
    #: uniform.
    plan: np.ndarray | None = None

    def __post_init__(self):
        if self.state is None:
            self.state = TileState.empty(self.width, self.height)
        if self.taken is None:
            # A film from before per-pixel counts took spp_done samples everywhere.
            self.taken = np.full((self.height, self.width), self.spp_done, dtype=np.int64)
        if self.ray_cost is None:
            self.ray_cost = np.zeros((self.height, self.width))

    @property
    def mean_spp(self) -> float:
        """Samples taken per pixel, averaged over the image."""
        return float(self.taken.mean())

    def tile_state(self, rect: Rect) -> TileState:
        """The running sums of rect, to continue in the next pass."""
        ys, xs = slice(rect.y0, rect.y0 + rect.h), slice(rect.x0, rect.x0 + rect.w)
        s = self.state
        return TileState(s.sum_a[ys, xs].copy(), s.sum_b[ys, xs].copy(), s.sum_sq[ys, xs].copy(),
                         s.count[ys, xs].copy())

    def store(self, result: TileResult) -> None:
        """Take a tile's continued sums (they replace the rectangle's) and its counters."""
        r = result.rect
        ys, xs = slice(r.y0, r.y0 + r.h), slice(r.x0, r.x0 + r.w)
        self.state.sum_a[ys, xs] = result.state.sum_a
        self.state.sum_b[ys, xs] = result.state.sum_b
        self.state.sum_sq[ys, xs] = result.state.sum_sq
        self.state.count[ys, xs] = result.state.count
        if result.taken is not None:
            self.taken[ys, xs] = result.taken
            self.ray_cost[ys, xs] = result.ray_cost
        else:
            self.taken[ys, xs] = result.sample_start + result.sample_count
            if result.sample_count:
                self.ray_cost[ys, xs] = result.rays / (result.sample_count * r.w * r.h)
        self.rays += result.rays
        self.invalid += result.invalid
        room = C.INVALID_RECORDS_PER_TILE - len(self.invalid_samples)
        self.invalid_samples.extend(result.invalid_samples[:max(room, 0)])

    @property
    def samples(self) -> int:
        return int(self.state.count.sum())

    def image(self) -> np.ndarray:
        """Mean linear radiance, (height, width, 3) float64; 0 where no sample landed."""
        n = np.maximum(self.state.count, 1)[..., None]
        return (self.state.sum_a + self.state.sum_b) / n

    def variance_of_mean(self, independent_samples: bool = True) -> np.ndarray:
        """Per-pixel, per-channel variance of the mean image.

        independent_samples: from the second moment (pseudo-random samples). Otherwise (Sobol',
        Halton, whose samples within a pixel are correlated) from the two independently
        randomised halves: Var[(A + B) / 2] ~ (A - B)^2 / 4, honest for any randomised QMC.
        """
        s = self.state
        n = s.count[..., None].astype(np.float64)
        if independent_samples:
            mean = (s.sum_a + s.sum_b) / np.maximum(n, 1)
            var = (s.sum_sq - n * mean * mean) / np.maximum(n - 1, 1)
            return np.where(n > 1, np.maximum(var, 0.0) / np.maximum(n, 1), np.inf)
        na = np.ceil(n / 2)
        nb = np.floor(n / 2)
        a = s.sum_a / np.maximum(na, 1)
        b = s.sum_b / np.maximum(nb, 1)
        return np.where(nb > 0, (a - b) ** 2 / 4.0, np.inf)

    def estimated_errors(self, independent_samples: bool = True) -> tuple[float, float]:
        """(relMSE, RMSE) of the current image estimated from its own variance (see constants),
        both from one variance computation: the service estimates them after every pass."""
        stand_in = robust_mean(self.image())
        var = self.variance_of_mean(independent_samples)
        relmse = float(np.mean(var / (stand_in * stand_in + C.RELMSE_EPSILON)))
        return relmse, float(np.sqrt(np.mean(var)))

    def estimated_relmse(self, independent_samples: bool = True) -> float:
        return self.estimated_errors(independent_samples)[0]

    # --- persistence -------------------------------------------------------------------------
    def save(self, path: str | Path) -> str:
        """Write the film atomically and durably (tracer.durable); its file's SHA-256."""
        s = self.state

        def write(tmp: Path) -> None:
            np.savez(tmp, sum_a=s.sum_a, sum_b=s.sum_b, sum_sq=s.sum_sq, count=s.count,
                     counters=np.array([self.width, self.height, self.rays, self.invalid,
                                        self.spp_done, self.passes_done]),
                     invalid_samples=np.array(self.invalid_samples, dtype=np.int64).reshape(-1, 3),
                     taken=self.taken, ray_cost=self.ray_cost,
                     **({} if self.plan is None else {"plan": self.plan}))

        return write_durably(path, write)

    @classmethod
    def load(cls, path: str | Path) -> "Film":
        with np.load(path) as z:
            w, h, rays, invalid, spp_done, passes_done = (int(v) for v in z["counters"])
            state = TileState(z["sum_a"], z["sum_b"], z["sum_sq"], z["count"])
            # Films saved before adaptive sampling lack taken, ray_cost and plan: __post_init__
            # fills them in as a uniform render's.
            extra = {k: z[k] for k in ("taken", "ray_cost", "plan") if k in z.files}
            return cls(w, h, state, rays, invalid, [tuple(map(int, r)) for r in z["invalid_samples"]],
                       spp_done, passes_done, **extra)


def _box_mean(img: np.ndarray, size: int) -> np.ndarray:
    """Mean over a size x size window (edges replicated), by summed-area table."""
    r = size // 2
    p = np.pad(img, ((r + 1, r), (r + 1, r), (0, 0)), mode="edge")
    p[0, :] = 0.0
    p[:, 0] = 0.0
    sat = p.cumsum(0).cumsum(1)
    h, w = img.shape[:2]
    total = sat[size:size + h, size:size + w] - sat[:h, size:size + w] - sat[size:size + h, :w] + sat[:h, :w]
    return total / (size * size)


def _median3x3(p: np.ndarray, h: int, w: int) -> np.ndarray:
    """3x3 median of the padded image p: sort each vertical triple once (shared by the three
    windows that contain it), then the median of the nine is the median of (the largest of the
    three column minima, the median of the column medians, the smallest of the column maxima)
    (Paeth, Graphics Gems; exact: it selects one of the nine values). 18 elementwise operations
    where a sorting network of the nine takes 38, and the service runs it after every pass."""
    a, b, c = p[:h], p[1:h + 1], p[2:h + 2]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    mid = np.minimum(hi, c)
    hi = np.maximum(hi, c)
    lo, mid = np.minimum(lo, mid), np.maximum(lo, mid)  # each column: lo <= mid <= hi

    def med3(x, y, z):
        return np.maximum(np.minimum(x, y), np.minimum(np.maximum(x, y), z))

    cols = slice(0, w), slice(1, w + 1), slice(2, w + 2)
    most_lo = np.maximum(np.maximum(lo[:, cols[0]], lo[:, cols[1]]), lo[:, cols[2]])
    least_hi = np.minimum(np.minimum(hi[:, cols[0]], hi[:, cols[1]]), hi[:, cols[2]])
    return med3(most_lo, med3(mid[:, cols[0]], mid[:, cols[1]], mid[:, cols[2]]), least_hi)


def _median(img: np.ndarray, size: int, rows_per_block: int = 128) -> np.ndarray:
    """Median over a size x size window (edges replicated). 3x3 by _median3x3 (much faster than
    np.median, which matters: the service estimates error after every pass); other sizes a
    block of rows at a time so the stack of shifted copies stays small for big images."""
    r = size // 2
    p = np.pad(img, ((r, r), (r, r), (0, 0)), mode="edge")
    h, w = img.shape[:2]
    if size == 3:
        return _median3x3(p, h, w)
    out = np.empty_like(img)
    for y in range(0, h, rows_per_block):
        n = min(rows_per_block, h - y)
        stack = np.stack([p[y + i:y + i + n, j:j + w] for i in range(size) for j in range(size)])
        out[y:y + n] = np.median(stack, axis=0)
    return out


def robust_mean(img: np.ndarray) -> np.ndarray:
    """A stand-in for the converged image, robust to fireflies (see constants)."""
    return np.maximum(_median(img, C.ESTIMATE_MEDIAN_SIZE),
                      C.ESTIMATE_BOX_WEIGHT * _box_mean(img, C.ESTIMATE_BOX_SIZE))


def relmse(image: np.ndarray, reference: np.ndarray, reference_variance: np.ndarray | None = None) -> float:
    """mean (I - R)^2 / (R^2 + 0.01), less the reference's own variance where given."""
    err = (image - reference) ** 2
    if reference_variance is not None:
        err = err - reference_variance
    return float(np.mean(err / (reference * reference + C.RELMSE_EPSILON)))
