"""The client's own models of what the service sends and takes.

They mirror the service's OpenAPI document (a test checks them against it), but are not
the server's classes: the client never imports `server`. Unknown fields that a newer
server adds are ignored, so an old client keeps working."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
# an axis preference by name: evade (theta pi/2, phi 0), target (pi/2, pi/2), obstacle (0, 0)
AxisName = Literal["evade", "target", "obstacle"]
TERMINAL: frozenset[str] = frozenset({"succeeded", "failed", "cancelled"})


class _Model(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True, populate_by_name=True)


# --- requests ---
class EvaderState(_Model):
    x: float
    y: float
    heading: float


class PursuerState(_Model):
    x: float
    y: float
    heading: float | None = None  # None: toward the evader


class GameState(_Model):
    """A game state: the evader's `(x, y, heading)` and the pursuer's `(x, y[, heading])`."""

    evader: EvaderState
    pursuer: PursuerState

    @classmethod
    def of(
        cls,
        evader: tuple[float, float, float],
        pursuer: tuple[float, float] | tuple[float, float, float],
    ) -> GameState:
        heading = pursuer[2] if len(pursuer) == 3 else None
        return cls(
            evader=EvaderState(x=evader[0], y=evader[1], heading=evader[2]),
            pursuer=PursuerState(x=pursuer[0], y=pursuer[1], heading=heading),
        )


class JobCreate(_Model):
    config: dict[str, Any] = Field(default_factory=dict)
    preset: Literal["default", "paper"] = "default"
    name: str | None = None


class ActRequest(_Model):
    state: GameState | None = None
    observation: list[float] | None = None  # as many values as the policy's inputs
    # the preference: theta and phi, or an axis by name
    theta: float | None = None
    phi: float | None = None
    preference: AxisName | None = None


class ActBatchRequest(_Model):
    states: list[list[float]] | None = None  # [ex, ey, eh, px, py] or with ph
    observations: list[list[float]] | None = None
    # one preference for all (theta and phi, or an axis by name), or one each
    theta: float | None = None
    phi: float | None = None
    preference: AxisName | None = None
    preferences: list[list[float]] | None = None  # [theta, phi] per state


class ActBatch(_Model):
    """The steering for each state of an act-batch request, in their order."""

    steering: list[float]


class RolloutRequest(_Model):
    state: GameState
    theta: float | None = None  # with phi, or an axis by name: preference
    phi: float | None = None
    preference: AxisName | None = None
    max_steps: int | None = None


class SweepCreate(_Model):
    base: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]]
    preset: Literal["default", "paper"] = "default"
    name: str | None = None


# --- responses ---
class Progress(_Model):
    episode: int
    total: int
    global_hypervolume: float | None


class Quality(_Model):
    """The headline figures of a succeeded job's evaluation (`Evaluation.headline`)."""

    target_only_target_rate: float
    obstacle_only_collision_rate: float
    evade_only_capture_rate: float
    return_hypervolume: float
    # the policy's expected utility over the planner's (`Yardstick`); None when the game's
    # planning would cost too much, or the job was evaluated before the service measured it
    normalised_expected_utility: float | None = None


class Job(_Model):
    id: str
    name: str | None
    status: JobStatus
    config: dict[str, Any]
    progress: Progress
    steps: int
    wall_time: float
    attempts: int
    cancel_requested: bool
    error: str | None
    sweep_id: str | None
    quality: Quality | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime

    @property
    def done(self) -> bool:
        return self.status in TERMINAL


class JobList(_Model):
    items: list[Job]
    next_cursor: str | None


class EpisodeMetric(_Model):
    episode: int
    steps: int
    global_hypervolume: float
    outcome: str
    episode_return: tuple[float, float, float]
    # every `probe_every` episodes: outcome rates of the axis preferences and
    # `return_hypervolume`; None on the other episodes
    probe: dict[str, float] | None


class MetricList(_Model):
    items: list[EpisodeMetric]
    next_cursor: str | None


class CurveProbe(_Model):
    episode: int
    probe: dict[str, float]


class Curve(_Model):
    """A job's learning curve in at most `points` values: the mean global hypervolume (m^3)
    of each `stride` consecutive episodes from episode 0, and its probes (every one, or
    every m-th)."""

    episodes: int
    stride: int
    global_hypervolume: list[float]
    probes: list[CurveProbe]


class Attempt(_Model):
    """One claim of a job by a worker, and how it ended (`result`: succeeded, failed,
    cancelled, released, paused, lost; None while it runs)."""

    attempt: int
    worker_id: str
    resumed_from: int
    started_at: datetime
    ended_at: datetime | None
    result: str | None
    error: str | None


class AttemptList(_Model):
    items: list[Attempt]


class PreferenceEvaluation(_Model):
    """Greedy episodes of one preference from every held-out start."""

    preference: str
    theta: float
    phi: float
    outcome_counts: dict[str, int]
    outcome_rates: dict[str, float]
    outcome_intervals: dict[str, tuple[float, float]]
    mean_least_obstacle_distance: float
    mean_steps: float
    mean_return: tuple[float, float, float]
    mean_discounted_return: tuple[float, float, float]


class ReturnFront(_Model):
    points: list[tuple[float, float, float]]
    reference: tuple[float, float, float]
    hypervolume: float
    expected_utility: float
    sparsity: float
    cardinality: int


class PlannerSettings(_Model):
    """The beam search of a yardstick: `beam` nodes kept per decision, one per pose cell of
    `cell` metres and `headings` heading bins; with `controllers`, per start and preference
    the better of the beam's plan and the full-state controllers' plays."""

    beam: int
    cell: float
    headings: int
    controllers: bool


class Yardstick(_Model):
    """The policy against a planner that knows the model, which plans each held-out start
    for each of the 28 preferences (`mofql.planner`)."""

    planner: PlannerSettings
    # the policy's expected utility over the planner's, from the reference point (1: as good)
    normalised_expected_utility: float
    mean_regret: float
    regret: list[float]  # per preference, in the order of `Evaluation.preferences`
    winnable_starts: int  # the planner's target-only plan reaches the target
    evadable_starts: int  # the planner's evade-only plan is not captured
    target_only_target_rate_on_winnable: float | None  # None: no winnable start
    evade_only_capture_rate_on_evadable: float | None  # None: no evadable start


class Evaluation(_Model):
    """The service's measurement of a succeeded job's policy (what `mofql compare --policy
    FILE --json` prints for its policy file)."""

    starts: int
    start_seed: int
    discount: float
    preferences: list[PreferenceEvaluation]
    front: ReturnFront
    headline: Quality
    # None when the game's planning would cost too much, or for an older evaluation
    yardstick: Yardstick | None = None


class FiredRule(_Model):
    rule: int
    strength: float
    action: int
    action_steering: float


class Action(_Model):
    """What a policy answers for a state and a preference."""

    steering: float
    observation: list[float]  # the policy's fuzzy inputs (config `inputs`), in order
    rules: list[FiredRule]


class Player(_Model):
    x: float
    y: float
    heading: float


class GameStateRead(_Model):
    evader: Player
    pursuer: Player


class Rollout(_Model):
    outcome: str
    steps: int
    episode_return: tuple[float, float, float] = Field(alias="return")
    min_obstacle_distance: float
    trajectory: list[GameStateRead]


class RayQ(_Model):
    ray: int
    theta: float
    phi: float
    q: tuple[float, float, float]
    non_dominated: bool


class Front(_Model):
    state: GameStateRead
    reference: tuple[float, float, float]
    rays: list[RayQ]


class QSet(_Model):
    action: int
    steering: float
    points: list[tuple[float, float, float]]


class QSets(_Model):
    rule: int
    sets: list[QSet]


class CheckpointPolicy(_Model):
    """A policy file written from a job's last checkpoint, and the episodes done then."""

    path: Path
    episodes_done: int


class SweepCell(_Model):
    values: dict[str, Any]
    job_id: str
    status: JobStatus
    episodes_done: int
    final_global_hypervolume: float | None  # of the learned Q-sets: not how the policy plays
    wall_time: float
    quality: Quality | None  # the headline of the cell's evaluation, once it has succeeded


class Sweep(_Model):
    id: str
    name: str | None
    created_at: datetime
    fields: list[str]
    counts: dict[str, int]
    done: bool
    cells: list[SweepCell]


class SweepList(_Model):
    items: list[Sweep]
    next_cursor: str | None


class Version(_Model):
    version: str
    api: str
    schema_revision: str | None
    policy_format_version: int


class FieldError(_Model):
    field: str
    message: str
    type: str


class Problem(_Model):
    """An RFC 9457 problem document, as the service answers every error."""

    type: str = "about:blank"
    title: str = ""
    status: int
    detail: str = ""
    instance: str | None = None
    errors: list[FieldError] | None = None
