"""Error responses: every 4xx names the field and the rule, and the service never 5xxs on input.

Shape (service.api.schemas.ErrorBody, the schema of every 4xx in the OpenAPI document):
    {"detail": [{"field": "scene.objects[0].radius", "rule": "must be > 0"}, ...],
     "errors": ["scene.objects[0].radius: must be > 0", ...]}

Routes raise ApiError (or HTTPException with a list of "field: rule" lines); Starlette's own
answers (an unknown path, a method a path does not have) get the same shape.
"""
from __future__ import annotations

import re

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException


class FieldError(BaseModel):
    field: str = Field(description="where: body, scene.objects[3].radius, query.limit, ...")
    rule: str = Field(description="what was broken, e.g. must be > 0")


class ErrorBody(BaseModel):
    """Every 4xx answer of the service."""
    detail: list[FieldError]
    errors: list[str] = Field(description="the same as \"field: rule\" lines")


#: What each error status means here, for the OpenAPI document.
DESCRIPTIONS = {
    400: "The request is malformed (its parameters contradict each other)",
    401: "No token, or a token the service does not know (Authorization: Bearer <token>)",
    403: "The token's role may not do this (batches are run by staff tokens)",
    404: "No such job or batch (or it belongs to someone else)",
    405: "The path does not have this method (the Allow header lists those it has)",
    409: "The job or batch is not in a state that allows this",
    413: "The body, or a file it brings, exceeds a limit (setting PAINTFARM_MAX_BODY_BYTES; for "
         "a job with its files PAINTFARM_JOB_MAX_UPLOAD_BYTES and the file caps; for a batch upload "
         "PAINTFARM_BATCH_MAX_UPLOAD_BYTES)",
    422: "Invalid input: each error names the field and the rule",
    429: "Over a quota or the rate limit: the error names it, Retry-After says when to retry",
    501: "Not available on this installation (the optional package it needs is missing)",
}


class ApiError(HTTPException):
    """An error answer: status, "field: rule" lines, optional headers."""

    def __init__(self, status: int, *lines: str, headers: dict | None = None):
        super().__init__(status, list(lines), headers=headers)


def error_responses(*codes: int) -> dict:
    """OpenAPI `responses` entries declaring these statuses with the error shape."""
    out = {}
    for code in codes:
        # Named content, not `model`: FastAPI would file a model under the route's own media
        # type (image/png for an image route). create_app adds ErrorBody to the components.
        entry = {"description": DESCRIPTIONS[code], "content": {"application/json": {
            "schema": {"$ref": "#/components/schemas/ErrorBody"}}}}
        if code == 429:
            entry["headers"] = {"Retry-After": {"description": "seconds to wait",
                                                "schema": {"type": "integer"}}}
        out[code] = entry
    return out


def openapi_components() -> dict:
    """ErrorBody and its parts, for the document's components."""
    schema = ErrorBody.model_json_schema(ref_template="#/components/schemas/{model}")
    return {"ErrorBody": {k: v for k, v in schema.items() if k != "$defs"}, **schema["$defs"]}


def body(lines: list[str]) -> dict:
    detail = []
    for line in lines:
        fld, _, rule = line.partition(": ")
        detail.append({"field": fld, "rule": rule})
    return {"detail": detail, "errors": lines}


def problem(status: int, lines: list[str], headers: dict | None = None) -> JSONResponse:
    return JSONResponse(status_code=status, content=body(lines), headers=headers)


def _field(loc) -> str:
    # Imported here: importing tracer (numba) costs about 0.6 s, and `paintfarm token` reaches
    # this module (through service.auth) without ever rendering or validating a scene.
    from tracer import error_path as scene_path
    loc = tuple(loc)
    if loc and loc[0] in ("body", "query", "path", "header", "cookie"):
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


def _allowed_methods(request: Request) -> list[str]:
    """Every method the document gives this path: Starlette's own 405 names only the first
    route that matched the path, and /jobs/{id} has GET and DELETE routes."""
    table = getattr(request.app.state, "allowed_methods", None)
    if table is None:
        table = [(re.compile("^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(path)) + "$"),
                  sorted(m.upper() for m in ops)) for path, ops in request.app.openapi()["paths"].items()]
        request.app.state.allowed_methods = table
    return next((methods for pattern, methods in table if pattern.match(request.url.path)), [])


def install(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        return problem(422, validation_lines(exc.errors()))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        headers = dict(getattr(exc, "headers", None) or {})
        status = exc.status_code
        if isinstance(exc.detail, list):
            lines = exc.detail
        elif status == 400 and "parsing the body" in str(exc.detail):
            # A body that is not even text (FastAPI's 400): the same answer as malformed JSON.
            status, lines = 422, ["body: not valid JSON (cannot be decoded as UTF-8 JSON)"]
        elif exc.status_code == 404:
            lines = [f"path: no route {request.url.path}"]
        elif exc.status_code == 405:
            allowed = _allowed_methods(request)
            headers["Allow"] = ", ".join(allowed)
            lines = [f"method: {request.method} is not allowed here (allowed: {', '.join(allowed)})"]
        else:
            lines = [f"request: {exc.detail}"]
        return problem(status, lines, headers or None)
