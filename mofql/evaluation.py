"""Evaluation of a policy (docs/algorithm.md, "Evaluation"; the global hypervolume is its
eq. 18).

- Global hypervolume: the hypervolume w.r.t. `R` of `{Q*_i(x0)}` over the training rays,
  averaged over the fixed evaluation starts.
- Per preference (by default the training rays): greedy rollouts from every evaluation
  start; the mean vector return, the outcome rates, the mean of each episode's least
  obstacle distance.
- Return front: the non-dominated mean returns, their hypervolume w.r.t. the return
  reference (every return dominates it: a return is a change of distance, so at least
  minus the arena diagonal, less the worst terminal bonus), the "undiscounted return
  hypervolume" (not the service's "held-out return hypervolume", of discounted returns
  from `QUALITY_REFERENCE`: `mofql.quality.stored`), cardinality, and the expected
  utility: the mean, over evenly spread weight vectors (the simplex lattice with
  `UTILITY_DIVISIONS` steps, 66 weights), of the best weighted mean return.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from mofql import preference
from mofql.agent import mean_global_hypervolume
from mofql.config import BONUS_OUTCOMES, TrainConfig
from mofql.game import OUTCOMES
from mofql.pareto import directions_of, hypervolume_rows, non_dominated
from mofql.policy import Policy
from mofql.rollouts import Episodes, play_batch
from mofql.scenarios import Scenario, training_start
from mofql.starts import evaluation_firing, evaluation_starts

UTILITY_DIVISIONS = 10
OBJECTIVES = ("evade", "target", "obstacle")
# the axis preferences (theta, phi): each asks for one objective alone (`mofql.preference.AXES`)
AXES = {f"{name} only": angles for name, angles in preference.AXES.items()}
# the keys of a probe (`probe`): each axis's rate of each outcome, then its return hypervolume
PROBE_KEYS = (
    *(
        f"{axis.replace(' ', '_')}.{outcome}"
        for axis in AXES
        for outcome in OUTCOMES
        if outcome != "running"
    ),
    "return_hypervolume",
)
HELD_OUT_TAG = 0x6D6F66716C  # "mofql": the first of the held-out starts' three seed numbers
# the named streams of held-out starts, the third of their seed numbers: `selection` for
# everything that chooses (ablations, learning curves, early stopping, the defaults: it is
# the stream those were always chosen on), `test` for the final report alone
START_STREAMS = {"selection": 0, "test": 1}
# the harness's discount of evaluated returns per step, and its hypervolume reference point
# (evade, target, obstacle) for them, fixed so that every report, job and probe measures
# fronts alike: about 1 m below the least mean return of any method of the default
# comparison (docs/quality.md says how many points fall below it: none should)
DISCOUNT = 0.99
QUALITY_REFERENCE = (-4.5, -2.0, -3.0)


def held_out_starts(
    config: TrainConfig,
    n: int,
    seed: int = 0,
    stream: str = "selection",
    scenario: Scenario | None = None,
) -> np.ndarray:
    """`n` starts of `config`'s start distribution (or of `scenario`'s) drawn from a stream
    of their own, `(HELD_OUT_TAG, seed, START_STREAMS[stream])` (training draws from
    `(seed, episode)` and the training metric's starts from `(eval_seed,)`), so that no
    training run ever starts there, and the `test` stream's starts are never the ones
    settings were chosen on."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"the number of held-out starts must be a positive integer, got {n!r}")
    if stream not in START_STREAMS:
        raise ValueError(
            f"unknown start stream {stream!r}; choose one of {', '.join(START_STREAMS)}"
        )
    rng = np.random.default_rng([HELD_OUT_TAG, seed, START_STREAMS[stream]])
    if scenario is None:
        return np.array([training_start(config, rng) for _ in range(n)])
    return np.array([scenario.draw_start(config, rng) for _ in range(n)])


def probe(policy: Policy, starts) -> dict[str, float]:
    """The training-time probe of a policy: greedy episodes of the three axis preferences
    from `starts`, in the policy's game without its bonuses (`measurement_config`).
    Returns the outcome rates per axis (`"target_only.target"`, ...) and
    `"return_hypervolume"`, the hypervolume from
    `QUALITY_REFERENCE` of the three mean returns discounted by `DISCOUNT`."""
    game = measurement_config(policy.config).game_params()
    episodes = play_preferences(policy, list(AXES.values()), starts, DISCOUNT, game)
    out = {
        f"{axis.replace(' ', '_')}.{outcome}": rate
        for p, axis in enumerate(AXES)
        for outcome, rate in episodes.outcome_rates(p).items()
    }
    front = non_dominated(episodes.discounted_returns.mean(axis=1))
    out["return_hypervolume"] = float(
        hypervolume_rows(front, front.shape[0], np.array(QUALITY_REFERENCE))
    )
    return out


def simplex_weights(divisions: int = UTILITY_DIVISIONS) -> np.ndarray:
    """Every weight vector `(i, j, k) / divisions` with `i + j + k = divisions`."""
    return np.array(
        [
            (i / divisions, j / divisions, (divisions - i - j) / divisions)
            for i in range(divisions + 1)
            for j in range(divisions + 1 - i)
        ]
    )


def return_reference(policy: Policy) -> np.ndarray:
    c = policy.config
    return -(math.hypot(c.arena_width, c.arena_height) + c.worst_bonus)


def global_hypervolume(policy: Policy) -> float:
    """The global hypervolume at the evaluation starts (what training records)."""
    rules, strengths, counts = evaluation_firing(policy.config)
    return float(mean_global_hypervolume(policy.tables, policy._agent, rules, strengths, counts))


@dataclass(frozen=True)
class PreferenceEvaluation:
    """Greedy rollouts of one preference from every evaluation start."""

    theta: float
    phi: float
    mean_return: tuple[float, ...]
    outcome_rates: dict[str, float]
    mean_min_obstacle_distance: float
    min_obstacle_distance: float
    mean_steps: float


@dataclass(frozen=True)
class Evaluation:
    global_hypervolume: float
    preferences: list[PreferenceEvaluation]
    front: list[tuple[float, ...]]
    front_hypervolume: float  # the undiscounted return hypervolume, from front_reference
    front_reference: tuple[float, ...]
    cardinality: int
    expected_utility: float

    def to_dict(self) -> dict:
        return asdict(self)


def measurement_config(config: TrainConfig) -> TrainConfig:
    """`config` without its terminal bonuses: the game a policy is measured in (a bonus
    shapes what is learned; the measure is the game's own rewards)."""
    return config.replace(**{f"bonus_{name}": (0.0, 0.0, 0.0) for name in BONUS_OUTCOMES})


def play_preferences(policy: Policy, angles, starts, discount: float = 1.0, game=None) -> Episodes:
    """Greedy episodes of `policy` for every `(theta, phi)` of `angles` from every start,
    in `game` (default: the policy's own): one compiled call."""
    tables = np.array([policy.rule_actions(theta, phi) for theta, phi in angles])
    return play_batch(policy.config, starts, discount, tables, game=game)


def _preference_evaluation(theta, phi, episodes: Episodes, p: int) -> PreferenceEvaluation:
    least = episodes.least_obstacle_distance[p]
    return PreferenceEvaluation(
        theta=float(theta),
        phi=float(phi),
        mean_return=tuple(float(v) for v in episodes.returns[p].mean(axis=0)),
        outcome_rates=episodes.outcome_rates(p),
        mean_min_obstacle_distance=float(least.mean()),
        min_obstacle_distance=float(least.min()),
        mean_steps=float(episodes.steps[p].mean()),
    )


def evaluate(policy: Policy, preferences=None, starts=None) -> Evaluation:
    """Evaluate `policy` for `preferences` (`(theta, phi)` pairs, each angle as
    `mofql.preference.angle` takes it; default its training rays) from `starts` (game
    states; default the config's fixed evaluation starts)."""
    angles = policy.ray_angles if preferences is None else np.asarray(preferences, dtype=float)
    angles = angles.reshape(-1, 2)
    if angles.shape[0] == 0:
        raise ValueError("give at least one preference (theta, phi)")
    angles = np.column_stack(
        [preference.angles(angles[:, 0], "theta"), preference.angles(angles[:, 1], "phi")]
    )
    starts = evaluation_starts(policy.config) if starts is None else np.asarray(starts, float)
    episodes = play_preferences(policy, angles, starts)
    per_preference = [
        _preference_evaluation(theta, phi, episodes, p) for p, (theta, phi) in enumerate(angles)
    ]
    returns = np.array([e.mean_return for e in per_preference])
    front = non_dominated(returns)
    reference = return_reference(policy)
    weights = simplex_weights()
    return Evaluation(
        global_hypervolume=global_hypervolume(policy),
        preferences=per_preference,
        front=[tuple(float(v) for v in row) for row in front],
        front_hypervolume=float(hypervolume_rows(front, front.shape[0], reference)),
        front_reference=tuple(float(v) for v in reference),
        cardinality=int(front.shape[0]),
        expected_utility=float((weights @ front.T).max(axis=1).mean()),
    )


def leaning_groups(evaluation: Evaluation) -> dict[str, dict[str, float]]:
    """The evaluated preferences grouped by the objective each leans to (the largest
    component of its ray direction), with the group means of the outcome rates and of the
    least obstacle distance. Objectives no preference leans to are left out."""
    lean = directions_of([(p.theta, p.phi) for p in evaluation.preferences]).argmax(axis=1)
    groups = {}
    for k, name in enumerate(OBJECTIVES):
        members = [p for p, g in zip(evaluation.preferences, lean, strict=True) if g == k]
        if not members:
            continue
        groups[name] = {
            "preferences": len(members),
            "mean_min_obstacle_distance": float(
                np.mean([p.mean_min_obstacle_distance for p in members])
            ),
        } | {
            f"{outcome}_rate": float(np.mean([p.outcome_rates[outcome] for p in members]))
            for outcome in members[0].outcome_rates
        }
    return groups
