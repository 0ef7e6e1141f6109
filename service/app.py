"""create_app(): the FastAPI application, its routers, and the worker backend's lifetime."""
from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI

from . import errors
from .config import Settings
from .denoise import Denoiser
from .jobs import JobManager
from .batches import BatchManager
from .routes import batches, denoised, events, health, images, jobs, ui
from .store import Store


def make_backend(settings: Settings):
    if settings.scheduler:
        from workers.dask import DaskPool
        return DaskPool(settings.scheduler)
    from workers import LocalPool
    return LocalPool(settings.workers)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        backend = make_backend(settings)
        store = Store(settings.data_dir)
        app.state.manager = JobManager(settings, backend, store)
        app.state.batches = BatchManager(settings, app.state.manager, store)
        try:
            yield
        finally:
            app.state.batches.shutdown()
            app.state.manager.shutdown()
            backend.shutdown()
            store.close()

    app = FastAPI(title="paintfarm", version="0.1.0", lifespan=lifespan,
                  description="Render jobs for a physically based path tracer. POST a scene, "
                              "watch it converge, fetch EXR or PNG at any time.")
    app.state.settings = settings
    app.state.denoiser = Denoiser(settings.denoise_cache_images)
    errors.install(app)
    app.include_router(jobs.router)
    app.include_router(images.router)
    app.include_router(batches.router)
    app.include_router(health.router)
    app.include_router(denoised.router)
    app.include_router(events.router)
    ui.install(app)
    return app
