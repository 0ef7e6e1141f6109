"""/jobs/{id}/image.exr and image.png: the current progressive image, with conditional GET."""
from __future__ import annotations

from email.utils import formatdate
from typing import Annotated

from fastapi import APIRouter, Depends, Header, Query, Response

from service.api.deps import CallerDep, Manager, get_caller
from service.errors import ApiError, error_responses
from service.jobs.manager import JobConflict
from service.api.media import EXRResponse, PNGResponse
from service.api.routes.jobs import job_for

router = APIRouter(prefix="/jobs", tags=["images"], dependencies=[Depends(get_caller)],
                   responses=error_responses(401, 404, 422, 429))
_CACHE_HEADERS = {
    "ETag": {"description": "changes whenever a pass lands", "schema": {"type": "string"}},
    "Last-Modified": {"description": "when the current image landed", "schema": {"type": "string"}},
}


def _declared(media: str, what: str) -> dict:
    return {200: {"content": {media: {"schema": {"type": "string", "format": "binary"}}},
                  "description": what, "headers": _CACHE_HEADERS},
            304: {"description": "Not modified since the ETag given in If-None-Match",
                  "headers": _CACHE_HEADERS},
            409: {**error_responses(409)[409], "description": "No image yet: the first pass is "
                  "not done (Retry-After: 1)"}}


def _image(manager, job_id: str, caller, fmt: str, exposure: float,
           if_none_match: str | None, cls) -> Response:
    job_for(manager, job_id, caller)
    try:
        data, etag, modified = manager.image(job_id, fmt, exposure)
    except JobConflict as err:
        raise ApiError(409, f"image: {err}", headers={"Retry-After": "1"}) from None
    headers = {"ETag": etag, "Last-Modified": formatdate(modified, usegmt=True),
               "Cache-Control": "no-cache"}
    if if_none_match and etag in [t.strip() for t in if_none_match.split(",")]:
        return Response(status_code=304, headers=headers)
    return cls(data, headers=headers)


@router.get("/{job_id}/image.exr", response_class=EXRResponse,
            responses=_declared("image/x-exr", "Linear radiance, float32 RGB EXR"))
def image_exr(job_id: str, manager: Manager, caller: CallerDep,
              if_none_match: Annotated[str | None, Header()] = None):
    """Linear radiance, float32 EXR."""
    return _image(manager, job_id, caller, "exr", 0.0, if_none_match, EXRResponse)


@router.get("/{job_id}/image.png", response_class=PNGResponse,
            responses=_declared("image/png", "Display image, 8-bit sRGB PNG"))
def image_png(job_id: str, manager: Manager, caller: CallerDep,
              exposure: Annotated[float, Query(ge=-40, le=40, allow_inf_nan=False,
                                               description="stops: the image is scaled by "
                                                           "2^exposure")] = 0.0,
              if_none_match: Annotated[str | None, Header()] = None):
    """Display image: 2^exposure, sRGB, 8-bit PNG."""
    return _image(manager, job_id, caller, "png", exposure, if_none_match, PNGResponse)
