"""The web pages under /ui/: static HTML, CSS and JS modules (service/web/) that use only the
public JSON API. Each page is one HTML file; the id in its path is read by the page's script."""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse, PlainTextResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles

from tracer import builtin_scenes

from ..errors import ApiError

WEB_DIR = Path(__file__).resolve().parent.parent / "web"
#: Pages and assets change with the service, not with the job: let the browser revalidate.
NO_CACHE = {"Cache-Control": "no-cache"}

router = APIRouter(include_in_schema=False)


def _page(name: str) -> FileResponse:
    return FileResponse(WEB_DIR / name, media_type="text/html", headers=NO_CACHE)


@router.get("/")
def root():
    return RedirectResponse("/ui/", status_code=307)


@router.get("/ui")
def ui_root():
    return RedirectResponse("/ui/", status_code=307)


@router.get("/ui/")
def job_list_page():
    return _page("index.html")


@router.get("/ui/submit")
def submit_page():
    return _page("submit.html")


@router.get("/ui/jobs/{job_id}")
def job_page(job_id: str):
    return _page("job.html")


@router.get("/ui/batches")
def batch_list_page():
    return _page("batches.html")


@router.get("/ui/batches/{batch_id}")
def batch_page(batch_id: str):
    return _page("batch.html")


@router.get("/ui/examples/{name}")
def example_scene(name: str):
    """A built-in scene file as written (the submit page's "load example")."""
    if name not in builtin_scenes():
        raise ApiError(404, f"path.name: no built-in scene {name!r} "
                            f"(there are: {', '.join(builtin_scenes())})")
    text = (files("tracer.scenes") / name).read_text()
    return PlainTextResponse(text, media_type="application/json", headers=NO_CACHE)


class _StaticNoCache(StaticFiles):
    async def get_response(self, path, scope):
        response = await super().get_response(path, scope)
        response.headers.update(NO_CACHE)
        return response


def install(app: FastAPI) -> None:
    app.include_router(router)
    app.mount("/ui/static", _StaticNoCache(directory=WEB_DIR), name="ui-static")
