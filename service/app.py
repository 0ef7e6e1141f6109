"""create_app(): the FastAPI application, its routers, and the worker backend's lifetime."""
from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI

from . import errors
from .config import Settings
from .jobs import JobManager
from .routes import health, images, jobs
from .store import Store


def make_backend(settings: Settings):
    if settings.scheduler:
        from workers.dask import DaskPool
        return DaskPool(settings.scheduler)
    from workers import LocalPool
    return LocalPool(settings.workers, nice=settings.worker_nice)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        backend = make_backend(settings)
        store = Store(settings.data_dir)
        app.state.manager = JobManager(settings, backend, store)
        try:
            yield
        finally:
            app.state.manager.shutdown()
            backend.shutdown()
            store.close()

    app = FastAPI(title="paintfarm", version="0.1.0", lifespan=lifespan,
                  description="Render jobs for a physically based path tracer. POST a scene, "
                              "watch it converge, fetch EXR or PNG at any time.")
    app.state.settings = settings
    errors.install(app)
    app.include_router(jobs.router)
    app.include_router(images.router)
    app.include_router(health.router)
    return app
