"""Denoised previews: Intel Open Image Denoise (the optional `pyoidn` package) on a job's current
image, for people to look at while a render converges.

A display aid only: the EXR, the plain PNG, the convergence data and every error figure are the
film's own unbiased estimate; the denoised picture is never stored, and only served as a PNG
that says what it is (the page labels it, the response carries `X-Paintfarm-Denoised`). Colour
alone: the tracer keeps no albedo or normal buffers.
"""
from __future__ import annotations

import functools
import importlib.util
import threading
from collections import OrderedDict

import numpy as np

from tracer import encode_image

from service.jobs.manager import JobManager


@functools.cache
def available() -> bool:
    # Once per process: every job view asks (its links), and find_spec searches sys.path on
    # the disk each time (a package installed while the service runs shows after a restart).
    return importlib.util.find_spec("pyoidn") is not None


class DenoiseUnavailable(RuntimeError):
    pass


class Denoiser:
    """Denoised PNGs, cached per (job, film version, exposure): one denoise per landed pass."""

    def __init__(self, cache_images: int):
        self._cache: OrderedDict = OrderedDict()
        self._size = cache_images
        self._lock = threading.Lock()

    def png(self, manager: JobManager, job_id: str, exposure: float) -> tuple[bytes, str, float]:
        """(PNG bytes, ETag, Last-Modified time) of the job's current image, denoised."""
        if not available():
            raise DenoiseUnavailable("the pyoidn package is not installed "
                                     "(pip install 'paintfarm[denoise]')")
        key = (job_id, manager.get(job_id).film_version, exposure)
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                data, modified = self._cache[key]
                return data, self._etag(key), modified
        linear, version, modified = manager.linear_image(job_id)
        import pyoidn
        # HDR mode: radiance is linear and unbounded; OIDN wants it non-negative.
        clean = pyoidn.denoise(np.ascontiguousarray(np.maximum(linear, 0.0)), hdr=True)
        data = encode_image(clean, "png", exposure)
        key = (job_id, version, exposure)
        with self._lock:
            self._cache[key] = (data, modified)
            while len(self._cache) > self._size:
                self._cache.popitem(last=False)
        return data, self._etag(key), modified

    @staticmethod
    def _etag(key) -> str:
        job_id, version, exposure = key
        return f'"{job_id}-{version}-denoised-{exposure:g}"'
