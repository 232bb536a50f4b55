"""`TrainConfig`: every setting of a training run, validated, serialisable to JSON.

One flat, frozen dataclass (so that a sweep can vary any field by name).
`TrainConfig.preset("paper")` gives the paper's values. The project's defaults differ from
them in the learning rate, in what the ablation of docs/algorithm.md chose (a decision
every 5 steps, walls, the bearing inputs, the linear preference measure, min-max
exploration, gamma 0.97 per decision, 5000 episodes) and in what the learner's measurements
there chose (training against the seven scenarios' pursuers and starts); that page says
why.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mofql.checks import finite_number
from mofql.fuzzy import (
    INPUT_NAMES,
    INPUT_SETS,
    MEMBERSHIP_KINDS,
    RuleGrid,
    input_kind,
    make_rule_grid,
)
from mofql.game import ARENA_EDGES, OUTCOMES, PURSUERS, GameParams, max_step_reward
from mofql.pareto import (
    PREFERENCE_MEASURES,
    RAY_LAYOUTS,
    SERVING_RULES,
    directions_of,
    layout_angles,
)
from mofql.preference import angle
from mofql.presets import PAPER_PRESET, PRESETS
from mofql.scenarios import SCENARIOS
from mofql.selection import EXPLORATIONS

BONUS_OUTCOMES = ("target", "captured", "collision", "out_of_bounds")
# the value of each setting added after runs were first stored: what every run stored
# before the setting existed was trained with (TrainConfig.from_stored)
BEFORE_SETTING: dict[str, Any] = {
    "inputs": "paper",
    "decision_interval": 1,
    "arena_edge": "end",
    "preference_measure": "ray",
    "exploration": "boltzmann",
    "train_scenarios": (),
}
MAX_RULES = 50_000  # the Q-tables hold rules x actions x H points
# physical bounds of the game's numbers, far beyond any game of this kind and far below what
# overflows a float64 in its arithmetic (a squared distance, a hypervolume of returns): a
# length or position at most 10 km, a speed at most 1 km/s, a bonus or reference coordinate
# at most 1e6 or 1e9 in size
MAX_METRES = 10_000.0
MAX_SPEED = 1000.0
MAX_BONUS = 1e6
MAX_REFERENCE = 1e9


def _setting(default: Any, doc: str, kind: str, low=None, high=None, **extra) -> Any:
    """A dataclass field with its documentation and validation rule in the metadata.
    `low`/`high` bound numbers; `extra["open_low"]` makes the lower bound exclusive."""
    meta = {"doc": doc, "kind": kind, "low": low, "high": high, **extra}
    if isinstance(default, list | dict):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class TrainConfig:
    """Settings of one MO-FQL training run (docs/algorithm.md, "Settings")."""

    # --- scenario (docs/algorithm.md, "The game") ---
    arena_width: float = _setting(
        10.0, "arena width (m); x in [0, width]", "float", 0, MAX_METRES, open_low=True
    )
    arena_height: float = _setting(
        10.0, "arena height (m); y in [0, height]", "float", 0, MAX_METRES, open_low=True
    )
    arena_edge: str = _setting(
        "wall",
        "end: leaving the arena ends the episode (outcome out_of_bounds); wall: the evader's "
        "position is clamped to the arena (heading unchanged) and the game goes on",
        "choice",
        choices=tuple(ARENA_EDGES),
    )
    dt: float = _setting(0.1, "Euler time step (s)", "float", 0, 10, open_low=True)
    wheelbase: float = _setting(
        0.5, "wheelbase L of both players (m)", "float", 0, MAX_METRES, open_low=True
    )
    evader_speed: float = _setting(
        1.0, "evader speed v_E (m/s)", "float", 0, MAX_SPEED, open_low=True
    )
    pursuer_speed: float = _setting(1.1, "pursuer speed v_P (m/s)", "float", 0, MAX_SPEED)
    max_steering: float = _setting(
        math.pi / 3,
        "steering limit: psi in [-max, max] (rad)",
        "float",
        0,
        math.pi / 2,
        open_low=True,
    )
    target_x: float = _setting(10.0, "target centre x (m)", "float", -MAX_METRES, MAX_METRES)
    target_y: float = _setting(5.0, "target centre y (m)", "float", -MAX_METRES, MAX_METRES)
    target_radius: float = _setting(
        2.0, "target reached when |E - centre| <= radius (m)", "float", 0, MAX_METRES
    )
    obstacle_x: float = _setting(5.0, "obstacle centre x (m)", "float", -MAX_METRES, MAX_METRES)
    obstacle_y: float = _setting(5.0, "obstacle centre y (m)", "float", -MAX_METRES, MAX_METRES)
    obstacle_radius: float = _setting(1.0, "obstacle disc radius (m)", "float", 0, MAX_METRES)
    capture_radius: float = _setting(
        0.5, "captured when d_EP <= radius (m)", "float", 0, MAX_METRES
    )
    max_steps: int = _setting(
        400, "time limit of an episode (steps); then outcome timeout", "int", 1, 10_000
    )
    decision_interval: int = _setting(
        5,
        "physics steps per decision: the evader's steering is held for this many dt steps, "
        "their rewards summed into one decision's reward, gamma applied per decision "
        "(the outcome is still checked after every step)",
        "int",
        1,
        100,
    )
    pursuer: str = _setting("pure_pursuit", "pursuer strategy", "choice", choices=tuple(PURSUERS))
    bonus_target: tuple = _setting(
        (0.0, 0.0, 0.0), "reward vector added on reaching the target", "vec3", -MAX_BONUS, MAX_BONUS
    )
    bonus_captured: tuple = _setting(
        (0.0, 0.0, 0.0), "reward vector added on capture", "vec3", -MAX_BONUS, MAX_BONUS
    )
    bonus_collision: tuple = _setting(
        (0.0, 0.0, 0.0), "reward vector added on collision", "vec3", -MAX_BONUS, MAX_BONUS
    )
    bonus_out_of_bounds: tuple = _setting(
        (0.0, 0.0, 0.0), "reward vector added on leaving the arena", "vec3", -MAX_BONUS, MAX_BONUS
    )
    start_evader_x: float = _setting(1.0, "evader start x (m)", "float", -MAX_METRES, MAX_METRES)
    start_evader_y_min: float = _setting(
        1.0, "evader start y ~ U[min, max] (m)", "float", -MAX_METRES, MAX_METRES
    )
    start_evader_y_max: float = _setting(
        9.0, "evader start y ~ U[min, max] (m)", "float", -MAX_METRES, MAX_METRES
    )
    start_min_distance: float = _setting(
        3.0, "least start distance pursuer-evader (m)", "float", 0, MAX_METRES
    )

    # --- fuzzy inference (docs/algorithm.md, "Fuzzy inference") ---
    membership: str = _setting(
        "triangular", "membership functions", "choice", choices=tuple(MEMBERSHIP_KINDS)
    )
    distance_sets: int = _setting(6, "membership functions per distance input", "int", 2, 20)
    angle_sets: int = _setting(5, "membership functions of the heading input", "int", 2, 20)
    distance_max: float = _setting(
        10.0,
        "distance inputs are clipped to [0, max] (m)",
        "float",
        0,
        MAX_METRES,
        open_low=True,
    )
    angle_max: float = _setting(
        math.pi / 4,
        "heading input clipped to [-max, max] (rad)",
        "float",
        0,
        math.pi,
        open_low=True,
    )
    inputs: str = _setting(
        "bearings",
        "the fuzzy inputs: paper [d_ET, d_EP, d_EO, b_E] (b_E the heading); bearings "
        "[d_ET, d_EP, d_EO, beta_T, beta_P], the bearings of the target centre and of the "
        "pursuer relative to the evader's heading, in (-pi, pi], positive to the left; "
        "bearings_obstacle those and beta_O, the bearing of the obstacle centre",
        "choice",
        choices=tuple(INPUT_SETS),
    )
    bearing_sets: int = _setting(
        6,
        "membership functions of each bearing input, evenly spaced over [-pi, pi] (the "
        "outer two shoulders)",
        "int",
        2,
        20,
    )

    # --- agent (docs/algorithm.md, "Q-sets, selection, fronts, update") ---
    n_actions: int = _setting(7, "steering actions evenly spaced in [-max, max]", "int", 2, 101)
    n_rays: int = _setting(10, "H: rays, and the most points a Q-set keeps", "int", 1, 200)
    rays: tuple | None = _setting(
        None, "explicit (theta, phi) per ray; default: the rays of ray_layout", "rays"
    )
    ray_layout: str = _setting(
        "spread",
        "where the n_rays training rays lie when rays is not given (given rays are used as "
        "they are): spread the even "
        "spread over the octant; vertices the three axis preferences (evade only, target "
        "only, obstacle only) and the even spread of n_rays - 3",
        "choice",
        choices=RAY_LAYOUTS,
    )
    serving: str = _setting(
        "preference",
        "how the policy serves a preference: preference picks each rule's action by the "
        "preference itself; nearest_ray by the training ray at the least angle from it",
        "choice",
        choices=SERVING_RULES,
    )
    tau: float = _setting(
        2.0, "softmax temperature of hypervolume action selection", "float", 0, 1e6
    )
    gamma: float = _setting(0.97, "discount factor (per decision)", "float", 0, 1, open_high=True)
    alpha: float = _setting(0.2, "learning rate (the paper: 0.01)", "float", 0, 1, open_low=True)
    alpha_decay: float = _setting(
        0.0,
        "kappa: each rule's action learns at alpha / (1 + n)^kappa, n the summed firing "
        "strength of its updates so far; 0 keeps alpha constant (the paper)",
        "float",
        0,
        1,
    )
    exploration: str = _setting(
        "minmax",
        "boltzmann samples Pr(a|l) = softmax(tau HV / sum HV) (the paper); greedy takes the "
        "most probable; minmax samples softmax(tau (HV - min) / (max - min)) per rule, so "
        "tau acts; epsilon takes the action a preference drawn per episode picks, a uniform "
        "random one with probability epsilon",
        "choice",
        choices=EXPLORATIONS,
    )
    epsilon: float = _setting(
        0.1, "with exploration = epsilon: the chance of a uniform random action", "float", 0, 1
    )
    reference: tuple | None = _setting(
        None,
        "reference point R; default -rmax / (1 - gamma)",
        "vec3_or_none",
        -MAX_REFERENCE,
        MAX_REFERENCE,
    )
    preference_measure: str = _setting(
        "linear",
        "how a preference (theta, phi), with unit direction d and weights w = d / sum(d), "
        "picks a point of a set, alike in the pruning to H, the front point G*_l(i) per "
        "training ray and the served action: ray (the paper's) the least distance "
        "|q - R| sin(eta) to the ray from R, ties to the larger projection; linear the "
        "largest w.q; chebyshev the least max_i w_i (z*_i - q_i), z* the set's ideal, ties "
        "to the larger w.q; box PBI in the set's nadir-ideal box, the largest u.d - 5 "
        "|u - (u.d) d|",
        "choice",
        choices=PREFERENCE_MEASURES,
    )

    # --- training and evaluation (docs/algorithm.md, "Evaluation") ---
    episodes: int = _setting(5000, "training episodes", "int", 1, 10_000_000)
    seed: int = _setting(0, "seed of training starts and exploration", "int", 0, 2**63 - 1)
    eval_starts: int = _setting(10, "fixed evaluation starts", "int", 1, 100_000)
    eval_seed: int = _setting(12345, "seed of the fixed evaluation starts", "int", 0, 2**63 - 1)
    probe_every: int = _setting(
        50,
        "episodes between probes of the current policy (greedy episodes of the three axis "
        "preferences from probe_starts held-out starts); 0: no probes",
        "int",
        0,
        10_000_000,
    )
    probe_starts: int = _setting(20, "held-out starts of each probe", "int", 1, 1000)
    train_scenarios: tuple = _setting(
        tuple(SCENARIOS),
        "named scenarios (mofql.scenarios.SCENARIOS) that training episodes draw from, "
        "one uniformly per episode: its pursuer strategy and speed and its starts (the "
        "default: all seven); empty: every episode is the config's own game (its pursuer "
        "and start settings, which otherwise set only the evaluation starts and probes)",
        "scenarios",
    )

    def __post_init__(self) -> None:
        errors = []
        for f in dataclasses.fields(self):
            try:
                object.__setattr__(self, f.name, _validate(f, getattr(self, f.name)))
            except ValueError as error:
                errors.append(str(error))
        if not errors:
            errors.extend(self._cross_field_errors())
        if errors:
            raise ValueError("invalid training config: " + "; ".join(errors))

    def _cross_field_errors(self) -> list[str]:
        errors = []
        n_rules = self.rule_count()
        if n_rules > MAX_RULES:
            errors.append(
                f"the rule grid of inputs {self.inputs!r} has {self._rule_formula()} = "
                f"{n_rules} rules; at most {MAX_RULES} are allowed"
            )
        if self.rays is not None and len(self.rays) != self.n_rays:
            errors.append(
                f"n_rays ({self.n_rays}) must equal the number of rays given in rays "
                f"({len(self.rays)})"
            )
        if self.rays is None and self.ray_layout == "vertices" and self.n_rays < 3:
            errors.append(
                f"ray_layout 'vertices' needs n_rays >= 3, got {self.n_rays} (ray_layout "
                "'spread' places fewer rays)"
            )
        if self.start_evader_y_min > self.start_evader_y_max:
            errors.append("start_evader_y_min must not exceed start_evader_y_max")
        if not 0 <= self.start_evader_x <= self.arena_width:
            errors.append("start_evader_x must lie in the arena [0, arena_width]")
        if self.start_evader_y_min < 0 or self.start_evader_y_max > self.arena_height:
            errors.append("the evader's start y range must lie in the arena [0, arena_height]")
        if not errors:
            # the pursuer starts in the left half of the arena; for the evader start whose
            # farthest such point is nearest, that point must be beyond start_min_distance
            y = min(max(self.arena_height / 2, self.start_evader_y_min), self.start_evader_y_max)
            farthest = max(
                math.hypot(cx - self.start_evader_x, cy - y)
                for cx in (0.0, self.arena_width / 2)
                for cy in (0.0, self.arena_height)
            )
            if self.start_min_distance >= farthest:
                errors.append(
                    f"start_min_distance ({self.start_min_distance:g} m) must be less than "
                    f"{farthest:.3f} m, the farthest a pursuer can start from the evader"
                )
        return errors

    # --- derived quantities ---
    @property
    def ray_angles(self) -> np.ndarray:
        """`(H, 2)` array of each ray's `(theta, phi)`."""
        if self.rays is not None:
            return np.array(self.rays, dtype=np.float64).reshape(-1, 2)
        return layout_angles(self.n_rays, self.ray_layout)

    @property
    def ray_directions(self) -> np.ndarray:
        return directions_of(self.ray_angles)

    @property
    def max_decisions(self) -> int:
        """The decisions of an episode that runs to the time limit: `max_steps` physics steps
        at `decision_interval` per decision, the last cut short when they do not divide."""
        return math.ceil(self.max_steps / self.decision_interval)

    @property
    def actions(self) -> np.ndarray:
        """The steering angle of each action."""
        return np.linspace(-self.max_steering, self.max_steering, self.n_actions)

    @property
    def terminal_bonus(self) -> np.ndarray:
        """`(len(OUTCOMES), 3)` bonus per outcome code (zero for running and timeout)."""
        bonus = np.zeros((len(OUTCOMES), 3))
        for name in BONUS_OUTCOMES:
            bonus[OUTCOMES.index(name)] = getattr(self, f"bonus_{name}")
        return bonus

    @property
    def reference_point(self) -> np.ndarray:
        """The reference point R of all rays and hypervolumes (docs/algorithm.md eq. 9): by default
        `R_i = -(k rmax_i + worst bonus_i) / (1 - gamma)`, with `k` the decision interval (a
        decision's reward sums k steps' rewards) and `rmax` the largest of the games training
        plays (`train_scenarios`), dominated by every reachable Q."""
        if self.reference is not None:
            return np.array(self.reference, dtype=np.float64)
        fastest = max([self.pursuer_speed, *self.training_pursuer_speeds()])
        game = self.game_params()._replace(pursuer_speed=fastest)
        rmax = self.decision_interval * max_step_reward(game)
        return -(rmax + self.worst_bonus) / (1.0 - self.gamma)

    def training_pursuer_speeds(self) -> list[float]:
        """The pursuer speeds of `train_scenarios`."""
        return [SCENARIOS[name].pursuer_speed for name in self.train_scenarios]

    @property
    def worst_bonus(self) -> np.ndarray:
        """Per objective, the largest penalty (as a positive number) of any terminal bonus."""
        return np.maximum(0.0, -self.terminal_bonus.min(axis=0))

    def game_params(self) -> GameParams:
        return GameParams(
            arena_width=self.arena_width,
            arena_height=self.arena_height,
            dt=self.dt,
            wheelbase=self.wheelbase,
            evader_speed=self.evader_speed,
            pursuer_speed=self.pursuer_speed,
            max_steering=self.max_steering,
            target_x=self.target_x,
            target_y=self.target_y,
            target_radius=self.target_radius,
            obstacle_x=self.obstacle_x,
            obstacle_y=self.obstacle_y,
            obstacle_radius=self.obstacle_radius,
            capture_radius=self.capture_radius,
            max_steps=self.max_steps,
            pursuer=PURSUERS[self.pursuer],
            arena_edge=ARENA_EDGES[self.arena_edge],
            terminal_bonus=self.terminal_bonus,
        )

    @property
    def input_names(self) -> tuple[str, ...]:
        """The names of the fuzzy inputs of `inputs`, in order."""
        return INPUT_NAMES[self.inputs]

    def rule_count(self) -> int:
        """The number of rules of the grid: the product of each input's set count."""
        return math.prod(getattr(self, setting) ** power for setting, power in self._powers())

    def _powers(self) -> list[tuple[str, int]]:
        """`(setting, how many inputs use it)` for the set counts of the rule grid."""
        setting = {"distance": "distance_sets", "heading": "angle_sets", "bearing": "bearing_sets"}
        powers: dict[str, int] = {}
        for name in self.input_names:
            key = setting[input_kind(name)]
            powers[key] = powers.get(key, 0) + 1
        return list(powers.items())

    def _rule_formula(self) -> str:
        powers = self._powers()
        names = " * ".join(f"{k}^{n}" if n > 1 else k for k, n in powers)
        values = " * ".join(
            f"{getattr(self, k)}^{n}" if n > 1 else str(getattr(self, k)) for k, n in powers
        )
        return f"{names} = {values}"

    def rule_grid(self) -> RuleGrid:
        return make_rule_grid(
            distance_range=(0.0, self.distance_max),
            distance_sets=self.distance_sets,
            angle_range=(-self.angle_max, self.angle_max),
            angle_sets=self.angle_sets,
            membership=self.membership,
            inputs=self.inputs,
            bearing_sets=self.bearing_sets,
        )

    # --- construction and serialisation ---
    @classmethod
    def preset(cls, name: str, **overrides: Any) -> TrainConfig:
        """`default` (the project's defaults) or `paper` (the paper's values: 1000
        episodes, alpha 0.01, a decision every step, leaving the arena ends the episode, the
        preference measure "ray", the inputs "paper", Boltzmann exploration with the
        sum-normalised hypervolumes, tau 2, gamma 0.9, H 10; set explicitly so that a change
        of the project's defaults leaves the paper preset the paper)."""
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
        values: dict[str, Any] = dict(PAPER_PRESET) if name == "paper" else {}
        values.update(overrides)
        return cls.from_dict(values)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> TrainConfig:
        """A config from a mapping of field names; unknown names are refused."""
        if not isinstance(values, dict):
            raise ValueError(f"a training config must be a mapping, got {type(values).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            named = ", ".join(_with_suggestion(name, known) for name in unknown)
            raise ValueError(f"invalid training config: unknown field(s) {named}")
        return cls(**values)

    @classmethod
    def from_stored(cls, values: Any) -> TrainConfig:
        """A config read back from storage (a policy file, a checkpoint, a job's row): a
        setting it lacks is older than the stored run, which was therefore trained with
        `BEFORE_SETTING`'s value, not today's default."""
        if isinstance(values, dict):
            values = {**BEFORE_SETTING, **values}
        return cls.from_dict(values)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types: tuples become lists."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                value = json.loads(json.dumps(value))
            out[f.name] = value
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        try:
            values = json.loads(text)
        except json.JSONDecodeError as error:
            raise ValueError(f"training config is not valid JSON: {error}") from None
        return cls.from_dict(values)

    def replace(self, **changes: Any) -> TrainConfig:
        return self.from_dict({**self.to_dict(), **changes})


def closest_field(name: Any, known: Collection[str] | None = None) -> str | None:
    """The field name (of `known`, by default TrainConfig's) closest to a mistyped `name`,
    if one is close: `n_ray` -> `n_rays`; else None."""
    names = sorted(FIELD_NAMES if known is None else known)
    close = difflib.get_close_matches(str(name), names, n=1, cutoff=0.6)
    return close[0] if close else None


def _with_suggestion(name: Any, known: Collection[str]) -> str:
    """`name`, and the closest field name when one is close: `n_ray (did you mean n_rays?)`."""
    close = closest_field(name, known)
    return f"{name} (did you mean {close}?)" if close else str(name)


def fields_documentation() -> list[tuple[str, Any, str]]:
    """(name, default, description) of every setting, for docs and `--help`."""
    return [(f.name, f.default, f.metadata["doc"]) for f in dataclasses.fields(TrainConfig)]


# ---------------------------------------------------------------------------------------
# validation of one field
# ---------------------------------------------------------------------------------------


def _check_range(name: str, value: float, meta: Mapping[str, Any]) -> None:
    low, high = meta["low"], meta["high"]
    if low is not None:
        if meta.get("open_low") and value <= low:
            raise ValueError(f"{name} must be greater than {low}, got {value!r}")
        if value < low:
            raise ValueError(f"{name} must be at least {low}, got {value!r}")
    if high is not None:
        if meta.get("open_high") and value >= high:
            raise ValueError(f"{name} must be less than {high}, got {value!r}")
        if value > high:
            raise ValueError(f"{name} must be at most {high}, got {value!r}")


def _vector(
    name: str, value: Any, length: int, meta: Mapping[str, Any] | None = None
) -> tuple[float, ...]:
    """`length` finite numbers, each within `meta`'s bounds when given."""
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != length:
        raise ValueError(f"{name} must be a list of {length} numbers, got {value!r}")
    numbers = tuple(finite_number(f"{name}[{i}]", v) for i, v in enumerate(value))
    if meta is not None:
        for i, number in enumerate(numbers):
            _check_range(f"{name}[{i}]", number, meta)
    return numbers


def _validate(f: dataclasses.Field, value: Any) -> Any:
    name, meta = f.name, f.metadata
    kind = meta["kind"]
    if kind == "float":
        number = finite_number(name, value)
        _check_range(name, number, meta)
        return number
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int | np.integer):
            raise ValueError(f"{name} must be an integer, got {value!r}")
        _check_range(name, int(value), meta)
        return int(value)
    if kind == "choice":
        if value not in meta["choices"]:
            raise ValueError(f"{name} must be one of {', '.join(meta['choices'])}, got {value!r}")
        return value
    if kind == "vec3":
        return _vector(name, value, 3, meta)
    if kind == "vec3_or_none":
        return None if value is None else _vector(name, value, 3, meta)
    if kind == "rays":
        if value is None:
            return None
        if isinstance(value, str) or not hasattr(value, "__len__") or len(value) == 0:
            raise ValueError(f"{name} must be a non-empty list of [theta, phi] pairs or null")
        pairs = []
        for i, pair in enumerate(value):
            theta, phi = _vector(f"{name}[{i}]", pair, 2)
            pairs.append((angle(theta, f"{name}[{i}] theta"), angle(phi, f"{name}[{i}] phi")))
        return tuple(pairs)
    if kind == "scenarios":
        if isinstance(value, str) or not hasattr(value, "__iter__"):
            raise ValueError(f"{name} must be a list of scenario names, got {value!r}")
        names = tuple(value)
        for item in names:
            if not isinstance(item, str) or item not in SCENARIOS:
                raise ValueError(
                    f"{name}: unknown scenario {item!r}; choose from {', '.join(SCENARIOS)}"
                )
        if len(set(names)) != len(names):
            raise ValueError(f"{name} names a scenario twice: {list(names)!r}")
        return names
    raise AssertionError(f"unknown setting kind {kind}")


FIELD_NAMES = frozenset(f.name for f in dataclasses.fields(TrainConfig))
