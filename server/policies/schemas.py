"""Bodies of the policy routes: game states, preferences, and what the policy answers."""

from __future__ import annotations

from typing import Annotated, Self

from pydantic import BaseModel, ConfigDict, Field, StrictInt, model_validator

from server.jobs.schemas import Angle, FiniteFloat


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class EvaderState(_Strict):
    x: FiniteFloat = Field(description="m")
    y: FiniteFloat = Field(description="m")
    heading: FiniteFloat = Field(description="rad")


class PursuerState(_Strict):
    x: FiniteFloat = Field(description="m")
    y: FiniteFloat = Field(description="m")
    heading: FiniteFloat | None = Field(None, description="rad; default: toward the evader")


class GameState(_Strict):
    evader: EvaderState
    pursuer: PursuerState


class PlayerRead(BaseModel):
    x: float
    y: float
    heading: float


class GameStateRead(BaseModel):
    evader: PlayerRead
    pursuer: PlayerRead


MAX_INPUTS = 16  # more values than any input set has


class ActRequest(_Strict):
    state: GameState | None = Field(None, description="a game state, or give `observation`")
    observation: Annotated[list[FiniteFloat], Field(min_length=1, max_length=MAX_INPUTS)] | None = (
        Field(
            None,
            description="the fuzzy inputs instead of a state, one value per input of the "
            "policy's config `inputs`: paper [d_ET, d_EP, d_EO, b_E], bearings [d_ET, d_EP, "
            "d_EO, beta_T, beta_P], bearings_obstacle [d_ET, d_EP, d_EO, beta_T, beta_P, "
            "beta_O]; the distances (d_*) at least 0",
        )
    )
    theta: Angle = Field(description="preference angle in [0, pi/2] (theta = 0: obstacle)")
    phi: Angle = Field(description="preference angle in [0, pi/2] (phi = pi/2: target)")

    @model_validator(mode="after")
    def _one_input(self) -> Self:
        if (self.state is None) == (self.observation is None):
            raise ValueError("give exactly one of state and observation")
        return self


StateRow = Annotated[
    list[FiniteFloat],
    Field(
        min_length=5,
        max_length=6,
        description="evader x, y, heading, pursuer x, y (m, rad) and optionally the "
        "pursuer's heading (without it the pursuer faces the evader)",
    ),
]
ObservationRow = Annotated[list[FiniteFloat], Field(min_length=1, max_length=MAX_INPUTS)]
PreferenceRow = Annotated[list[Angle], Field(min_length=2, max_length=2)]


class ActBatchRequest(_Strict):
    """Many states (or fuzzy inputs) at once, for controllers: one preference for all
    (`theta`, `phi`) or one each (`preferences`)."""

    states: list[StateRow] | None = Field(None, description="game states, or give observations")
    observations: list[ObservationRow] | None = Field(
        None, description="fuzzy inputs instead of states, each as `act`'s `observation`"
    )
    theta: Angle | None = Field(None, description="the preference of every state, with phi")
    phi: Angle | None = None
    preferences: list[PreferenceRow] | None = Field(
        None, description="one [theta, phi] per state, instead of theta and phi"
    )

    @model_validator(mode="after")
    def _inputs_and_preferences(self) -> Self:
        if (self.states is None) == (self.observations is None):
            raise ValueError("give exactly one of states and observations")
        one = self.theta is not None and self.phi is not None
        if one == (self.preferences is not None) or (self.theta is None) != (self.phi is None):
            raise ValueError("give theta and phi (one preference for all) or preferences")
        return self


class ActBatchResponse(BaseModel):
    steering: list[float] = Field(description="rad, one per state, in their order")


class FiredRule(BaseModel):
    rule: int
    strength: float = Field(description="normalised firing strength")
    action: int = Field(description="index of the chosen action")
    action_steering: float = Field(description="steering angle of that action (rad)")


class ActResponse(BaseModel):
    steering: float = Field(description="rad")
    observation: list[float] = Field(description="the fuzzy inputs, in the policy's order")
    rules: list[FiredRule]


class RolloutRequest(_Strict):
    state: GameState
    theta: Angle
    phi: Angle
    max_steps: Annotated[StrictInt, Field(ge=1)] | None = Field(
        None, description="default: the config's max_steps"
    )


class RolloutResponse(BaseModel):
    outcome: str
    steps: int
    return_: tuple[float, float, float] = Field(alias="return", description="(r_EP, r_ET, r_EO)")
    min_obstacle_distance: float
    trajectory: list[GameStateRead]

    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)


class RayQ(BaseModel):
    ray: int
    theta: float
    phi: float
    q: tuple[float, float, float] = Field(description="global Q*_i(x) of the ray")
    non_dominated: bool = Field(description="no other ray's Q dominates it")


class FrontResponse(BaseModel):
    state: GameStateRead
    reference: tuple[float, float, float]
    rays: list[RayQ]


class QSet(BaseModel):
    action: int
    steering: float
    points: list[tuple[float, float, float]]


class QSetsResponse(BaseModel):
    rule: int
    sets: list[QSet]
