"""Reading a multipart form: Starlette's parser refuses some forms with its own 400, which is not
the routes' contract; here each refusal is a 422 or 413 naming the field and the rule."""
from __future__ import annotations

from fastapi import Request
from starlette.datastructures import FormData
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.errors import ApiError


async def read_form(request: Request, *, max_files: int, max_fields: int, max_part_size: int,
                    too_many_files: str, too_many_fields: str, too_large: str) -> FormData:
    """The request's form, or ApiError: 422 with too_many_files or too_many_fields, 413 with
    too_large (a non-file field over max_part_size bytes), 422 for any other unreadable form."""
    try:
        return await request.form(max_files=max_files, max_fields=max_fields,
                                  max_part_size=max_part_size)
    except StarletteHTTPException as err:
        text = str(err.detail)
        if text.startswith("Too many files"):
            raise ApiError(422, too_many_files) from None
        if text.startswith("Too many fields"):
            raise ApiError(422, too_many_fields) from None
        if text.startswith("Part exceeded") or text.startswith("Field exceeded"):
            raise ApiError(413, too_large) from None
        raise ApiError(422, f"body: not a readable multipart form ({text})") from None
