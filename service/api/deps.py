"""FastAPI dependencies: the job and batch managers, the settings, the caller, a page of a list.

    caller: CallerDep   -> Caller(name, role): who calls (anonymous staff while no tokens exist);
                           401 / 429 are raised before the route runs (the tokens themselves
                           are service.auth's)
    page: PageDep       -> Page(limit, cursor): page.respond(items, key, to_json)
"""
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import APIKeyCookie, APIKeyQuery, HTTPBearer

from service.auth.tokens import ANONYMOUS, COOKIE, SAFE_METHODS, Caller, Role, TokenStore
from service.errors import ApiError
from service.course.batches import BatchManager
from service.config import Settings
from service.jobs.manager import JobManager
from service.api.pagination import Page, PageDep

__all__ = ["BatchesDep", "Caller", "CallerDep", "Manager", "Page", "PageDep", "Role", "SettingsDep",
           "get_caller", "get_manager", "get_settings"]


# Declared so that the OpenAPI document lists the three ways a token may come; the checks are
# in get_caller (auto_error off: a missing token is our own 401 with the error shape).
_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer <token>")
_query = APIKeyQuery(name="token", auto_error=False,
                     description="?token=<token>, GET and HEAD only (images, event streams)")
_cookie = APIKeyCookie(name=COOKIE, auto_error=False, description="GET and HEAD only")


def _unauthorized(rule: str) -> ApiError:
    return ApiError(401, f"authorization: {rule}", headers={"WWW-Authenticate": "Bearer"})


async def get_caller(request: Request, bearer: Annotated[object, Depends(_bearer)] = None,
                     query: Annotated[str | None, Depends(_query)] = None,
                     cookie: Annotated[str | None, Depends(_cookie)] = None) -> Caller:
    """The request's caller (FastAPI dependency); 401 without a valid token once tokens exist,
    429 when a student's token goes over its request rate."""
    tokens: TokenStore = request.app.state.tokens
    if not tokens.enabled:
        return ANONYMOUS
    token = getattr(bearer, "credentials", None)
    if token is None and request.method in SAFE_METHODS:
        token = query or cookie
    if not token:
        where = "Authorization: Bearer <token>" + (
            " (or ?token=, or the paintfarm_token cookie)" if request.method in SAFE_METHODS else "")
        raise _unauthorized(f"a token is needed: send {where}")
    caller = tokens.caller(token)
    if caller is None:
        raise _unauthorized("unknown or revoked token")
    request.app.state.rate_limiter.check(caller)
    return caller


CallerDep = Annotated[Caller, Depends(get_caller)]


async def get_manager(request: Request) -> JobManager:
    return request.app.state.manager


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


Manager = Annotated[JobManager, Depends(get_manager)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


async def get_batches(request: Request) -> BatchManager:
    return request.app.state.batches


BatchesDep = Annotated[BatchManager, Depends(get_batches)]
