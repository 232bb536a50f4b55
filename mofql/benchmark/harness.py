"""The comparison harness: every method on the same held-out starts, seeds and preferences.

- **Starts**: `held_out_starts(config, n, seed)` draws from a generator of its own (a
  three-number seed, where training draws from `(seed, episode)` and the training metric's
  starts from `(eval_seed,)`), so no evaluation start is a training start.
- **Preferences**: the paper's 5 x 5 grid of `(theta, phi)` and the three axis
  preferences: evade only `(pi/2, 0)`, target only `(pi/2, pi/2)`, obstacle only `(0, 0)`.
- **Methods** (`METHOD_NAMES`): MO-FQL with the project's defaults (`mofql`) and with the
  paper's preset (`paper`), one run per seed serving every preference; scalarised fuzzy
  Q-learning, one run per preference's weight vector, with the MO-FQL run's steps split
  over its runs (`scalarised`) or each run given all of them (`scalarised-each`);
  MORL-Baselines' Envelope Q-learning for the MO-FQL run's steps (`morl-baselines`, rows
  named `envelope`; needs the `baselines` extra); and the full-state controllers
  (`controllers`), which learn nothing and see more.
- **Evaluation game**: the project's default scenario (`--eval-set` changes it) without
  terminal bonuses (a method may train with bonuses, it is measured on the game itself);
  every episode is greedy.
  Returns are discounted by `discount` per step (0.99 by default, the same for every
  method, whatever it trained with).

`compare(settings)` trains and evaluates everything and returns the rows (one per method,
seed and preference) with the fronts; `mofql.benchmark.report` turns them into tables,
figures and verdicts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np

from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.evaluation import (
    AXES,
    DISCOUNT,
    QUALITY_REFERENCE,
    held_out_starts,
    measurement_config,
    play_preferences,
)
from mofql.game import OUTCOMES
from mofql.paper import PAPER_PHIS, PAPER_THETAS
from mofql.pareto import directions_of
from mofql.plots import _angle
from mofql.rollouts import RULE_TABLE, Episodes, play_batch
from mofql.train import run

METHOD_NAMES = (
    "mofql",
    "paper",
    "scalarised",
    "scalarised-each",
    "morl-baselines",
    "controllers",
)
DEFAULT_METHODS = ("mofql", "paper", "scalarised", "controllers")
# the paper's sweeps restated on the harness: each setting varied alone from the paper preset
# (gamma 0.9, tau 2, H 10); H stops at 20 to keep the comparison within half an hour
CLAIM_GRID = {
    "gamma": (0.9, 0.7, 0.5, 0.3, 0.1),
    "tau": (1.0, 2.0, 5.0, 10.0, 20.0),
    "n_rays": (5, 10, 20),
}
OUTCOME_NAMES = OUTCOMES[1:]  # target, captured, collision, out_of_bounds, timeout


@dataclass(frozen=True)
class Preference:
    label: str
    theta: float
    phi: float

    @property
    def in_grid(self) -> bool:
        return not self.label.endswith(" only")


def preferences() -> list[Preference]:
    """The paper's grid (rows theta, columns phi, as its figure) and the three axes."""
    grid = [
        Preference(f"θ={_angle(t)} φ={_angle(p)}", t, p) for t in PAPER_THETAS for p in PAPER_PHIS
    ]
    return grid + [Preference(label, t, p) for label, (t, p) in AXES.items()]


@dataclass(frozen=True)
class Settings:
    """What one comparison runs."""

    methods: tuple[str, ...] = DEFAULT_METHODS
    seeds: int = 5
    episodes: int | None = None  # of MO-FQL and the paper preset; None: each its own default
    starts: int = 200
    start_seed: int = 0
    discount: float = 0.99
    mofql_overrides: dict[str, Any] = field(default_factory=dict)
    workers: int = 2
    claims: bool = False  # also the paper preset over CLAIM_GRID (the paper's sweeps)
    evaluation_overrides: dict[str, Any] = field(default_factory=dict)  # of the game

    def __post_init__(self) -> None:
        unknown = sorted(set(self.methods) - set(METHOD_NAMES))
        if unknown or not self.methods:
            raise ValueError(
                f"unknown method(s) {', '.join(unknown) or '(none given)'}; "
                f"choose from {', '.join(METHOD_NAMES)}"
            )
        for name in ("seeds", "episodes", "starts", "workers"):
            value = getattr(self, name)
            if name == "episodes" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not 0.0 < self.discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {self.discount!r}")
        self.mofql_config(0)  # a bad override fails here, before anything runs
        self.evaluation_config()

    def mofql_config(self, seed: int) -> TrainConfig:
        values = {**self._episodes, **self.mofql_overrides, "seed": seed}
        return TrainConfig.preset("default", **values)

    def paper_config(self, seed: int, **changes: Any) -> TrainConfig:
        return TrainConfig.preset("paper", **{**self._episodes, "seed": seed, **changes})

    @property
    def _episodes(self) -> dict[str, int]:
        return {} if self.episodes is None else {"episodes": self.episodes}

    def evaluation_config(self) -> TrainConfig:
        """The game every method is measured in: the default scenario (changed by
        `evaluation_overrides`), without terminal bonuses."""
        return measurement_config(TrainConfig.from_dict(dict(self.evaluation_overrides)))


@dataclass
class Row:
    """One method, seed and preference, measured on the held-out starts."""

    method: str
    seed: int
    preference: str
    theta: float
    phi: float
    episodes: int  # training episodes (0 for a controller)
    train_steps: int  # environment steps of training (of this preference's run)
    train_seconds: float
    outcome_counts: dict[str, int]
    starts: int
    mean_least_obstacle_distance: float
    mean_steps: float
    mean_return: tuple[float, ...]  # (evade, target, obstacle)
    mean_discounted_return: tuple[float, ...]

    def rate(self, outcome: str) -> float:
        return self.outcome_counts[outcome] / self.starts


def _angles(prefs: Sequence[Preference]) -> list[tuple[float, float]]:
    return [(p.theta, p.phi) for p in prefs]


def _rows(
    method: str,
    seed: int,
    prefs: Sequence[Preference],
    episodes: Episodes,
    budget: Sequence[tuple[int, int, float]],
) -> list[Row]:
    rows = []
    for p, pref in enumerate(prefs):
        n_episodes, steps, seconds = budget[p]
        rows.append(
            Row(
                method=method,
                seed=seed,
                preference=pref.label,
                theta=pref.theta,
                phi=pref.phi,
                episodes=n_episodes,
                train_steps=steps,
                train_seconds=seconds,
                outcome_counts=episodes.outcome_counts(p),
                starts=int(episodes.outcomes.shape[1]),
                mean_least_obstacle_distance=float(episodes.least_obstacle_distance[p].mean()),
                mean_steps=float(episodes.steps[p].mean()),
                mean_return=tuple(float(v) for v in episodes.returns[p].mean(axis=0)),
                mean_discounted_return=tuple(
                    float(v) for v in episodes.discounted_returns[p].mean(axis=0)
                ),
            )
        )
    return rows


def _train_mofql(config: TrainConfig, method: str, settings: Settings, starts) -> list[Row]:
    began = time.perf_counter()
    result = run(config)
    seconds = time.perf_counter() - began
    prefs = preferences()
    game = settings.evaluation_config().game_params()
    episodes = play_preferences(result.policy, _angles(prefs), starts, settings.discount, game)
    budget = [(result.episodes_done, result.steps, seconds)] * len(prefs)
    return _rows(method, config.seed, prefs, episodes, budget)


def _weight_runs(prefs: Sequence[Preference]) -> tuple[list[int], list[int]]:
    """The scalarised runs the preferences need: one per distinct ray direction (the grid's
    theta = 0 row is one direction). Returns (a preference of each run, each preference's
    run)."""
    directions = np.round(directions_of(_angles(prefs)), 12)
    first: dict[tuple[float, ...], int] = {}
    run_of = []
    for d in directions:
        run_of.append(first.setdefault(tuple(d), len(first)))
    representatives = [run_of.index(k) for k in range(len(first))]
    return representatives, run_of


def _train_scalarised(
    config: TrainConfig, method: str, settings: Settings, starts, total_steps: int
) -> list[Row]:
    """One scalarised FQL run per weight vector of the preferences: `total_steps`
    environment steps for all runs together, split evenly."""
    from mofql.benchmark.scalarised import train_scalarised

    prefs = preferences()
    representatives, run_of = _weight_runs(prefs)
    runs = len(representatives)
    trained = []
    for k, index in enumerate(representatives):
        steps = total_steps // runs + (1 if k < total_steps % runs else 0)
        began = time.perf_counter()
        policy = train_scalarised(config, prefs[index].theta, prefs[index].phi, total_steps=steps)
        trained.append((policy, time.perf_counter() - began))
    tables = np.array([trained[k][0].rule_actions() for k in run_of])
    episodes = play_batch(
        config, starts, settings.discount, tables, game=settings.evaluation_config().game_params()
    )
    budget = [(trained[k][0].episodes, trained[k][0].steps, trained[k][1]) for k in run_of]
    return _rows(method, config.seed, prefs, episodes, budget)


def _controllers(settings: Settings, starts) -> list[Row]:
    config = settings.evaluation_config()
    rows = []
    for name, code in CONTROLLERS.items():
        episodes = play_batch(config, starts, settings.discount, controller=code)
        pref = Preference("full state", math.nan, math.nan)
        rows += _rows(name, 0, [pref], episodes, [(0, 0, 0.0)])
    return rows


def _seed_task(settings: Settings, seed: int, starts) -> list[Row]:
    """Every learning method of one seed (the scalarised runs need the MO-FQL run's steps)."""
    rows: list[Row] = []
    budget = 0  # the MO-FQL run's steps: the budget of the other learners
    if {"mofql", "scalarised", "scalarised-each", "morl-baselines"} & set(settings.methods):
        mofql_rows = _train_mofql(settings.mofql_config(seed), "mofql", settings, starts)
        budget = mofql_rows[0].train_steps
        if "mofql" in settings.methods:
            rows += mofql_rows
    if "paper" in settings.methods:
        rows += _train_mofql(settings.paper_config(seed), "paper", settings, starts)
    # the scalarised runs learn in the MO-FQL run's game, with its rules and actions
    scalar_config = settings.mofql_config(seed)
    if "scalarised" in settings.methods:
        rows += _train_scalarised(scalar_config, "scalarised", settings, starts, budget)
    if "scalarised-each" in settings.methods:
        runs = len(_weight_runs(preferences())[0])
        rows += _train_scalarised(scalar_config, "scalarised-each", settings, starts, budget * runs)
    if "morl-baselines" in settings.methods:
        rows += _train_envelope(scalar_config, settings, starts, budget)
    return rows


def _train_envelope(config: TrainConfig, settings: Settings, starts, budget: int) -> list[Row]:
    """MORL-Baselines' Envelope Q-learning for the MO-FQL run's steps: one agent per seed
    serving every preference (the `baselines` extra)."""
    from mofql.benchmark.morl_baselines import train_and_play

    prefs = preferences()
    episodes, seconds = train_and_play(
        config,
        prefs,
        starts,
        settings.discount,
        budget,
        config.seed,
        play_config=settings.evaluation_config(),
    )
    return _rows("envelope", config.seed, prefs, episodes, [(0, budget, seconds)] * len(prefs))


@dataclass
class Comparison:
    settings: Settings
    rows: list[Row]
    starts: np.ndarray
    wall_time: float


def claim_label(name: str, value: float) -> str:
    """The method name of a claim cell: `paper gamma=0.5`."""
    return f"paper {name}={value:g}"


def claim_cells() -> list[tuple[str, str, float]]:
    """`(label, setting, value)` of every cell of `CLAIM_GRID` but the paper preset itself
    (which the `paper` method measures)."""
    base = TrainConfig.preset("paper")
    return [
        (claim_label(name, value), name, value)
        for name, values in CLAIM_GRID.items()
        for value in values
        if value != getattr(base, name)
    ]


def _claim_task(settings: Settings, seed: int, starts, label: str, name: str, value) -> list[Row]:
    return _train_mofql(settings.paper_config(seed, **{name: value}), label, settings, starts)


def compare(settings: Settings, progress: Callable[[str], None] | None = None) -> Comparison:
    """Train and evaluate every method of `settings` (seeds, and claim cells, on
    `settings.workers` processes) on the same held-out starts."""
    say = progress or (lambda _message: None)
    began = time.perf_counter()
    starts = held_out_starts(settings.evaluation_config(), settings.starts, settings.start_seed)
    rows: list[Row] = []
    if "controllers" in settings.methods:
        rows += _controllers(settings, starts)
        say("controllers evaluated")
    tasks: list[tuple[str, Callable[..., list[Row]], tuple]] = []
    if any(m != "controllers" for m in settings.methods):
        tasks += [(f"seed {s}", _seed_task, (settings, s, starts)) for s in range(settings.seeds)]
    if settings.claims:
        tasks += [
            (f"{label} seed {s}", _claim_task, (settings, s, starts, label, name, value))
            for label, name, value in claim_cells()
            for s in range(settings.seeds)
        ]
    if settings.workers == 1:
        for k, (what, task, args) in enumerate(tasks):
            rows += task(*args)
            say(f"{what} done ({k + 1} of {len(tasks)})")
    elif tasks:
        with ProcessPoolExecutor(settings.workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(task, *args): what for what, task, args in tasks}
            for k, future in enumerate(as_completed(futures)):
                rows += future.result()
                say(f"{futures[future]} done ({k + 1} of {len(tasks)})")
    order = {name: i for i, name in enumerate(METHOD_NAMES)}
    rows.sort(key=lambda r: (order.get(r.method, len(order)), r.method, r.seed))
    return Comparison(settings, rows, starts, time.perf_counter() - began)


__all__ = [
    "AXES",
    "CLAIM_GRID",
    "METHOD_NAMES",
    "RULE_TABLE",
    "Comparison",
    "Preference",
    "Row",
    "Settings",
    "compare",
    "held_out_starts",
    "preferences",
]


EVALUATION_STARTS = 200  # the held-out starts of a stored evaluation (evaluate_policy)


def evaluate_policy(
    policy, starts: int = EVALUATION_STARTS, start_seed: int = 0, discount: float = DISCOUNT
) -> dict[str, Any]:
    """The harness's measurement of one MO-FQL policy (what `mofql compare --policy FILE`
    reports and a finished job stores), in the policy's own game without its bonuses:
    every preference of `preferences()` from the held-out starts, the return front's
    metrics from `QUALITY_REFERENCE`, and the headline figures. Plain JSON types."""
    from mofql.benchmark.metrics import expected_utility, sparsity, wilson_interval
    from mofql.evaluation import simplex_weights
    from mofql.pareto import hypervolume, non_dominated

    game = measurement_config(policy.config)
    held_out = held_out_starts(game, starts, start_seed)
    prefs = preferences()
    episodes = play_preferences(policy, _angles(prefs), held_out, discount, game.game_params())
    rows = _rows("policy", policy.config.seed, prefs, episodes, [(0, 0, 0.0)] * len(prefs))
    points = np.array([r.mean_discounted_return for r in rows])
    front = non_dominated(points)
    front_hypervolume = hypervolume(front, QUALITY_REFERENCE)
    table = []
    for r in rows:
        intervals = {o: wilson_interval(r.outcome_counts[o], r.starts) for o in OUTCOME_NAMES}
        table.append(
            {
                "preference": r.preference,
                "theta": r.theta,
                "phi": r.phi,
                "outcome_counts": r.outcome_counts,
                "outcome_rates": {o: r.rate(o) for o in OUTCOME_NAMES},
                "outcome_intervals": {o: list(v) for o, v in intervals.items()},
                "mean_least_obstacle_distance": r.mean_least_obstacle_distance,
                "mean_steps": r.mean_steps,
                "mean_return": list(r.mean_return),
                "mean_discounted_return": list(r.mean_discounted_return),
            }
        )
    by_label = {r.preference: r for r in rows}
    return {
        "starts": starts,
        "start_seed": start_seed,
        "discount": discount,
        "preferences": table,
        "front": {
            "points": front.tolist(),
            "reference": list(QUALITY_REFERENCE),
            "hypervolume": front_hypervolume,
            "expected_utility": expected_utility(front, simplex_weights()),
            "sparsity": sparsity(front),
            "cardinality": int(front.shape[0]),
        },
        "headline": {
            "target_only_target_rate": by_label["target only"].rate("target"),
            "obstacle_only_collision_rate": by_label["obstacle only"].rate("collision"),
            "evade_only_capture_rate": by_label["evade only"].rate("captured"),
            "return_hypervolume": front_hypervolume,
        },
    }
