"""Request and response bodies of the jobs routes.

The config body is built from `mofql.TrainConfig`'s own field metadata, so the OpenAPI
document shows every setting with its type, bounds, default and description, and a body
is checked field by field (every bad field named) before the core checks it again.
"""

from __future__ import annotations

import dataclasses
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StrictFloat,
    StrictInt,
    ValidationInfo,
    create_model,
)

from mofql import preference
from mofql.config import PRESETS, TrainConfig
from mofql.evaluation import QUALITY_REFERENCE
from mofql.scenarios import SCENARIOS

_REFERENCE = f"({', '.join(f'{v:g}' for v in QUALITY_REFERENCE)})"

FiniteFloat = Annotated[StrictFloat, Field(allow_inf_nan=False)]


ANGLE_NAMES = ("theta", "phi")


def preference_angle(value: float, info: ValidationInfo) -> float:
    """A preference angle as the core takes it (`mofql.preference.angle`: in [0, pi/2], one
    within its tolerance outside snapped to the bound), the message naming theta or phi."""
    return preference.angle(value, info.field_name if info.field_name in ANGLE_NAMES else "it")


# the schema's bounds are what is accepted: the range widened by the tolerance
ANGLE_BOUNDS = {"minimum": preference.LOWEST, "maximum": preference.HIGHEST}
Angle = Annotated[
    StrictFloat,
    Field(allow_inf_nan=False, json_schema_extra=ANGLE_BOUNDS),
    AfterValidator(preference_angle),
]


def _bounds(meta: dict[str, Any]) -> dict[str, Any]:
    bounds: dict[str, Any] = {}
    if meta["low"] is not None:
        bounds["gt" if meta.get("open_low") else "ge"] = meta["low"]
    if meta["high"] is not None:
        bounds["lt" if meta.get("open_high") else "le"] = meta["high"]
    return bounds


def _each_once(names: list[str]) -> list[str]:
    if len(set(names)) != len(names):
        raise ValueError("names a scenario twice")
    return names


def _config_field(f: dataclasses.Field) -> tuple[Any, Any]:
    meta = dict(f.metadata)
    kind, doc = meta["kind"], meta["doc"]
    default = f.default
    if default is dataclasses.MISSING:
        raise AssertionError(f"setting {f.name} has no default value (a factory is not read here)")
    if kind == "float":
        return Annotated[StrictFloat, Field(allow_inf_nan=False, **_bounds(meta))], Field(
            default, description=doc
        )
    if kind == "int":
        return Annotated[StrictInt, Field(**_bounds(meta))], Field(default, description=doc)
    if kind == "choice":
        return Literal[tuple(meta["choices"])], Field(default, description=doc)
    if kind in ("vec3", "vec3_or_none"):
        number = Annotated[StrictFloat, Field(allow_inf_nan=False, **_bounds(meta))]
        vector = tuple[number, number, number]  # type: ignore[valid-type]
        return vector if kind == "vec3" else vector | None, Field(default, description=doc)
    if kind == "rays":
        return Annotated[list[tuple[Angle, Angle]], Field(min_length=1)] | None, Field(
            default, description=doc
        )
    if kind == "scenarios":
        names: Any = Annotated[
            # a Literal of the scenarios' names, built at run time (no static type can say it)
            list[Literal[tuple(SCENARIOS)]],  # type: ignore[misc]
            Field(max_length=len(SCENARIOS), json_schema_extra={"uniqueItems": True}),
            AfterValidator(_each_once),
        ]
        return names, Field(list(default), description=doc)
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


class Quality(BaseModel):
    """The headline figures of a succeeded job's evaluation: greedy episodes of its policy
    from the harness's 200 held-out starts, in the default scenario without terminal bonuses."""

    target_only_target_rate: float = Field(
        description="share of the episodes of the target-only preference that reach the target"
    )
    obstacle_only_collision_rate: float = Field(
        description="share of the episodes of the obstacle-only preference that hit the obstacle"
    )
    evade_only_capture_rate: float = Field(
        description="share of the episodes of the evade-only preference caught by the pursuer"
    )
    return_hypervolume: float = Field(
        description="the held-out return hypervolume: hypervolume (m^3) of the front of mean "
        "discounted returns of the 28 preferences on the 200 held-out starts, from the fixed "
        f"reference point {_REFERENCE}, so that jobs compare (`mofql evaluate`'s undiscounted "
        "return hypervolume is another measure, from a reference of the policy's own game)"
    )
    normalised_expected_utility: float | None = Field(
        None,
        description="the policy's expected utility over the planner's on the 28 preferences "
        "(`EvaluationRead.yardstick`): 1 is as good as the planner, higher is better; null "
        "when the game's planning would cost too much, and for a job evaluated before the "
        "service measured it",
    )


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
    quality: Quality | None = Field(
        description="the headline of the stored evaluation; null until the job has succeeded"
    )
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
    probe: dict[str, float] | None = Field(
        description="the probe of the policy as it is after this episode, on every "
        "`probe_every`-th episode (episodes probe_every - 1, 2 probe_every - 1, ...), null "
        "on the others: greedy episodes from `probe_starts` held-out starts at each axis "
        "preference; `<axis>.<outcome>` is the rate of the outcome (in [0, 1]) for axis "
        "`evade_only`, `target_only`, `obstacle_only` and outcome `target`, `captured`, "
        "`collision`, `out_of_bounds`, `timeout`; `return_hypervolume` (m^3) is the "
        "hypervolume of the three axes' mean discounted returns from the fixed reference "
        f"point {_REFERENCE}"
    )


class AttemptRead(BaseModel):
    """One claim of the job by a worker, and how it ended."""

    attempt: int = Field(description="1 for the first claim, counting every claim")
    worker_id: str = Field(description="the worker (host-pid-random) that held the job")
    resumed_from: int = Field(description="episodes done at its start (its checkpoint's)")
    started_at: datetime
    ended_at: datetime | None = Field(description="null while it runs")
    result: str | None = Field(
        description="succeeded, failed, cancelled, released (its worker stopped and handed "
        "the job back), paused (a storage fault ended it; not counted against the attempts), "
        "lost (its lease expired), or null while it runs"
    )
    error: str | None = Field(description="what went wrong, when it failed or paused")


class AttemptList(BaseModel):
    items: list[AttemptRead] = Field(description="in order, the first claim first")


class MetricList(BaseModel):
    items: list[EpisodeMetricRead]
    next_cursor: str | None = Field(description="pass as `cursor` for the next page")


class CurveProbe(BaseModel):
    episode: int = Field(description="the probed episode (from 0)")
    probe: dict[str, float] = Field(description="as in the episode's metrics")


class CurveRead(BaseModel):
    """A job's learning curve in at most `points` values, whatever its episodes."""

    episodes: int = Field(description="episodes finished so far")
    stride: int = Field(
        description="episodes each value of `global_hypervolume` averages (1: one an episode)"
    )
    global_hypervolume: list[float] = Field(
        description="the mean global hypervolume (m^3) of each `stride` consecutive episodes, "
        "from episode 0"
    )
    probes: list[CurveProbe] = Field(
        description="the probes in order: every one, or every m-th when there are more than "
        "`points`"
    )


class PreferenceEvaluation(BaseModel):
    """Greedy episodes of one preference from every held-out start."""

    preference: str = Field(description="a label: θ=... φ=... of the paper's grid, or an axis")
    theta: float
    phi: float
    outcome_counts: dict[str, int] = Field(description="episodes per outcome")
    outcome_rates: dict[str, float] = Field(description="share of the episodes per outcome")
    outcome_intervals: dict[str, tuple[float, float]] = Field(
        description="95 % Wilson interval of each outcome's rate"
    )
    mean_least_obstacle_distance: float = Field(
        description="mean over episodes of the least evader-obstacle distance (m)"
    )
    mean_steps: float
    mean_return: tuple[float, float, float] = Field(description="(evade, target, obstacle), m")
    mean_discounted_return: tuple[float, float, float] = Field(
        description="(evade, target, obstacle), m, discounted by `discount` per step"
    )


class ReturnFront(BaseModel):
    """The non-dominated mean discounted returns over the preferences."""

    points: list[tuple[float, float, float]]
    reference: tuple[float, float, float] = Field(description="the fixed reference point")
    hypervolume: float = Field(
        description="of the points from the reference (m^3): the held-out return hypervolume"
    )
    expected_utility: float = Field(
        description="mean over 66 evenly spread weight vectors of the best weighted return"
    )
    sparsity: float = Field(description="mean squared gap between neighbouring points")
    cardinality: int = Field(description="points on the front")


class PlannerSettings(BaseModel):
    """The settings of the beam search of a yardstick (`mofql.planner.PlannerSettings`)."""

    beam: int = Field(description="beam nodes kept per decision")
    cell: float = Field(description="metres of a pose cell in x and y: one node per cell")
    headings: int = Field(description="heading bins of a pose cell")
    controllers: bool = Field(
        description="per start and preference, the better of the beam's plan and the "
        "full-state controllers' plays (`mofql.controllers`)"
    )


class Yardstick(BaseModel):
    """The policy against a planner that knows the model (`mofql.planner`: a beam search
    over the evader's decisions), which plans each held-out start for each of the 28
    preferences. The planner approximates the attainable from below, so the policy can do
    better than it on some starts."""

    planner: PlannerSettings = Field(description="the planner's beam search")
    normalised_expected_utility: float = Field(
        description="the policy's expected utility over the planner's on the 28 preferences, "
        f"utilities measured from the fixed reference point R = {_REFERENCE}: "
        "sum_p w_p . (mean G_p - R) / sum_p w_p . (mean G*_p - R), G_p the policy's and "
        "G*_p the planner's discounted returns for preference p of weights w_p; 1 is as good "
        "as the planner, higher is better"
    )
    mean_regret: float = Field(description="the mean of `regret` over the 28 preferences")
    regret: list[float] = Field(
        description="per preference, in the order of `preferences`: the mean over the starts "
        "of the planner's scalarised discounted return minus the policy's, w_p . (G*_p - G_p) "
        "(m); 0 is as good as the planner, lower is better"
    )
    winnable_starts: int = Field(
        description="held-out starts on which the planner's target-only plan reaches the target"
    )
    evadable_starts: int = Field(
        description="held-out starts on which the planner's evade-only plan is not captured"
    )
    target_only_target_rate_on_winnable: float | None = Field(
        description="share of the winnable starts on which the policy's target-only episode "
        "reaches the target (higher is better); null when no start is winnable"
    )
    evade_only_capture_rate_on_evadable: float | None = Field(
        description="share of the evadable starts on which the policy's evade-only episode is "
        "captured (lower is better); null when no start is evadable"
    )


class EvaluationRead(BaseModel):
    """The harness's measurement of a succeeded job's policy, stored when it succeeded: what
    `mofql compare --policy FILE --json` prints for its policy file."""

    starts: int = Field(description="held-out starts, none of them a training start")
    start_seed: int
    discount: float = Field(description="discount per step of the evaluated returns")
    preferences: list[PreferenceEvaluation] = Field(
        description="the paper's 5 x 5 grid of (theta, phi), then evade, target, obstacle only"
    )
    front: ReturnFront
    headline: Quality
    yardstick: Yardstick | None = Field(
        None,
        description="the policy against the planner; null when the game's planning would "
        "cost too much, and for a job evaluated before the service measured it",
    )
