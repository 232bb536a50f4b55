"""Dependencies of the routes, as `Annotated` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path, Request

from server.auth import TokenIdentity, current_token
from server.db import Database
from server.settings import Settings


def get_db(request: Request) -> Database:
    return request.app.state.db


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


DatabaseDep = Annotated[Database, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
TokenDep = Annotated[TokenIdentity, Depends(current_token)]  # the request's token
JobID = Annotated[str, Path(description="a job's id", max_length=64)]
SweepID = Annotated[str, Path(description="a sweep's id", max_length=64)]
