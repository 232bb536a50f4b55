"""Bodies of the sweep routes."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from mofql.config import PRESETS
from server.jobs.schemas import Quality, TrainConfigBody


class SweepCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    base: TrainConfigBody = Field(  # type: ignore[valid-type]
        default_factory=TrainConfigBody, description="settings shared by every cell"
    )
    grid: Annotated[dict[str, Annotated[list[Any], Field(min_length=1)]], Field(min_length=1)] = (
        Field(description="config field -> values; one job per combination")
    )
    preset: Literal[PRESETS] = "default"  # type: ignore[valid-type]
    name: Annotated[str, Field(max_length=200)] | None = None


class SweepCell(BaseModel):
    values: dict[str, Any] = Field(description="this cell's value of each grid field")
    job_id: str
    status: str
    episodes_done: int
    final_global_hypervolume: float | None = Field(
        description="of the learned Q-sets after the last episode (m^3): what training "
        "measures of the Q-values, not how the policy plays (that is `quality`); null unless "
        "the cell succeeded"
    )
    wall_time: float = Field(description="seconds of training")
    quality: Quality | None = Field(
        description="the headline of the cell's evaluation, as its job's; null until it has "
        "succeeded"
    )


class SweepRead(BaseModel):
    id: str
    name: str | None
    created_at: datetime
    fields: list[str] = Field(description="the grid's fields, in order")
    counts: dict[str, int] = Field(description="cells per job status")
    done: bool = Field(description="every cell has finished")
    cells: list[SweepCell]


class SweepList(BaseModel):
    items: list[SweepRead]
    next_cursor: str | None
