"""Request and response bodies of the jobs routes.

The config body is built from `mofql.TrainConfig`'s own field metadata, so the OpenAPI
document shows every setting with its type, bounds, default and description, and a body
is checked field by field (every bad field named) before the core checks it again.
"""

from __future__ import annotations

import dataclasses
import math
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictFloat, StrictInt, create_model

from mofql.config import PRESETS, TrainConfig

FiniteFloat = Annotated[StrictFloat, Field(allow_inf_nan=False)]
Angle = Annotated[StrictFloat, Field(ge=0.0, le=math.pi / 2, allow_inf_nan=False)]
Vector3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]


def _bounds(meta: dict[str, Any]) -> dict[str, Any]:
    bounds: dict[str, Any] = {}
    if meta["low"] is not None:
        bounds["gt" if meta.get("open_low") else "ge"] = meta["low"]
    if meta["high"] is not None:
        bounds["lt" if meta.get("open_high") else "le"] = meta["high"]
    return bounds


def _config_field(f: dataclasses.Field) -> tuple[Any, Any]:
    meta = dict(f.metadata)
    kind, doc = meta["kind"], meta["doc"]
    default = f.default
    if kind == "float":
        return Annotated[StrictFloat, Field(allow_inf_nan=False, **_bounds(meta))], Field(
            default, description=doc
        )
    if kind == "int":
        return Annotated[StrictInt, Field(**_bounds(meta))], Field(default, description=doc)
    if kind == "choice":
        return Literal[tuple(meta["choices"])], Field(default, description=doc)
    if kind == "vec3":
        return Vector3, Field(default, description=doc)
    if kind == "vec3_or_none":
        return Vector3 | None, Field(default, description=doc)
    if kind == "rays":
        return Annotated[list[tuple[Angle, Angle]], Field(min_length=1)] | None, Field(
            default, description=doc
        )
    raise AssertionError(f"unknown setting kind {kind}")


TrainConfigBody: type[BaseModel] = create_model(  # type: ignore[call-overload]
    "TrainConfig",
    __config__=ConfigDict(extra="forbid", title="TrainConfig"),
    __doc__="Settings of one MO-FQL training run; every field is optional (its default).",
    **{f.name: _config_field(f) for f in dataclasses.fields(TrainConfig)},
)


class JobCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    config: TrainConfigBody = Field(  # type: ignore[valid-type]
        default_factory=TrainConfigBody, description="the training settings"
    )
    preset: Literal[PRESETS] = Field(  # type: ignore[valid-type]
        "default", description="defaults the config starts from (paper: alpha 0.01)"
    )
    name: Annotated[str, Field(max_length=200)] | None = None


class Progress(BaseModel):
    episode: int = Field(description="episodes done")
    total: int = Field(description="episodes of the job")
    global_hypervolume: float | None = Field(description="after the latest episode")


class JobRead(BaseModel):
    id: str
    name: str | None
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    config: dict[str, Any]
    progress: Progress
    steps: int = Field(description="environment steps trained so far")
    wall_time: float = Field(description="seconds spent training, over all attempts")
    attempts: int = Field(description="times a worker claimed the job")
    cancel_requested: bool
    error: str | None
    sweep_id: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime


class JobList(BaseModel):
    items: list[JobRead]
    next_cursor: str | None = Field(description="pass as `cursor` for the next page")


class EpisodeMetricRead(BaseModel):
    episode: int
    steps: int
    global_hypervolume: float
    outcome: str
    episode_return: tuple[float, float, float] = Field(description="(r_EP, r_ET, r_EO) summed")


class MetricList(BaseModel):
    items: list[EpisodeMetricRead]
    next_cursor: str | None = Field(description="pass as `cursor` for the next page")
