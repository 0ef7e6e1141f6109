"""Error responses: every 4xx names the field and the rule, and the service never 5xxs on input.

Shape: {"detail": [{"field": "scene.objects[0].radius", "rule": "must be > 0"}, ...],
        "errors": ["scene.objects[0].radius: must be > 0", ...]}
"""
from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from tracer import error_path as scene_path


def problem(status: int, lines: list[str]) -> JSONResponse:
    detail = []
    for line in lines:
        fld, _, rule = line.partition(": ")
        detail.append({"field": fld, "rule": rule})
    return JSONResponse(status_code=status, content={"detail": detail, "errors": lines})


def _field(loc) -> str:
    loc = tuple(loc)
    if loc and loc[0] in ("body", "query", "path"):
        where, loc = loc[0], loc[1:]
        if where != "body" and loc:
            return f"{where}.{scene_path(loc)}"
    return scene_path(loc) or "body"


def validation_lines(errors) -> list[str]:
    """pydantic (or FastAPI) validation errors as "field: rule" lines."""
    lines = []
    for e in errors:
        if e["type"] == "json_invalid":
            lines.append(f"body: not valid JSON ({e.get('ctx', {}).get('error', e['msg'])})")
            continue
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown field"
        elif e["type"] == "finite_number":
            msg = "must be a finite number (NaN and Infinity are not allowed)"
        lines.append(f"{_field(e['loc'])}: {msg}")
    return lines


def install(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        return problem(422, validation_lines(exc.errors()))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        if isinstance(exc.detail, list):
            return problem(exc.status_code, exc.detail)
        return JSONResponse(status_code=exc.status_code, content={"detail": exc.detail,
                                                                  "errors": [str(exc.detail)]},
                            headers=getattr(exc, "headers", None))

    @app.middleware("http")
    async def _body_limit(request: Request, call_next):
        settings = request.app.state.settings
        # A batch upload is a zip of a whole class's scenes: it has a limit of its own.
        upload = request.url.path.rstrip("/") == "/batches" and request.method == "POST"
        limit = settings.batch_max_upload_bytes if upload else settings.max_body_bytes
        setting = "PAINTFARM_BATCH_MAX_UPLOAD_BYTES" if upload else "PAINTFARM_MAX_BODY_BYTES"
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > limit:
            return problem(413, [f"body: {length} bytes exceeds the limit of {limit} bytes "
                                 f"(setting {setting})"])
        return await call_next(request)
