"""Metrics against the planner (`mofql.planner`): how far a method is from what is attainable.

The planner plans each start for each weight vector with the model in hand (and keeps a
full-state controller's play where that scores higher), so its returns approximate from
below the best an evader could attain there. Beside it, a method's numbers read as shares
of the attainable:

- **Regret** of a preference: the mean over the starts of the planner's scalarised return
  minus the method's, `w . G*_s - w . G_s` (discounted returns, `w` the preference's weights,
  `mofql.quality.scalarised.preference_weights`). Zero is as good as the planner; it can
  be negative on a start where the planner's beam missed a better plan.
- **Normalised expected utility** (NEU): a method's expected utility over the planner's,
  the utilities measured from the hypervolume reference point `R` (`w . (G - R)`, positive
  for every return that dominates `R`, so that the ratio means a share):
  - on the *served* preferences: `sum_p w_p . (mean G_p - R) / sum_p w_p . (mean G*_p - R)`,
    each preference asked of the method as it is served;
  - on the *simplex* weights (`mofql.evaluation.simplex_weights`, 66): the method's best point
    of its front for each weight, `mean_w max_q w . (q - R)`, over the planner's mean utility
    for that weight, `mean_w w . (mean G*_w - R)`.
- **Target rate on winnable starts**, **capture rate on evadable starts**: the target-only
  preference's share of the starts the planner can win that it wins, the evade-only
  preference's share of the starts the planner can evade on which it is captured
  (`mofql.planner.decide`).
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from mofql.config import TrainConfig
from mofql.controllers import CONTINUATION, CONTROLLERS, HEADINGS, LOOKAHEAD
from mofql.evaluation import QUALITY_REFERENCE, simplex_weights
from mofql.game import CAPTURED, TARGET
from mofql.pareto import non_dominated
from mofql.planner import ACTION_DTYPE, PLAN_BYTES, PlannerSettings, decide, plan
from mofql.quality.harness import Comparison, Row, preference_weights_of, preferences


def _returns(values: ArrayLike, name: str, ndim: int) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != ndim or array.shape[-1] != 3:
        raise ValueError(f"{name} must have {ndim} dimensions, the last of 3, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def _reference(values: ArrayLike) -> np.ndarray:
    """The reference point as a `(1, 3)` array of finite numbers."""
    array = np.asarray(values, dtype=np.float64)
    if array.shape != (3,):
        raise ValueError(f"reference must be 3 numbers (evade, target, obstacle), got {values!r}")
    return _returns(array.reshape(1, 3), "reference", 2)


def regret(method_returns: ArrayLike, planner_returns: ArrayLike, weights: ArrayLike) -> np.ndarray:
    """`(P,)` per preference, the mean over the starts of `w_p . (G*_ps - G_ps)`: the
    method's and the planner's discounted returns `(P, S, 3)` on the same starts, the
    preferences' weights `(P, 3)`."""
    method = _returns(method_returns, "method_returns", 3)
    planner = _returns(planner_returns, "planner_returns", 3)
    w = _returns(weights, "weights", 2)
    if method.shape != planner.shape or w.shape[0] != method.shape[0]:
        raise ValueError(
            f"the method's returns {method.shape}, the planner's {planner.shape} and the "
            f"weights {w.shape} must be of the same preferences and starts"
        )
    return ((planner - method) * w[:, None, :]).sum(axis=2).mean(axis=1)


def served_utility_ratio(
    method_means: ArrayLike, planner_means: ArrayLike, weights: ArrayLike, reference: ArrayLike
) -> float:
    """The NEU on the served preferences: `sum_p w_p . (G_p - R) / sum_p w_p . (G*_p - R)`,
    from the mean discounted returns `(P, 3)` of the method and of the planner."""
    method = _returns(method_means, "method_means", 2)
    planner = _returns(planner_means, "planner_means", 2)
    w = _returns(weights, "weights", 2)
    r = _reference(reference)
    if method.shape != planner.shape or w.shape != method.shape:
        raise ValueError("the method's, the planner's means and the weights must be (P, 3) alike")
    attainable = float((w * (planner - r)).sum())
    if attainable <= 0:
        raise ValueError("the planner's utility from the reference point must be positive")
    return float((w * (method - r)).sum()) / attainable


def simplex_utility_ratio(
    front: ArrayLike, planner_means: ArrayLike, weights: ArrayLike, reference: ArrayLike
) -> float:
    """The NEU on the simplex weights: `mean_w max_q w . (q - R)` over the method's points
    `front` `(N, 3)`, divided by `mean_w w . (G*_w - R)`, the planner's mean discounted
    return `(W, 3)` for each of the weights `(W, 3)`."""
    points = _returns(front, "front", 2)
    planner = _returns(planner_means, "planner_means", 2)
    w = _returns(weights, "weights", 2)
    r = _reference(reference)
    if points.shape[0] == 0 or planner.shape != w.shape:
        raise ValueError("give at least one point, and the planner's means for every weight")
    attainable = float((w * (planner - r)).sum(axis=1).mean())
    if attainable <= 0:
        raise ValueError("the planner's utility from the reference point must be positive")
    achieved = float(((points - r) @ w.T).max(axis=0).mean())
    return achieved / attainable


def rate_on(outcomes: ArrayLike, mask: ArrayLike, outcome: int) -> float:
    """The share of the starts in `mask` whose outcome code is `outcome` (NaN when `mask`
    holds no start)."""
    codes = np.asarray(outcomes)
    chosen = np.asarray(mask, dtype=bool)
    if codes.shape != chosen.shape:
        raise ValueError(f"outcomes {codes.shape} and mask {chosen.shape} must be of one shape")
    if not chosen.any():
        return math.nan
    return float(np.mean(codes[chosen] == outcome))


# ---------------------------------------------------------------------------------------
# a comparison's methods against its planner
# ---------------------------------------------------------------------------------------

YARDSTICK_METRICS = (
    "neu_simplex",
    "neu_served",
    "regret",
    "target_on_winnable",
    "capture_on_evadable",
)


def _behaviour(members: list[Row], labels: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`(returns (P, S, 3), target-only outcomes (S,), evade-only outcomes (S,))` of one method
    and seed: a learner's rows per preference, or a controller's one row for every one."""
    by_label = {r.preference: r for r in members}
    if all(label in by_label for label in labels):
        returns = np.array([by_label[label].start_returns for label in labels])
        target, evade = by_label["target only"], by_label["evade only"]
        return returns, target.start_outcomes, evade.start_outcomes
    (row,) = members
    returns = np.broadcast_to(row.start_returns, (len(labels), *row.start_returns.shape))
    return returns, row.start_outcomes, row.start_outcomes


def seed_scores(
    comparison: Comparison, scenario: str, reference: ArrayLike = QUALITY_REFERENCE
) -> dict[str, dict[str, list[float]]]:
    """Per method (every one but the planner) and metric of `YARDSTICK_METRICS`, the value
    of each seed in `scenario` against the planner's plans of the same starts; `{}` when the
    comparison has no planner there. `neu_simplex` only where the simplex was planned."""
    rows = [r for r in comparison.rows if r.scenario == scenario]
    planned = {r.preference: r for r in rows if r.method == "planner"}
    stick = comparison.yardsticks.get(scenario)
    if not planned or stick is None:
        return {}
    prefs = preferences()
    labels = [p.label for p in prefs]
    weights = preference_weights_of(prefs)
    planner_returns = np.array([planned[label].start_returns for label in labels])
    planner_means = planner_returns.mean(axis=1)
    groups: dict[tuple[str, int], list[Row]] = defaultdict(list)
    for r in rows:
        if r.method != "planner":
            groups[r.method, r.seed].append(r)
    out: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (method, _seed), members in groups.items():
        returns, target_outcomes, evade_outcomes = _behaviour(members, labels)
        means = returns.mean(axis=1)
        scores = {
            "neu_served": served_utility_ratio(means, planner_means, weights, reference),
            "regret": float(regret(returns, planner_returns, weights).mean()),
            "target_on_winnable": rate_on(target_outcomes, stick.winnable, TARGET),
            "capture_on_evadable": rate_on(evade_outcomes, stick.evadable, CAPTURED),
        }
        if stick.simplex_returns is not None:
            scores["neu_simplex"] = simplex_utility_ratio(
                non_dominated(means), stick.simplex_returns, simplex_weights(), reference
            )
        for name, value in scores.items():
            out[method][name].append(value)
    return {method: dict(values) for method, values in out.items()}


# ---------------------------------------------------------------------------------------
# a stored evaluation's yardstick (what a finished job keeps)
# ---------------------------------------------------------------------------------------

# the planner of a stored evaluation: narrower than the report's (docs/quality.md compares
# the two), its plans cached by game (`mofql.planner.plan_cache_dir`)
EVALUATION_PLANNER = PlannerSettings(beam=64)
# a stored evaluation plans for at most this many seconds of one core (by the estimate
# below); a game whose plans would take longer gets no yardstick (null), rather than a job
# that waits on its measurement
EVALUATION_PLANNING_SECONDS = 120.0
# one physics step of the beam search, upper bound measured on this machine (46 ns median)
PLANNER_STEP_SECONDS = 60e-9


def planning_seconds(config: TrainConfig, starts: int, weights: int, settings: PlannerSettings):
    """The estimated seconds of one core that planning `weights` weight vectors from `starts`
    starts takes: every decision expands the beam by every action, for the decision's steps."""
    decisions = config.max_decisions
    steps = decisions * settings.beam * config.n_actions * config.decision_interval
    return starts * weights * steps * PLANNER_STEP_SECONDS


def controller_seconds(config: TrainConfig, starts: int) -> float:
    """The estimated seconds of one core of the controllers' plays from `starts` starts (what
    `PlannerSettings.controllers` adds to a plan): every episode to max_steps, and
    evade_to_target's lookahead, each of its headings played out, at every step (without
    end for a time step so small that the lookahead's steps overflow a float)."""
    steps = (LOOKAHEAD + CONTINUATION) / config.dt
    lookahead = HEADINGS * (math.ceil(steps) if math.isfinite(steps) else math.inf)
    per_step = len(CONTROLLERS) + lookahead
    return starts * config.max_steps * per_step * PLANNER_STEP_SECONDS


def evaluation_planning_seconds(config: TrainConfig, starts: int) -> float:
    """The estimated seconds of one core a stored evaluation of `config`'s measurement game
    from `starts` starts spends planning (the 28 preferences and the two decisions, each
    with the controllers' plays): 0 when that would pass `EVALUATION_PLANNING_SECONDS` (it
    then plans nothing). A plan cached before costs nothing, which this does not count: an
    upper bound."""
    cost = planning_seconds(config, starts, len(preferences()) + 2, EVALUATION_PLANNER)
    if EVALUATION_PLANNER.controllers:
        cost += 3 * controller_seconds(config, starts)
    return 0.0 if cost > EVALUATION_PLANNING_SECONDS else cost


def evaluation_planning_bytes(config: TrainConfig, starts: int) -> int:
    """The bytes a stored evaluation's plans of `starts` starts take at their peak (0 when it
    plans nothing, `evaluation_planning_seconds`): the 28 preferences' and the two
    decisions' plans, and as much again for the copy written to the plan cache."""
    if evaluation_planning_seconds(config, starts) == 0.0:
        return 0
    depth = config.max_decisions
    per_plan = depth * np.dtype(ACTION_DTYPE).itemsize + PLAN_BYTES
    return 2 * (len(preferences()) + 2) * starts * per_plan


def evaluation_yardstick(
    config: TrainConfig, starts: np.ndarray, rows: list[Row], discount: float
) -> dict[str, Any] | None:
    """A policy's standing against the planner on its evaluation: `config` its measurement
    config (the policy's game without bonuses, its actions and decision interval), `rows`
    its rows at `preferences()` from `starts`. `None` when planning would cost more than
    `EVALUATION_PLANNING_SECONDS`."""
    prefs = preferences()
    settings = EVALUATION_PLANNER
    if evaluation_planning_seconds(config, len(starts)) == 0.0:
        return None
    weights = preference_weights_of(prefs)
    plans = plan(config, starts, weights, discount, settings=settings, cache=True)
    decisions = decide(config, starts, discount, settings=settings, cache=True)
    by_label = {r.preference: r for r in rows}
    returns = np.array([by_label[p.label].start_returns for p in prefs])
    per_preference = regret(returns, plans.discounted_returns, weights)
    target = rate_on(by_label["target only"].start_outcomes, decisions.winnable, TARGET)
    capture = rate_on(by_label["evade only"].start_outcomes, decisions.evadable, CAPTURED)
    return {
        "planner": {
            "beam": settings.beam,
            "cell": settings.cell,
            "headings": settings.headings,
            "controllers": settings.controllers,
        },
        "normalised_expected_utility": served_utility_ratio(
            returns.mean(axis=1), plans.discounted_returns.mean(axis=1), weights, QUALITY_REFERENCE
        ),
        "mean_regret": float(per_preference.mean()),
        "regret": [float(v) for v in per_preference],
        "winnable_starts": int(decisions.winnable.sum()),
        "evadable_starts": int(decisions.evadable.sum()),
        "target_only_target_rate_on_winnable": None if math.isnan(target) else target,
        "evade_only_capture_rate_on_evadable": None if math.isnan(capture) else capture,
    }
