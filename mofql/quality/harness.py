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
  MORL-Baselines' Envelope Q-learning and GPI-LS, one agent each per seed serving every
  preference, for as many decisions as make the MO-FQL run's physics steps, or
  `baselines_steps` decisions (`morl-baselines`, rows named `envelope` and `gpi-ls`,
  counting physics steps as MO-FQL's do; needs the `baselines` extra); and the full-state
  controllers (`controllers`), which learn nothing and see more.
- **Evaluation game**: the project's default scenario (`--eval-set` changes it) without
  terminal bonuses (a method may train with bonuses, it is measured on the game itself);
  every episode is greedy.
  Returns are discounted by `discount` per step (0.99 by default, the same for every
  method, whatever it trained with).

`compare(settings)` trains and evaluates everything and returns the rows (one per method,
seed and preference) with the fronts; `mofql.quality.report` turns them into tables,
figures and verdicts.
"""

from __future__ import annotations

import dataclasses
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
    START_STREAMS,
    held_out_starts,
    measurement_config,
    simplex_weights,
)
from mofql.game import OUTCOMES
from mofql.paper import PAPER_PHIS, PAPER_THETAS
from mofql.pareto import directions_of
from mofql.planner import PlannerSettings, decide, plan
from mofql.plots import angle_label
from mofql.rollouts import RULE_TABLE, Episodes, play_batch
from mofql.scenarios import SCENARIOS
from mofql.train import run

METHOD_NAMES = (
    "mofql",
    "paper",
    "scalarised",
    "scalarised-each",
    "morl-baselines",
    "controllers",
    "planner",
)
DEFAULT_METHODS = ("mofql", "paper", "scalarised", "scalarised-each", "controllers", "planner")
MAIN_SCENARIO = "standard"  # the scenario the defaults train on: every report's first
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
        Preference(f"θ={angle_label(t)} φ={angle_label(p)}", t, p)
        for t in PAPER_THETAS
        for p in PAPER_PHIS
    ]
    return grid + [Preference(label, t, p) for label, (t, p) in AXES.items()]


def check_stream(stream: str, final: bool) -> None:
    """Refuse an unknown start stream, and the test stream unless for the final report:
    whatever chooses (an ablation, a learning curve, the defaults) reads `selection`."""
    if stream not in START_STREAMS:
        raise ValueError(
            f"unknown start stream {stream!r}; choose one of {', '.join(START_STREAMS)}"
        )
    if stream == "test" and not final:
        raise ValueError(
            "the test stream is for the final report alone: settings are chosen on the "
            "selection stream (the final report asks for it: --final, Settings(final=True))"
        )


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
    # the scenarios of mofql.scenarios measured beside the standard one (the robustness
    # table); every method is measured in each, the learners as trained
    scenarios: tuple[str, ...] = ()
    stream: str = "selection"  # of START_STREAMS; `test` only with `final`
    final: bool = False  # the final report, which alone may read the test stream
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    # environment steps (decisions) of each MORL-Baselines agent's training per seed; None:
    # as many decisions as make the MO-FQL run's physics steps (a smaller budget keeps the
    # deep agents within a CPU machine's hour)
    baselines_steps: int | None = None

    def __post_init__(self) -> None:
        unknown = sorted(set(self.methods) - set(METHOD_NAMES))
        if unknown or not self.methods:
            raise ValueError(
                f"unknown method(s) {', '.join(unknown) or '(none given)'}; "
                f"choose from {', '.join(METHOD_NAMES)}"
            )
        for name in ("seeds", "episodes", "starts", "workers", "baselines_steps"):
            value = getattr(self, name)
            if name in ("episodes", "baselines_steps") and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.baselines_steps is not None and "morl-baselines" not in self.methods:
            raise ValueError("baselines_steps is the budget of the morl-baselines method alone")
        if not 0.0 < self.discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {self.discount!r}")
        check_stream(self.stream, self.final)
        unknown = sorted(set(self.scenarios) - set(SCENARIOS))
        if unknown:
            raise ValueError(
                f"unknown scenario(s) {', '.join(unknown)}; choose from {', '.join(SCENARIOS)}"
            )
        if MAIN_SCENARIO in self.scenarios or len(set(self.scenarios)) != len(self.scenarios):
            raise ValueError(
                f"scenarios are measured beside {MAIN_SCENARIO!r}, each once: got "
                f"{', '.join(self.scenarios)}"
            )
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

    def evaluation_config(self, scenario: str = MAIN_SCENARIO) -> TrainConfig:
        """The game every method is measured in: the default scenario (changed by
        `evaluation_overrides`) with `scenario`'s pursuer, without terminal bonuses."""
        base = measurement_config(TrainConfig.from_dict(dict(self.evaluation_overrides)))
        if scenario == MAIN_SCENARIO:
            return base
        return SCENARIOS[scenario].apply(base)

    @property
    def all_scenarios(self) -> tuple[str, ...]:
        return (MAIN_SCENARIO, *self.scenarios)

    def held_out(self) -> dict[str, np.ndarray]:
        """Each scenario's held-out starts, from the settings' stream."""
        return {
            name: held_out_starts(
                self.evaluation_config(name),
                self.starts,
                self.start_seed,
                self.stream,
                None if name == MAIN_SCENARIO else SCENARIOS[name],
            )
            for name in self.all_scenarios
        }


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
    scenario: str = MAIN_SCENARIO
    # per start: the outcome code and the discounted return (for the paired comparisons)
    start_outcomes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    start_returns: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)

    def rate(self, outcome: str) -> float:
        return self.outcome_counts[outcome] / self.starts


def preference_angles(prefs: Sequence[Preference]) -> list[tuple[float, float]]:
    return [(p.theta, p.phi) for p in prefs]


def method_rows(
    method: str,
    seed: int,
    prefs: Sequence[Preference],
    episodes: Episodes,
    budget: Sequence[tuple[int, int, float]],
    scenario: str = MAIN_SCENARIO,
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
                scenario=scenario,
                start_outcomes=episodes.outcomes[p].copy(),
                start_returns=episodes.discounted_returns[p].copy(),
            )
        )
    return rows


def _scenario_rows(
    method: str,
    seed: int,
    config: TrainConfig,
    tables: np.ndarray,
    settings: Settings,
    held: dict[str, np.ndarray],
    budget: Sequence[tuple[int, int, float]],
) -> list[Row]:
    """The rule tables of every preference (`(P, rules)` of `config`'s grid) played from
    each scenario's held-out starts in its game."""
    rows = []
    for name, starts in held.items():
        game = settings.evaluation_config(name).game_params()
        episodes = play_batch(config, starts, settings.discount, tables, game=game)
        rows += method_rows(method, seed, preferences(), episodes, budget, name)
    return rows


def _train_mofql(config: TrainConfig, method: str, settings: Settings, held) -> list[Row]:
    began = time.perf_counter()
    result = run(config)
    seconds = time.perf_counter() - began
    prefs = preferences()
    tables = np.array([result.policy.rule_actions(p.theta, p.phi) for p in prefs])
    budget = [(result.episodes_done, result.steps, seconds)] * len(prefs)
    return _scenario_rows(method, config.seed, config, tables, settings, held, budget)


def _weight_runs(prefs: Sequence[Preference]) -> tuple[list[int], list[int]]:
    """The scalarised runs the preferences need: one per distinct ray direction (the grid's
    theta = 0 row is one direction). Returns (a preference of each run, each preference's
    run)."""
    directions = np.round(directions_of(preference_angles(prefs)), 12)
    first: dict[tuple[float, ...], int] = {}
    run_of = []
    for d in directions:
        run_of.append(first.setdefault(tuple(d), len(first)))
    representatives = [run_of.index(k) for k in range(len(first))]
    return representatives, run_of


def _train_scalarised(
    config: TrainConfig, method: str, settings: Settings, held, total_steps: int
) -> list[Row]:
    """One scalarised FQL run per weight vector of the preferences: `total_steps`
    environment steps for all runs together, split evenly."""
    from mofql.quality.scalarised import train_scalarised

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
    budget = [(trained[k][0].episodes, trained[k][0].steps, trained[k][1]) for k in run_of]
    return _scenario_rows(method, config.seed, config, tables, settings, held, budget)


def _controllers(settings: Settings, held) -> list[Row]:
    rows = []
    for scenario, starts in held.items():
        config = settings.evaluation_config(scenario)
        for name, code in CONTROLLERS.items():
            episodes = play_batch(config, starts, settings.discount, controller=code)
            pref = Preference("full state", math.nan, math.nan)
            rows += method_rows(name, 0, [pref], episodes, [(0, 0, 0.0)], scenario)
    return rows


def _seed_task(settings: Settings, seed: int, held) -> list[Row]:
    """Every learning method of one seed (the scalarised runs need the MO-FQL run's steps,
    and so do the MORL-Baselines agents unless `baselines_steps` sets theirs: then they are
    tasks of their own, `_baselines_task`)."""
    rows: list[Row] = []
    budget = 0  # the MO-FQL run's steps: the budget of the other learners
    needs_budget = {"mofql", "scalarised", "scalarised-each"}
    if settings.baselines_steps is None:
        needs_budget.add("morl-baselines")
    if needs_budget & set(settings.methods):
        mofql_rows = _train_mofql(settings.mofql_config(seed), "mofql", settings, held)
        budget = mofql_rows[0].train_steps
        if "mofql" in settings.methods:
            rows += mofql_rows
    if "paper" in settings.methods:
        rows += _train_mofql(settings.paper_config(seed), "paper", settings, held)
    # the scalarised runs learn in the MO-FQL run's game, with its rules and actions
    scalar_config = settings.mofql_config(seed)
    if "scalarised" in settings.methods:
        rows += _train_scalarised(scalar_config, "scalarised", settings, held, budget)
    if "scalarised-each" in settings.methods:
        runs = len(_weight_runs(preferences())[0])
        rows += _train_scalarised(scalar_config, "scalarised-each", settings, held, budget * runs)
    if "morl-baselines" in settings.methods and settings.baselines_steps is None:
        from mofql.quality.morl_baselines import METHODS

        # as many decisions as make the MO-FQL run's physics steps, k to a decision
        decisions = -(-budget // scalar_config.decision_interval)
        rows += _train_morl_baselines(scalar_config, settings, held, decisions, METHODS)
    return rows


def _baselines_task(settings: Settings, seed: int, held, method: str) -> list[Row]:
    """One MORL-Baselines agent of one seed for `settings.baselines_steps`: a budget of its
    own frees it from the MO-FQL run, so it is a task of its own on the pool."""
    assert settings.baselines_steps is not None
    config = settings.mofql_config(seed)
    return _train_morl_baselines(config, settings, held, settings.baselines_steps, (method,))


def _train_morl_baselines(
    config: TrainConfig, settings: Settings, held, decisions: int, methods: Sequence[str]
) -> list[Row]:
    """MORL-Baselines' agents of `methods` (Envelope Q-learning, GPI-LS) for `decisions`
    environment steps each: one agent of each per seed serving every preference (the
    `baselines` extra), learning in the MO-FQL run's game and measured in the standard
    scenario."""
    from mofql.quality.morl_baselines import train_and_play

    prefs = preferences()
    starts = held[MAIN_SCENARIO]
    rows = []
    for method in methods:
        result = train_and_play(
            config,
            prefs,
            starts,
            settings.discount,
            decisions,
            config.seed,
            play_config=settings.evaluation_config(),
            method=method,
        )
        # the rows count physics steps, as MO-FQL's do
        cost = (result.episodes, result.physics_steps, result.seconds)
        rows += method_rows(method, config.seed, prefs, result.played, [cost] * len(prefs))
    return rows


def preference_weights_of(prefs: Sequence[Preference]) -> np.ndarray:
    """`(P, 3)` the weight vector of each preference (its ray direction summing to 1)."""
    from mofql.quality.scalarised import preference_weights

    return np.array([preference_weights(p.theta, p.phi) for p in prefs])


@dataclass(frozen=True)
class YardstickPart:
    """One piece of the planner's answers in one scenario: `decisions` (winnable and
    evadable per start) or a block of the simplex weights' mean planned returns."""

    scenario: str
    part: str  # "decisions", "simplex" or "convergence"
    values: tuple[np.ndarray, ...]
    seconds: float


@dataclass
class Yardstick:
    """The planner's answers in one scenario (`mofql.quality.yardstick` uses them)."""

    winnable: np.ndarray  # (S,) bool
    evadable: np.ndarray  # (S,) bool
    simplex_returns: np.ndarray | None  # (66, 3) mean discounted return per simplex weight
    seconds: float  # planning time of the decisions and the simplex, CPU seconds of one core
    # beam width -> the mean over the preferences and the first CONVERGENCE_STARTS starts of
    # the planned scalarised return: how much a narrower or a wider beam would change
    convergence: dict[int, float] = field(default_factory=dict)


def _planned_config(settings: Settings) -> TrainConfig:
    """The decisions the planner plans over: the MO-FQL run's actions and interval."""
    return settings.mofql_config(0)


def _planner_rows(settings: Settings, scenario: str, starts) -> list[Row]:
    """The planner at every preference of `preferences()`, as rows of the method planner."""
    began = time.process_time()
    prefs = preferences()
    game = settings.evaluation_config(scenario).game_params()
    plans = plan(
        _planned_config(settings),
        starts,
        preference_weights_of(prefs),
        settings.discount,
        game,
        settings.planner,
    )
    budget = [(0, 0, time.process_time() - began)] * len(prefs)
    return method_rows("planner", 0, prefs, plans.episodes(), budget, scenario)


def _planner_part(settings: Settings, scenario: str, starts, part: str, block) -> YardstickPart:
    began = time.process_time()
    config = _planned_config(settings)
    game = settings.evaluation_config(scenario).game_params()
    if part == "decisions":
        decisions = decide(config, starts, settings.discount, game, settings.planner)
        values: tuple[np.ndarray, ...] = (decisions.winnable, decisions.evadable)
    elif part == "convergence":
        weights = preference_weights_of(preferences())
        beam = settings.planner.beam
        scores = []
        # the report's own width is the planner rows' plans (`_with_own_width`)
        for width in (max(1, beam // 2), beam * 4):
            planner = dataclasses.replace(settings.planner, beam=width)
            few = starts[:CONVERGENCE_STARTS]
            plans = plan(config, few, weights, settings.discount, game, planner)
            scores.append((width, float(plans.scalarised(weights).mean())))
        values = (np.array(scores),)
    else:
        weights = simplex_weights()[block]
        plans = plan(config, starts, weights, settings.discount, game, settings.planner)
        values = (plans.discounted_returns.mean(axis=1),)
    return YardstickPart(scenario, part, values, time.process_time() - began)


SIMPLEX_BLOCKS = 3  # the simplex weights' plans in this many tasks, to spread them on workers
CONVERGENCE_STARTS = 40  # the starts on which a half and a four times wider beam are tried


def _with_own_width(parts: list[YardstickPart], rows: Sequence[Row], beam: int) -> None:
    """Add to the convergence part the score of the report's own beam width: the planner
    rows' mean scalarised return over the preferences and the first CONVERGENCE_STARTS
    starts, the same plans the convergence part would otherwise make again."""
    planned = [r for r in rows if r.method == "planner" and r.scenario == MAIN_SCENARIO]
    weights = preference_weights_of(preferences())
    by_label = {r.preference: r for r in planned}
    for k, part in enumerate(parts):
        if part.part != "convergence" or part.scenario != MAIN_SCENARIO or not planned:
            continue
        returns = np.array(
            [by_label[p.label].start_returns[:CONVERGENCE_STARTS] for p in preferences()]
        )
        score = float((returns * weights[:, None, :]).sum(axis=2).mean())
        values = np.vstack([part.values[0], [[beam, score]]])
        parts[k] = dataclasses.replace(part, values=(values[np.argsort(values[:, 0])],))


def _yardsticks(parts: Sequence[YardstickPart]) -> dict[str, Yardstick]:
    out = {}
    for scenario in dict.fromkeys(p.scenario for p in parts):
        mine = [p for p in parts if p.scenario == scenario]
        (decisions,) = [p for p in mine if p.part == "decisions"]
        blocks = [p for p in mine if p.part == "simplex"]
        simplex = np.concatenate([b.values[0] for b in blocks]) if blocks else None
        convergence = {
            int(width): float(score)
            for p in mine
            if p.part == "convergence"
            for width, score in p.values[0]
        }
        out[scenario] = Yardstick(
            winnable=decisions.values[0],
            evadable=decisions.values[1],
            simplex_returns=simplex,
            seconds=sum(p.seconds for p in mine if p.part != "convergence"),
            convergence=convergence,
        )
    return out


@dataclass
class Comparison:
    settings: Settings
    rows: list[Row]
    starts: np.ndarray  # the standard scenario's held-out starts
    wall_time: float
    held: dict[str, np.ndarray] = field(default_factory=dict)  # every scenario's starts
    yardsticks: dict[str, Yardstick] = field(default_factory=dict)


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
    `settings.workers` processes) on the same held-out starts of each scenario; the planner
    plans each scenario's starts (its tasks first: they are the longest)."""
    say = progress or (lambda _message: None)
    began = time.perf_counter()
    held = settings.held_out()
    main = {MAIN_SCENARIO: held[MAIN_SCENARIO]}
    rows: list[Row] = []
    parts: list[YardstickPart] = []
    if "controllers" in settings.methods:
        rows += _controllers(settings, held)
        say("controllers evaluated")
    tasks: list[tuple[str, Callable[..., Any], tuple]] = []
    if "planner" in settings.methods:
        blocks = np.array_split(np.arange(len(simplex_weights())), SIMPLEX_BLOCKS)
        for scenario, starts in held.items():
            tasks.append((f"planner {scenario}", _planner_rows, (settings, scenario, starts)))
            tasks.append(
                (
                    f"planner {scenario} decisions",
                    _planner_part,
                    (settings, scenario, starts, "decisions", None),
                )
            )
        tasks += [
            (
                f"planner simplex {k + 1}/{SIMPLEX_BLOCKS}",
                _planner_part,
                (settings, MAIN_SCENARIO, held[MAIN_SCENARIO], "simplex", block),
            )
            for k, block in enumerate(blocks)
        ]
        tasks.append(
            (
                "planner convergence",
                _planner_part,
                (settings, MAIN_SCENARIO, held[MAIN_SCENARIO], "convergence", None),
            )
        )
    own_budget = settings.baselines_steps is not None and "morl-baselines" in settings.methods
    if own_budget:
        from mofql.quality.morl_baselines import METHODS

        tasks += [
            (f"{method} seed {s}", _baselines_task, (settings, s, held, method))
            for s in range(settings.seeds)
            for method in METHODS
        ]
    seed_methods = set(settings.methods) - {"controllers", "planner"}
    if own_budget:
        seed_methods.discard("morl-baselines")
    if seed_methods:
        tasks += [(f"seed {s}", _seed_task, (settings, s, held)) for s in range(settings.seeds)]
    if settings.claims:
        tasks += [
            (f"{label} seed {s}", _claim_task, (settings, s, main, label, name, value))
            for label, name, value in claim_cells()
            for s in range(settings.seeds)
        ]

    def collect(result: Any) -> None:
        if isinstance(result, YardstickPart):
            parts.append(result)
        else:
            rows.extend(result)

    if settings.workers == 1:
        for k, (what, task, args) in enumerate(tasks):
            collect(task(*args))
            say(f"{what} done ({k + 1} of {len(tasks)})")
    elif tasks:
        with ProcessPoolExecutor(settings.workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(task, *args): what for what, task, args in tasks}
            for k, future in enumerate(as_completed(futures)):
                collect(future.result())
                say(f"{futures[future]} done ({k + 1} of {len(tasks)})")
    order = {name: i for i, name in enumerate(METHOD_NAMES)}
    scenario_order = {name: i for i, name in enumerate(settings.all_scenarios)}
    rows.sort(
        key=lambda r: (
            scenario_order[r.scenario],
            order.get(r.method, len(order)),
            r.method,
            r.seed,
        )
    )
    _with_own_width(parts, rows, settings.planner.beam)
    return Comparison(
        settings,
        rows,
        held[MAIN_SCENARIO],
        time.perf_counter() - began,
        held,
        _yardsticks(parts),
    )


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
