"""create_app(): the FastAPI application, its routers, and the worker backend's lifetime."""
from __future__ import annotations

import ipaddress
import logging
import os
import time
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

import tracer

from service import errors

from service.api import log_redaction
from service.auth.tokens import TokenStore
from service.api.body_limit import BodyLimit
from service.config import Settings
from service.jobs.denoise import Denoiser
from service.jobs.manager import JobManager
from service.course.batches import BatchManager
from service.auth.quotas import RateLimiter
from service.api.routes import batches, denoised, events, health, images, job_upload, jobs, ui
from service.api.scene_schema import openapi_components
from service.jobs import job_files
from service.jobs.store import Store
from workers import LocalPool
from workers.lifeline import STOP_GRACE_S as LOCAL_STOP_GRACE_S

log = logging.getLogger("paintfarm")


def make_backend(settings: Settings):
    if settings.scheduler:
        from workers.dask import DaskPool
        return DaskPool(settings.scheduler)
    return LocalPool(settings.workers, nice=settings.worker_nice)


def loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _openapi(app: FastAPI):
    """FastAPI's document plus the scene format's schema (JobCreate.scene refers to it).

    The document tells the truth about the mode the service is in: with tokens off (no token
    created yet, the default on loopback) no route asks for one, so it declares no security at
    all; once a token exists every route enforces it and the document says so. Tokens can be
    added while the service runs, so each mode's document is built once and chosen per request.
    """
    secured = app.state.tokens.enabled
    cached = app.state.openapi_docs.get(secured)
    if cached is None:
        doc = get_openapi(title=app.title, version=app.version, description=app.description,
                          routes=app.routes, tags=app.openapi_tags)
        components = doc.setdefault("components", {})
        schemas = components.setdefault("schemas", {})
        schemas.update(openapi_components(app.state.settings))
        schemas.update(errors.openapi_components())
        schemas.update(batches.openapi_components())
        for operations in doc["paths"].values():
            for method, op in operations.items():
                if not secured:
                    op.pop("security", None)
                    responses = op.get("responses", {})
                    responses.pop("401", None)
                elif method not in ("get", "head") and "security" in op:
                    op["security"] = [{"HTTPBearer": []}]  # ?token= and the cookie: GET only
        if not secured:
            components.pop("securitySchemes", None)
        app.state.openapi_docs[secured] = cached = doc
    return cached


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    # The tracer validates environment maps against this variable (here and in the workers,
    # which inherit it): the setting, however it was given, is what they see.
    os.environ["PAINTFARM_MAX_ENV_TEXELS"] = str(settings.max_env_texels)
    log_redaction.install()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if not loopback(settings.host) and not app.state.tokens.enabled:
            log.warning("paintfarm listens on %s beyond loopback without tokens: anyone who can "
                        "reach port %d can submit, cancel and delete jobs. Create one with "
                        "`paintfarm token add NAME --role staff --data-dir %s`.",
                        settings.host, settings.port, settings.data_dir)
        store = Store(settings.data_dir)  # first: a damaged database stops the start here
        job_files.clear_staging(settings.data_dir)  # uploads a crash left half-staged
        # One line saying what triangles trace through: a broken Embree install shows here, and
        # triangles still render, through the float64 BVH (slower).
        if tracer.embree_available():
            log.info("triangles trace through %s", tracer.triangle_backend())
        else:
            log.warning("triangles trace through the %s; meshes render, more slowly",
                        tracer.triangle_backend())
        backend = make_backend(settings)
        app.state.manager = JobManager(settings, backend, store)
        app.state.batches = BatchManager(settings, app.state.manager, store)
        try:
            yield
        finally:
            # One deadline for all of it (SIGTERM: stop_connections_s went on open streams).
            deadline = time.monotonic() + settings.stop_deadline_s

            def left() -> float:
                return max(0.0, deadline - time.monotonic())

            app.state.batches.shutdown(left() / 3)
            app.state.manager.shutdown(left() * 0.6)
            if isinstance(backend, LocalPool):
                backend.shutdown(min(left(), LOCAL_STOP_GRACE_S))
            else:
                backend.shutdown()
            store.close()

    app = FastAPI(title="paintfarm", version="0.1.0", lifespan=lifespan,
                  description="Render jobs for a physically based path tracer. POST a scene, "
                              "watch it converge, fetch EXR or PNG at any time. With tokens "
                              "(`paintfarm token add`), send `Authorization: Bearer <token>`.")
    app.state.settings = settings
    app.state.tokens = TokenStore(settings.data_dir)
    app.state.rate_limiter = RateLimiter(settings)
    app.state.denoiser = Denoiser(settings.denoise_cache_images)
    errors.install(app)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes, drain=settings.max_drain_bytes,
                       upload_limit=settings.batch_max_upload_bytes,
                       job_files_limit=settings.job_max_upload_bytes)
    app.include_router(job_upload.router)  # before jobs: it takes only multipart POST /jobs
    app.include_router(jobs.router)
    app.include_router(images.router)
    app.include_router(batches.router)
    app.include_router(health.router)
    app.include_router(denoised.router)
    app.include_router(events.router)
    ui.install(app)
    app.state.openapi_docs = {}
    app.openapi = lambda: _openapi(app)
    return app
