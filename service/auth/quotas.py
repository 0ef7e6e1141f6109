"""Quotas and rate limits of student tokens (staff have none).

Per token, from the settings (PAINTFARM_STUDENT_*) unless `paintfarm token add` gave the token
its own: jobs queued or running at once, width x height x spp of one job, core-seconds of render
per day, requests per second. Over a rate or a count: 429 with Retry-After and the limit named;
over the size of one job: 422 (asking again cannot help).
"""
from __future__ import annotations

import math
import threading
import time

from service.auth.tokens import Caller
from service.config import Settings
from service.errors import ApiError
from service.jobs.records import ACTIVE

DAY_S = 24 * 3600.0
#: Retry-After when a count quota is full and no running job predicts when it frees a slot.
DEFAULT_RETRY_S = 10
#: The names a token's own limits may use (`paintfarm token add --max-active-jobs ...`).
LIMIT_NAMES = ("max_active_jobs", "max_pixel_samples", "core_seconds_per_day", "requests_per_s",
               "request_burst")


def limit(caller: Caller, settings: Settings, name: str):
    """The caller's limit `name`, or None for none (staff)."""
    if caller.staff:
        return caller.limits.get(name)
    return caller.limits.get(name, getattr(settings, f"student_{name}"))


class RateLimiter:
    """A token bucket per caller: `requests_per_s` on average, bursts of `request_burst`."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self._lock = threading.Lock()
        self._buckets: dict[str, tuple[float, float]] = {}  # name -> (tokens, at)

    def check(self, caller: Caller) -> None:
        rate = limit(caller, self.settings, "requests_per_s")
        if rate is None or caller.name is None:
            return
        burst = limit(caller, self.settings, "request_burst") or 1
        now = time.monotonic()
        with self._lock:
            tokens, at = self._buckets.get(caller.name, (float(burst), now))
            tokens = min(float(burst), tokens + (now - at) * rate)
            if tokens < 1.0:
                self._buckets[caller.name] = (tokens, now)
                wait = math.ceil((1.0 - tokens) / rate)
                raise ApiError(429, f"rate: over {rate:g} requests/s for {caller.name!r} "
                                    f"(limit requests_per_s, burst {burst})",
                               headers={"Retry-After": str(max(1, wait))})
            self._buckets[caller.name] = (tokens - 1.0, now)


def check_new_job(manager, caller: Caller, settings: Settings, pixel_samples: int) -> None:
    """Raise the 422/429 a new job of this size by this caller would get."""
    if caller.staff and not caller.limits:
        return
    most = limit(caller, settings, "max_pixel_samples")
    if most is not None and pixel_samples > most:
        raise ApiError(422, f"scene.render: width x height x spp = {pixel_samples} exceeds the "
                            f"limit of {most} per job for {caller.name!r} (limit max_pixel_samples)")
    mine = [j for j in manager.list() if j.record.owner == caller.name]
    most = limit(caller, settings, "max_active_jobs")
    active = [j for j in mine if j.status in ACTIVE]
    if most is not None and len(active) >= most:
        # Imported here: the job manager brings the tracer (numba, about 0.6 s), and
        # `paintfarm token add` imports this module for LIMIT_NAMES alone.
        from service.jobs.manager import eta_seconds
        etas = [eta_seconds(j) for j in active]
        retry = min((e for e in etas if e), default=DEFAULT_RETRY_S)
        raise ApiError(429, f"quota: {len(active)} jobs queued or running is the limit of "
                            f"{most} for {caller.name!r} (limit max_active_jobs); wait for one to "
                            f"finish or cancel one", headers={"Retry-After": str(math.ceil(retry))})
    most = limit(caller, settings, "core_seconds_per_day")
    now = time.time()
    recent = sorted((j.record.created_at, j.record.core_seconds) for j in mine
                    if j.record.created_at > now - DAY_S)
    used = sum(c for _, c in recent)
    if most is not None and used >= most:
        # Retry when enough of the oldest jobs leave the 24-hour window.
        freed, retry = used, DAY_S
        for created, cost in recent:
            freed -= cost
            if freed < most:
                retry = created + DAY_S - now
                break
        raise ApiError(429, f"quota: {used:.0f} core-seconds rendered in the last 24 h reaches "
                            f"the limit of {most:g} for {caller.name!r} (limit "
                            f"core_seconds_per_day)",
                       headers={"Retry-After": str(max(1, math.ceil(retry)))})
