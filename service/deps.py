"""FastAPI dependencies: the job and batch managers and the settings, from the app's state."""
from typing import Annotated

from fastapi import Depends, Request

from .batches import BatchManager
from .config import Settings
from .jobs import JobManager


def get_manager(request: Request) -> JobManager:
    return request.app.state.manager


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


Manager = Annotated[JobManager, Depends(get_manager)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def get_batches(request: Request) -> BatchManager:
    return request.app.state.batches


BatchesDep = Annotated[BatchManager, Depends(get_batches)]
