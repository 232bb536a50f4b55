"""Scenarios: named, validated, JSON-able descriptions of the game a policy is measured in.

A policy is trained against one pursuer (`TrainConfig.pursuer`, `pursuer_speed`) from one
start distribution; a scenario says which pursuer strategy (a key of `mofql.game.PURSUERS`),
at what speed, and from which starts to measure it instead, so that how well a policy
carries over to a pursuer or starts it never met is a measurement of data, not of code.
The arena, the target and the obstacle stay the config's.

Starts (`Scenario.starts`, one of `STARTS`):
- `training`: the config's own start distribution (`training_start`);
- `close`: the evader anywhere in the arena at least `WALL_MARGIN` from each wall,
  heading uniform in [-pi, pi), at least `OBSTACLE_MARGIN` from the obstacle's boundary and
  outside the target disc; the pursuer at a distance uniform in
  [`close_min_distance`, `close_max_distance`] in a uniform direction, inside the arena,
  facing the evader. The chase begins at close range, anywhere, in any direction.

`SCENARIOS` names the ones the project measures; `scenario(name_or_dict)` reads one.
`mofql.starts.TrainingGames` is what a training run plays: the config's own game, or a
seeded mixture of these (`TrainConfig.train_scenarios`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mofql.checks import finite_number
from mofql.game import PURSUERS, heading_toward, random_start

# a scenario reads a `TrainConfig` (its arena, target, obstacle and start settings) without
# importing it: `TrainConfig` checks its `train_scenarios` against `SCENARIOS`
TrainConfig = Any

STARTS = ("training", "close")
MAX_PURSUER_SPEED = 10.0  # m/s; the evader's is 1 by default
# close starts: the evader's least distance to each wall and to the obstacle's boundary (m),
# about its turning radius L / max_steering (0.48 m by default), so it can turn away
WALL_MARGIN = 0.5
OBSTACLE_MARGIN = 0.5
# close starts: draws of an evader position, and of a pursuer position around each evader,
# before the start is declared impossible (or the evader redrawn)
EVADER_TRIES = 10_000
PURSUER_TRIES = 100


def training_start(config: TrainConfig, rng: np.random.Generator) -> np.ndarray:
    """A start of the config's own distribution (`start_evader_*`, `start_min_distance`)."""
    return random_start(
        rng,
        config.game_params(),
        config.start_evader_x,
        (config.start_evader_y_min, config.start_evader_y_max),
        config.start_min_distance,
    )


@dataclass(frozen=True)
class Scenario:
    """The game a policy is measured in: the pursuer's strategy and speed and the starts
    (the module's docstring). Every field is validated on construction."""

    name: str
    pursuer: str
    pursuer_speed: float
    starts: str = "training"
    close_min_distance: float = 1.5
    close_max_distance: float = 3.0

    def __post_init__(self) -> None:
        errors = []
        if not isinstance(self.name, str) or not self.name.strip():
            errors.append(f"name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.pursuer, str) or self.pursuer not in PURSUERS:
            errors.append(f"pursuer must be one of {', '.join(PURSUERS)}, got {self.pursuer!r}")
        if not isinstance(self.starts, str) or self.starts not in STARTS:
            errors.append(f"starts must be one of {', '.join(STARTS)}, got {self.starts!r}")
        for name, low, high in (
            ("pursuer_speed", 0.0, MAX_PURSUER_SPEED),
            ("close_min_distance", 0.0, None),
            ("close_max_distance", 0.0, None),
        ):
            value = getattr(self, name)
            try:
                number = finite_number(name, value)
            except ValueError as error:
                errors.append(str(error))
                continue
            if number <= low:
                errors.append(f"{name} must be greater than {low:g}, got {value!r}")
            elif high is not None and number > high:
                errors.append(f"{name} must be at most {high:g}, got {value!r}")
            else:
                object.__setattr__(self, name, number)
        if not errors and self.close_min_distance > self.close_max_distance:
            errors.append(
                f"close_min_distance ({self.close_min_distance!r}) must not exceed "
                f"close_max_distance ({self.close_max_distance!r})"
            )
        if errors:
            raise ValueError(f"invalid scenario {self.name!r}: " + "; ".join(errors))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types, every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> Scenario:
        """A scenario from a mapping of field names; unknown names are refused, and so are
        missing ones without a default."""
        if not isinstance(values, Mapping):
            raise ValueError(f"a scenario must be a mapping, got {type(values).__name__}")
        fields = dataclasses.fields(cls)
        known = [f.name for f in fields]
        unknown = sorted(str(key) for key in set(values) - set(known))
        if unknown:
            raise ValueError(
                f"invalid scenario: unknown field(s) {', '.join(unknown)}; "
                f"the fields are {', '.join(known)}"
            )
        missing = [
            f.name for f in fields if f.default is dataclasses.MISSING and f.name not in values
        ]
        if missing:
            raise ValueError(f"invalid scenario: missing field(s) {', '.join(missing)}")
        return cls(**values)

    def apply(self, config: TrainConfig) -> TrainConfig:
        """`config` with this scenario's pursuer strategy and speed, all else kept."""
        return config.replace(pursuer=self.pursuer, pursuer_speed=self.pursuer_speed)

    def draw_start(self, config: TrainConfig, rng: np.random.Generator) -> np.ndarray:
        """One start of this scenario, a game state `[evader x, y, heading, pursuer x, y,
        heading]`, in `config`'s arena with its target and obstacle."""
        if self.starts == "training":
            return training_start(config, rng)
        return self._close_start(config, rng)

    def _close_start(self, config: TrainConfig, rng: np.random.Generator) -> np.ndarray:
        """A close start (the module's docstring), by rejection: the evader is drawn until
        it lies clear of the obstacle and the target, then the pursuer around it until it
        lies in the arena (after `PURSUER_TRIES` misses the evader is drawn anew)."""
        width, height = config.arena_width, config.arena_height
        if width <= 2 * WALL_MARGIN or height <= 2 * WALL_MARGIN:
            raise ValueError(
                f"no close start: the arena ({width:g} m x {height:g} m) leaves no room "
                f"{WALL_MARGIN:g} m from each wall"
            )
        if self.close_min_distance > math.hypot(width, height):
            raise ValueError(
                f"no close start: close_min_distance ({self.close_min_distance:g} m) exceeds "
                f"the arena's diagonal"
            )
        for _ in range(EVADER_TRIES):
            ex = rng.uniform(WALL_MARGIN, width - WALL_MARGIN)
            ey = rng.uniform(WALL_MARGIN, height - WALL_MARGIN)
            heading = rng.uniform(-math.pi, math.pi)
            d_eo = math.hypot(ex - config.obstacle_x, ey - config.obstacle_y)
            d_et = math.hypot(ex - config.target_x, ey - config.target_y)
            if d_eo - config.obstacle_radius < OBSTACLE_MARGIN or d_et <= config.target_radius:
                continue
            for _ in range(PURSUER_TRIES):
                distance = rng.uniform(self.close_min_distance, self.close_max_distance)
                direction = rng.uniform(-math.pi, math.pi)
                px = ex + distance * math.cos(direction)
                py = ey + distance * math.sin(direction)
                if 0.0 <= px <= width and 0.0 <= py <= height:
                    return np.array([ex, ey, heading, px, py, heading_toward(px, py, ex, ey)])
        raise ValueError(
            f"no close start of scenario {self.name!r} found in {EVADER_TRIES} tries: the "
            f"evader must start {WALL_MARGIN:g} m from the walls, {OBSTACLE_MARGIN:g} m from "
            f"the obstacle and outside the target, the pursuer "
            f"{self.close_min_distance:g}-{self.close_max_distance:g} m from it in the arena"
        )


# what the defaults train on, then one change each: the pursuer's strategy, its speed, the
# starts
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("standard", "pure_pursuit", 1.1),
        Scenario("straight", "straight", 1.1),
        Scenario("lead", "lead", 1.1),
        Scenario("proportional_navigation", "proportional_navigation", 1.1),
        Scenario("slow_pursuer", "pure_pursuit", 0.9),
        Scenario("fast_pursuer", "pure_pursuit", 1.3),
        Scenario("close_starts", "pure_pursuit", 1.1, starts="close"),
    )
}


def scenario(name_or_dict: str | Mapping[str, Any]) -> Scenario:
    """The scenario `SCENARIOS[name]`, or one described by a mapping (`Scenario.from_dict`)."""
    if isinstance(name_or_dict, str):
        if name_or_dict not in SCENARIOS:
            raise ValueError(
                f"unknown scenario {name_or_dict!r}; choose one of {', '.join(SCENARIOS)}"
            )
        return SCENARIOS[name_or_dict]
    if isinstance(name_or_dict, Mapping):
        return Scenario.from_dict(name_or_dict)
    raise ValueError(
        f"a scenario is a name or a mapping of its fields, got {type(name_or_dict).__name__}"
    )
