"""FastAPI dependencies: the job and batch managers, the settings, the caller, a page of a list.

    caller: CallerDep   -> Caller(name, role): who calls (anonymous staff while no tokens exist);
                           401 / 429 are raised before the route runs
    page: PageDep       -> Page(limit, cursor): page.respond(items, key, to_json)
"""
from typing import Annotated

from fastapi import Depends, Request

from service.auth.tokens import Caller, CallerDep, Role, get_caller
from service.course.batches import BatchManager
from service.config import Settings
from service.jobs.manager import JobManager
from service.api.pagination import Page, PageDep

__all__ = ["BatchesDep", "Caller", "CallerDep", "Manager", "Page", "PageDep", "Role", "SettingsDep",
           "get_caller", "get_manager", "get_settings"]


async def get_manager(request: Request) -> JobManager:
    return request.app.state.manager


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


Manager = Annotated[JobManager, Depends(get_manager)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


async def get_batches(request: Request) -> BatchManager:
    return request.app.state.batches


BatchesDep = Annotated[BatchManager, Depends(get_batches)]
