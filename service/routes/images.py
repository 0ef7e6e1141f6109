"""/jobs/{id}/image.exr and image.png: the current progressive image, with conditional GET."""
from __future__ import annotations

from email.utils import formatdate
from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Query, Response

from ..deps import Manager
from ..jobs import JobConflict, JobNotFound

router = APIRouter(prefix="/jobs", tags=["images"])
MEDIA = {"exr": "image/x-exr", "png": "image/png"}


def _image(manager, job_id: str, fmt: str, exposure: float, if_none_match: str | None) -> Response:
    try:
        data, etag, modified = manager.image(job_id, fmt, exposure)
    except JobNotFound:
        raise HTTPException(404, [f"path.id: no job {job_id!r}"]) from None
    except JobConflict as err:
        raise HTTPException(409, [f"image: {err}"], headers={"Retry-After": "1"}) from None
    headers = {"ETag": etag, "Last-Modified": formatdate(modified, usegmt=True),
               "Cache-Control": "no-cache"}
    if if_none_match and etag in [t.strip() for t in if_none_match.split(",")]:
        return Response(status_code=304, headers=headers)
    return Response(data, media_type=MEDIA[fmt], headers=headers)


@router.get("/{job_id}/image.exr", responses={200: {"content": {"image/x-exr": {}}}})
def image_exr(job_id: str, manager: Manager,
              if_none_match: Annotated[str | None, Header()] = None):
    """Linear radiance, float32 EXR."""
    return _image(manager, job_id, "exr", 0.0, if_none_match)


@router.get("/{job_id}/image.png", responses={200: {"content": {"image/png": {}}}})
def image_png(job_id: str, manager: Manager,
              exposure: Annotated[float, Query(ge=-40, le=40, allow_inf_nan=False)] = 0.0,
              if_none_match: Annotated[str | None, Header()] = None):
    """Display image: 2^exposure, sRGB, 8-bit PNG."""
    return _image(manager, job_id, "png", exposure, if_none_match)
