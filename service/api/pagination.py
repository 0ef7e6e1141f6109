"""Cursor pagination for lists, newest first: `?limit=&cursor=`.

The body stays a JSON list; the next page is named by the `Link: <...>; rel="next"` header
(RFC 8288) and, for scripts, by `X-Next-Cursor`. A cursor is the (created_at, id) of the last
item served, opaque to clients: pages do not shift when new items arrive while a client pages.
Reuse: `page: PageDep` in a route, then `return page.respond(items, key, to_json)`.
"""
from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from typing import Annotated, Callable, Iterable, TypeVar

from fastapi import Depends, Query, Request, Response

from service.config import Settings
from service.errors import ApiError

T = TypeVar("T")

#: Declared on every paginated route (OpenAPI `responses={200: {"headers": PAGE_HEADERS}}`).
PAGE_HEADERS = {
    "Link": {"description": 'the next page: <URL>; rel="next" (absent on the last page)',
             "schema": {"type": "string"}},
    "X-Next-Cursor": {"description": "the cursor of the next page (absent on the last page)",
                      "schema": {"type": "string"}},
}


def encode_cursor(key: tuple[float, str]) -> str:
    return base64.urlsafe_b64encode(json.dumps(list(key)).encode()).decode().rstrip("=")


def decode_cursor(text: str) -> tuple[float, str]:
    try:
        created, ident = json.loads(base64.urlsafe_b64decode(text + "=" * (-len(text) % 4)))
        return float(created), str(ident)
    except Exception:
        raise ApiError(422, "query.cursor: not a cursor this service gave out") from None


@dataclass
class Page:
    limit: int
    after: tuple[float, str] | None
    request: Request

    def select(self, items: Iterable[T], key: Callable[[T], tuple[float, str]]) -> tuple[list[T], str | None]:
        """This page of items, newest first by key (created_at, id), and the next cursor."""
        ordered = sorted(items, key=key, reverse=True)
        if self.after is not None:
            ordered = [i for i in ordered if key(i) < self.after]
        page = ordered[:self.limit]
        more = len(ordered) > self.limit
        return page, encode_cursor(key(page[-1])) if more and page else None

    def headers(self, cursor: str | None) -> dict[str, str]:
        if cursor is None:
            return {}
        url = self.request.url.include_query_params(cursor=cursor, limit=self.limit)
        return {"Link": f'<{url.path}?{url.query}>; rel="next"', "X-Next-Cursor": cursor}

    def respond(self, items: Iterable[T], key: Callable[[T], tuple[float, str]],
                to_json: Callable[[list[T]], bytes]) -> Response:
        page, cursor = self.select(items, key)
        return Response(to_json(page), media_type="application/json", headers=self.headers(cursor))


async def get_page(
        request: Request,
        limit: Annotated[int | None, Query(ge=1, description="items per page (default: setting "
                                           "page_limit_default; more than page_limit_max gives "
                                           "page_limit_max)")] = None,
        cursor: Annotated[str | None, Query(max_length=200, description="from the previous "
                                            "page's X-Next-Cursor or Link")] = None) -> Page:
    # async: no I/O, so no hop to the thread pool (FastAPI runs a plain def dependency there).
    settings: Settings = request.app.state.settings
    # A larger limit is served as the largest page, as the description says.
    size = min(limit or settings.page_limit_default, settings.page_limit_max)
    return Page(size, decode_cursor(cursor) if cursor is not None else None, request)


PageDep = Annotated[Page, Depends(get_page)]
