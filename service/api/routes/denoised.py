"""/jobs/{id}/denoised.png: the denoised preview of the current image (service.jobs.denoise)."""
from __future__ import annotations

from email.utils import formatdate
from typing import Annotated

from fastapi import APIRouter, Depends, Header, Query, Request, Response

from service.api.deps import CallerDep, Manager, get_caller
from service.jobs.denoise import DenoiseUnavailable
from service.errors import ApiError, error_responses
from service.jobs.manager import JobConflict
from service.api.media import PNGResponse
from service.api.routes.images import _declared
from service.api.routes.jobs import job_for

router = APIRouter(prefix="/jobs", tags=["images"], dependencies=[Depends(get_caller)],
                   responses=error_responses(401, 404, 422, 429, 501))


@router.get("/{job_id}/denoised.png", response_class=PNGResponse,
            responses=_declared("image/png", "Denoised display image, 8-bit sRGB PNG (a preview)"))
def image_denoised_png(job_id: str, manager: Manager, request: Request, caller: CallerDep,
                       exposure: Annotated[float, Query(ge=-40, le=40, allow_inf_nan=False)] = 0.0,
                       if_none_match: Annotated[str | None, Header()] = None):
    """A denoised preview (Intel Open Image Denoise), for looking only: never in the EXR, the
    plain PNG or any error figure. 501 where the optional pyoidn package is not installed."""
    job_for(manager, job_id, caller)
    try:
        data, etag, modified = request.app.state.denoiser.png(manager, job_id, exposure)
    except JobConflict as err:
        raise ApiError(409, f"image: {err}", headers={"Retry-After": "1"}) from None
    except DenoiseUnavailable as err:
        raise ApiError(501, f"denoise: {err}") from None
    headers = {"ETag": etag, "Last-Modified": formatdate(modified, usegmt=True),
               "Cache-Control": "no-cache", "X-Paintfarm-Denoised": "oidn"}
    if if_none_match and etag in [t.strip() for t in if_none_match.split(",")]:
        return Response(status_code=304, headers=headers)
    return PNGResponse(data, headers=headers)
