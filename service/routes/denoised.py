"""/jobs/{id}/denoised.png: the denoised preview of the current image (service.denoise)."""
from __future__ import annotations

from email.utils import formatdate
from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Query, Request, Response

from ..denoise import DenoiseUnavailable
from ..deps import Manager
from ..jobs import JobConflict, JobNotFound

router = APIRouter(prefix="/jobs", tags=["images"])


@router.get("/{job_id}/denoised.png", responses={200: {"content": {"image/png": {}}}})
def image_denoised_png(job_id: str, manager: Manager, request: Request,
                       exposure: Annotated[float, Query(ge=-40, le=40, allow_inf_nan=False)] = 0.0,
                       if_none_match: Annotated[str | None, Header()] = None):
    """A denoised preview (Intel Open Image Denoise), for looking only: never in the EXR, the
    plain PNG or any error figure. 501 where the optional pyoidn package is not installed."""
    try:
        data, etag, modified = request.app.state.denoiser.png(manager, job_id, exposure)
    except JobNotFound:
        raise HTTPException(404, [f"path.id: no job {job_id!r}"]) from None
    except JobConflict as err:
        raise HTTPException(409, [f"image: {err}"], headers={"Retry-After": "1"}) from None
    except DenoiseUnavailable as err:
        raise HTTPException(501, [f"denoise: {err}"]) from None
    headers = {"ETag": etag, "Last-Modified": formatdate(modified, usegmt=True),
               "Cache-Control": "no-cache", "X-Paintfarm-Denoised": "oidn"}
    if if_none_match and etag in [t.strip() for t in if_none_match.split(",")]:
        return Response(status_code=304, headers=headers)
    return Response(data, media_type="image/png", headers=headers)
