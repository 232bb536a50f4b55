"""Scalarised fuzzy Q-learning: the single-objective baseline of the paper's premise.

Fuzzy Q-learning (Glorennec and Jouffe) on exactly what MO-FQL learns on: the same fuzzy
rules (`config.rule_grid()`), the same steering actions (`config.actions`), the same game,
and the same seeded starts and per-step uniform numbers (`mofql.starts.training_episode`).
What differs is the value: one scalar q-table `q[rule, action]` (initially 0) for one
weight vector `w`, a point of the simplex (the ray direction of `(theta, phi)` normalised to
sum 1), learning the scalarised reward `r_w = w . r` of the game's vector reward `r`
(terminal bonuses included).

Per step, each fired rule `l` picks its action `a_l` epsilon-greedily from one uniform
number `u` (the one MO-FQL's rule would sample its action with): when `u < epsilon` the
action `min(int(u / epsilon * n_actions), n_actions - 1)`, else the greedy
`argmax_a q[l, a]`, ties to the straighter action. The global steering is
`psi = sum_l Phi_l a_l`. With firing strengths `Phi` at `x` and `Phi'` at `x'`,

    Q(x, a) = sum_l Phi_l q[l, a_l],   V(x') = sum_l' Phi'_l' max_a q[l', a],
    TD error  delta = r_w + gamma V(x') - Q(x, a),
    q[l, a_l] += alpha Phi_l delta   for every fired rule l,

with `V(x') = 0` when the episode terminated (target, captured, collision,
out_of_bounds) and bootstrapping on a timeout (a truncation), as MO-FQL does. With
`config.decision_interval = k` a "step" above is a decision, as in MO-FQL's training: the
steering is held for k physics steps (fewer when an outcome or the step budget ends the
episode at one of them), `r` is the sum of their vector rewards (so `r_w = w . r` of that
sum) and `x'` the input after them. A whole episode runs in one compiled call: the
learner plays `mofql.episode`'s loop, the one MO-FQL's training plays, with its own
`select` and `learn`. With `config.alpha_decay = kappa` the step of `q[l, a_l]` is
`alpha Phi_l / (1 + n(l, a_l))^kappa`, as MO-FQL's; `config.train_scenarios` draws each
episode's game, as MO-FQL's training does.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit
from numba.extending import overload

from mofql.agent import GridParams, centre_out_order, grid_params
from mofql.config import TrainConfig
from mofql.episode import falling_step, learn, play_episode, select
from mofql.fuzzy import RuleGrid, fire
from mofql.game import GameParams
from mofql.pareto import ray_direction
from mofql.starts import TrainingGames


class ScalarisedParams(NamedTuple):
    """The learner's constants, in the form the kernels read."""

    weights: np.ndarray  # (3,) w, on the simplex
    action_values: np.ndarray  # (actions,) steering angle of each action
    action_order: np.ndarray  # (actions,) actions from the centre out: the tie order
    alpha: float
    alpha_decay: float  # kappa: the step size is alpha Phi / (1 + n(l, a))^kappa
    gamma: float
    epsilon: float
    decision_interval: int  # physics steps per decision


@njit(cache=True)
def _greedy_action(q, rule: int, order) -> int:
    """`argmax_a q[rule, a]`, of tied actions the first in `order` (the straighter)."""
    best = order[0]
    for o in range(1, order.shape[0]):
        a = order[o]
        if q[rule, a] > q[rule, best]:
            best = a
    return best


@njit(cache=True)
def _select_action(q, agent: ScalarisedParams, rule: int, uniform: float) -> int:
    """Epsilon-greedy from one uniform number: below epsilon, the same number, rescaled,
    picks the action uniformly (so one draw per fired rule serves both choices)."""
    n_actions = agent.action_values.shape[0]
    if uniform < agent.epsilon:
        return min(int(uniform / agent.epsilon * n_actions), n_actions - 1)
    return _greedy_action(q, rule, agent.action_order)


class ScalarisedTables(NamedTuple):
    """The learner's state: the q-table and each rule-action's visit count."""

    q: np.ndarray  # (rules, actions)
    visits: np.ndarray  # (rules, actions) the summed firing strength of its updates


def _is_scalarised(learner) -> bool:
    return getattr(learner, "instance_class", None) is ScalarisedParams  # a numba named tuple


@overload(select)
def _select(learner, q, work, rule, uniform, preference):
    """A fired rule's epsilon-greedy action (`_select_action`)."""
    if not _is_scalarised(learner):
        return None

    def select_scalarised(learner, q, work, rule, uniform, preference):
        return _select_action(q.q, learner, rule, uniform)

    return select_scalarised


@overload(learn)
def _learn(learner, q, work, fired, chosen, reward, next_fired, bootstrap):
    """The TD update of the module's docstring: `Q(x, a)` and `V(x')` read the table
    before the decision's updates, `V(x') = 0` at a terminal outcome."""
    if not _is_scalarised(learner):
        return None

    def learn_scalarised(learner, q, work, fired, chosen, reward, next_fired, bootstrap):
        rules, strengths, n_fired = fired
        table, w = q.q, learner.weights
        q_x = 0.0
        for c in range(n_fired):
            q_x += strengths[c] * table[rules[c], chosen[c]]
        target = w[0] * reward[0] + w[1] * reward[1] + w[2] * reward[2]
        if bootstrap:
            next_rules, next_strengths, n_next = next_fired
            v_next = 0.0
            for c in range(n_next):
                row = next_rules[c]
                best = table[row, 0]
                for a in range(1, table.shape[1]):
                    best = max(best, table[row, a])
                v_next += next_strengths[c] * best
            target = target + learner.gamma * v_next
        delta = target - q_x
        for c in range(n_fired):
            rule, action = rules[c], chosen[c]
            step = falling_step(
                learner.alpha, learner.alpha_decay, strengths[c], q.visits, rule, action
            )
            table[rule, action] += step * delta

    return learn_scalarised


def scalarised_episode(
    q: ScalarisedTables,
    agent: ScalarisedParams,
    game: GameParams,
    grid: GridParams,
    start,
    uniforms,
    limit: int,
):
    """One training episode (`mofql.episode.play_episode`) from game state `start`,
    updating the tables in place; `uniforms[t, c]` picks the action of the `c`-th fired rule
    at decision `t`. The episode ends at its outcome or after `limit` physics steps, a cut
    at `limit` being a truncation. Returns `(physics steps, outcome, return vector)`, with
    outcome RUNNING for a cut episode."""
    return play_episode(agent, q, None, game, grid, start, uniforms, limit, NO_PREFERENCE)


NO_PREFERENCE = np.ones(3) / np.sqrt(3)  # the learner explores toward none


def preference_weights(theta: float, phi: float) -> np.ndarray:
    """The weight vector of the preference `(theta, phi)`: its ray direction normalised to
    sum 1 (a point of the simplex; `theta = phi = pi/2` is the target alone)."""
    direction = ray_direction(theta, phi)  # which checks the angles
    return direction / direction.sum()


def _greedy_rows(q_rows: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Each row's greedy action; `argmax` keeps the first maximum, so reading the columns
    in the centre-out order sends ties to the straighter action, as `_greedy_action`."""
    return order[np.argmax(q_rows[:, order], axis=1)].astype(np.int64)


@dataclass(eq=False)  # arrays inside: compare `q` explicitly
class ScalarisedPolicy:
    """A learned scalarised FQL policy for one weight vector: the greedy action of each
    rule's q-table row, blended by the firing strengths."""

    config: TrainConfig
    weights: np.ndarray  # (3,) w on the simplex
    q: np.ndarray  # (rules, actions) the q-table
    steps: int  # environment steps of training
    episodes: int  # training episodes (the last one possibly cut by the step budget)
    wall_time: float  # seconds of training
    _grid: RuleGrid = field(init=False, repr=False)
    _actions: np.ndarray = field(init=False, repr=False)
    _order: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._grid = self.config.rule_grid()
        self._actions = self.config.actions
        self._order = centre_out_order(self.config.n_actions)

    def rule_actions(self) -> np.ndarray:
        """`(rules,)` int64: each rule's greedy action, ties to the straighter one."""
        return _greedy_rows(self.q, self._order)

    def steering(self, observation) -> float:
        """`psi = sum_l Phi_l a_l` over the rules that `observation` (the config's fuzzy
        inputs, `config.input_names`) fires, each with its greedy action."""
        rules, strengths = fire(self._grid, observation)
        chosen = _greedy_rows(self.q[rules], self._order)
        return float(np.dot(strengths, self._actions[chosen]))


def train_scalarised(
    config: TrainConfig,
    theta: float,
    phi: float,
    *,
    total_steps: int | None = None,
    epsilon: float = 0.1,
) -> ScalarisedPolicy:
    """Train scalarised FQL for the weights of `(theta, phi)` on training episodes
    0, 1, 2, ... of `config` (the starts and uniforms MO-FQL's run with the same seed
    sees). Without `total_steps`, `config.episodes` episodes; with it, exactly that many
    environment steps, the last episode cut at the budget as a truncation. Deterministic
    for its arguments."""
    if not isinstance(config, TrainConfig):
        raise ValueError(f"config must be a TrainConfig, got {type(config).__name__}")
    weights = preference_weights(theta, phi)
    if total_steps is not None and (
        isinstance(total_steps, bool)
        or not isinstance(total_steps, numbers.Integral)
        or total_steps < 1
    ):
        raise ValueError(f"total_steps must be a positive integer or None, got {total_steps!r}")
    if (
        isinstance(epsilon, bool)
        or not isinstance(epsilon, numbers.Real)
        or not (math.isfinite(float(epsilon)) and 0.0 <= float(epsilon) <= 1.0)
    ):
        raise ValueError(f"epsilon must be a number in [0, 1], got {epsilon!r}")

    grid = grid_params(config)
    agent = ScalarisedParams(
        weights=weights,
        action_values=config.actions,
        action_order=centre_out_order(config.n_actions),
        alpha=config.alpha,
        alpha_decay=config.alpha_decay,
        gamma=config.gamma,
        epsilon=float(epsilon),
        decision_interval=config.decision_interval,
    )
    shape = (config.rule_grid().n_rules, config.n_actions)
    tables = ScalarisedTables(np.zeros(shape), np.zeros(shape))
    games = TrainingGames(config)
    budget = None if total_steps is None else int(total_steps)
    steps = 0
    episode = 0
    began = time.perf_counter()
    while (episode < config.episodes) if budget is None else (steps < budget):
        game, start, uniforms = games.episode(episode, grid.max_fired)
        limit = config.max_steps if budget is None else min(config.max_steps, budget - steps)
        episode_steps, _, _ = scalarised_episode(tables, agent, game, grid, start, uniforms, limit)
        steps += int(episode_steps)
        episode += 1
    wall_time = time.perf_counter() - began
    return ScalarisedPolicy(
        config=config,
        weights=weights,
        q=tables.q,
        steps=steps,
        episodes=episode,
        wall_time=wall_time,
    )
