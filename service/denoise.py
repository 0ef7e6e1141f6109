"""Denoised previews: Intel Open Image Denoise (the optional `pyoidn` package) on a job's current
image, for people to look at while a render converges.

A display aid only: the EXR, the plain PNG, the convergence data and every error figure are the
film's own unbiased estimate; the denoised picture is never stored, and only served as a PNG
that says what it is (the page labels it, the response carries `X-Paintfarm-Denoised`). Colour
alone: the tracer keeps no albedo or normal buffers.
"""
from __future__ import annotations

import importlib.util
import threading
from collections import OrderedDict

import numpy as np

from tracer import encode_image

from .jobs import Job, JobConflict


def available() -> bool:
    return importlib.util.find_spec("pyoidn") is not None


class DenoiseUnavailable(RuntimeError):
    pass


class Denoiser:
    """Denoised PNGs, cached per (job, film version, exposure): one denoise per landed pass."""

    def __init__(self, cache_images: int):
        self._cache: OrderedDict = OrderedDict()
        self._size = cache_images
        self._lock = threading.Lock()

    def png(self, job: Job, exposure: float) -> tuple[bytes, str, float]:
        """(PNG bytes, ETag, Last-Modified time) of the job's current image, denoised."""
        if not available():
            raise DenoiseUnavailable("the pyoidn package is not installed "
                                     "(pip install 'paintfarm[denoise]')")
        with job.lock:
            if job.film is None or job.record["passes_done"] == 0:
                raise JobConflict(f"job {job.id} has no image yet: its first pass is not done")
            version, modified = job.film_version, job.record["image_at"]
            key = (job.id, version, exposure)
            with self._lock:
                if key in self._cache:
                    self._cache.move_to_end(key)
                    return self._cache[key], self._etag(key), modified
            linear = job.film.image().astype(np.float32)
        import pyoidn
        # HDR mode: radiance is linear and unbounded; OIDN wants it non-negative.
        clean = pyoidn.denoise(np.ascontiguousarray(np.maximum(linear, 0.0)), hdr=True)
        data = encode_image(clean, "png", exposure)
        with self._lock:
            self._cache[key] = data
            while len(self._cache) > self._size:
                self._cache.popitem(last=False)
        return data, self._etag(key), modified

    @staticmethod
    def _etag(key) -> str:
        job_id, version, exposure = key
        return f'"{job_id}-{version}-denoised-{exposure:g}"'
