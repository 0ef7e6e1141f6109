"""The web pages under /ui/: HTML, CSS and JS modules that use only the public JSON API.

Each page is the content of its <main> (service/api/pages/NAME.html) inside one layout
(service/api/pages/layout.html: the head, the top bar and its nav), so the five pages share one
header instead of five copies. The id in a page's path is read by the page's script; CSS and JS
are served as they are from service/api/web/."""
from __future__ import annotations

from functools import lru_cache
from importlib.resources import files
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import HTMLResponse, PlainTextResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles

from tracer import builtin_scenes

from service.errors import ApiError

WEB_DIR = Path(__file__).resolve().parent.parent / "web"
PAGES_DIR = Path(__file__).resolve().parent.parent / "pages"
#: Page file -> (title, its script module in WEB_DIR, the nav link marked as the current page).
PAGES = {
    "index.html": ("Jobs", "list.js", "/ui/"),
    "submit.html": ("Submit", "submit.js", "/ui/submit"),
    "job.html": ("Job", "job.js", None),
    "batches.html": ("Batches", "batches.js", "/ui/batches"),
    "batch.html": ("Batch", "batch.js", "/ui/batches"),
}
#: Pages and assets change with the service, not with the job: let the browser revalidate.
NO_CACHE = {"Cache-Control": "no-cache"}

router = APIRouter(include_in_schema=False)


@lru_cache(maxsize=None)
def page_html(name: str) -> str:
    """The page's whole HTML: its content in the layout (composed once per process)."""
    title, script, current = PAGES[name]
    html = (PAGES_DIR / "layout.html").read_text(encoding="utf-8")
    if current:
        html = html.replace(f'<a href="{current}">', f'<a href="{current}" aria-current="page">', 1)
    main = (PAGES_DIR / name).read_text(encoding="utf-8")
    return html.replace("{{title}}", title).replace("{{script}}", script).replace("{{main}}", main)


def _page(name: str) -> HTMLResponse:
    return HTMLResponse(page_html(name), headers=NO_CACHE)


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
