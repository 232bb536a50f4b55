"""Bodies of the policy routes: game states, preferences, and what the policy answers."""

from __future__ import annotations

from typing import Annotated, Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from mofql.preference import ANGLE_RULE, AXES
from server.jobs.schemas import Angle, FiniteFloat

_NAMED = (
    "an axis preference by name instead of theta and phi: evade (theta pi/2, phi 0), target "
    "(pi/2, pi/2) or obstacle (0, 0)"
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _field_error(model: str, field: str, message: str, value: Any) -> ValidationError:
    """A 422 of `field` (the error of a model validator is otherwise the whole body's)."""
    detail = InitErrorDetails(
        type=PydanticCustomError("preference", message), loc=(field,), input=value
    )
    return ValidationError.from_exception_data(model, [detail])


class _OnePreference(_Strict):
    """One preference: `theta` and `phi`, or an axis by name (`preference`); in a model of
    many states with a `preferences` field, one per state instead. Exactly one of them, or
    a 422 on the field that is one too many, or missing."""

    theta: Angle | None = Field(None, description=f"with phi: {ANGLE_RULE} (theta = 0: obstacle)")
    phi: Angle | None = Field(None, description=f"with theta: {ANGLE_RULE} (phi = pi/2: target)")
    # an axis by name (`mofql.preference.AXES`): a Literal built at run time
    preference: Literal[tuple(AXES)] | None = Field(None, description=_NAMED)  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _one_preference(self) -> Self:
        each = "preferences" in type(self).model_fields
        ways = (
            "theta and phi, preference, or preferences" if each else "theta and phi, or preference"
        )
        given = {
            "theta": self.theta is not None or self.phi is not None,
            "preference": self.preference is not None,
            "preferences": getattr(self, "preferences", None) is not None,
        }
        name = type(self).__name__
        if sum(given.values()) > 1:
            extra = [field for field, on in given.items() if on][1]
            message = f"give {ways}, not more than one of them"
            raise _field_error(name, extra, message, getattr(self, extra))
        if not any(given.values()):
            message = f"give {ways} (preference: {', '.join(AXES)})"
            raise _field_error(name, "preference", message, None)
        for field, other in (("theta", "phi"), ("phi", "theta")):
            if given["theta"] and getattr(self, field) is None:
                raise _field_error(name, field, f"give {field} with {other}", None)
        return self

    @property
    def angles(self) -> tuple[float, float] | None:
        """The `(theta, phi)` of the preference given (None: one per state)."""
        if self.preference is not None:
            return AXES[self.preference]
        if self.theta is not None and self.phi is not None:
            return self.theta, self.phi
        return None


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


class ActRequest(_OnePreference):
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


class ActBatchRequest(_OnePreference):
    """Many states (or fuzzy inputs) at once, for controllers: one preference for all
    (`theta` and `phi`, or `preference`) or one each (`preferences`)."""

    states: list[StateRow] | None = Field(None, description="game states, or give observations")
    observations: list[ObservationRow] | None = Field(
        None, description="fuzzy inputs instead of states, each as `act`'s `observation`"
    )
    preferences: list[PreferenceRow] | None = Field(
        None, description="one [theta, phi] per state, instead of theta and phi or preference"
    )

    @model_validator(mode="after")
    def _one_input(self) -> Self:
        if (self.states is None) == (self.observations is None):
            raise ValueError("give exactly one of states and observations")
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


class RolloutRequest(_OnePreference):
    state: GameState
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
