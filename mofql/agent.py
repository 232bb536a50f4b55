"""The MO-FQL agent: Q-sets, hypervolume action selection, per-rule fronts, the global
Q-function per ray and the update with pruning to H (SPEC sections 3-6).

Data layout (DESIGN.md, "Core data layout"): the ragged Q-sets live in one fixed array
`points[rule, action, :H]` with `counts[rule, action]` rows in use. What changes only when
a rule is updated is cached per rule: each action's hypervolume, the rule's front
`Q*_l = ND(union_a q(l, a))` with the action of each point, and per training ray `i` the
point `G*_l(i)` of the front closest to it with its action `A*_l(i)`.

A whole episode runs in compiled code (`_run_episode`); Python only sees episodes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from mofql.fuzzy import _fire
from mofql.game import (
    RUNNING,
    TIMEOUT,
    _observation,
    _outcome,
    _pursuer_steering,
    _reward,
    _step,
)
from mofql.pareto import (
    _closest_to_ray,
    _hypervolume,
    _non_dominated_mask,
    _prune_to_rays,
)
from mofql.selection import _action_probabilities


class QTables(NamedTuple):
    """The learned state: Q-sets and the per-rule caches derived from them."""

    points: np.ndarray  # (rules, actions, H, 3) Q-set rows
    counts: np.ndarray  # (rules, actions) rows in use, 1..H
    hypervolumes: np.ndarray  # (rules, actions) HV(l, a) w.r.t. R
    front_points: np.ndarray  # (rules, actions * H, 3) Q*_l
    front_actions: np.ndarray  # (rules, actions * H) action of each front point
    front_counts: np.ndarray  # (rules,)
    best_points: np.ndarray  # (rules, H, 3) G*_l(i)
    best_actions: np.ndarray  # (rules, H) A*_l(i)


class AgentParams(NamedTuple):
    """The agent's constants, in the form the kernels read."""

    reference: np.ndarray  # (3,) R
    directions: np.ndarray  # (H, 3) unit ray directions
    action_values: np.ndarray  # (actions,) steering angle of each action
    action_order: np.ndarray  # (actions,) actions from the centre out: the tie order
    alpha: float
    gamma: float
    tau: float
    greedy: bool


class GridParams(NamedTuple):
    lows: np.ndarray
    highs: np.ndarray
    n_sets: np.ndarray
    kind: int
    max_fired: int


def centre_out_order(n_actions: int) -> np.ndarray:
    """Actions ordered by growing |steering|, left before right: where two actions tie
    (equal points, equal probabilities), the straighter one is taken."""
    centre = (n_actions - 1) / 2
    return np.array(sorted(range(n_actions), key=lambda a: (abs(a - centre), a)), dtype=np.int64)


def agent_params(config) -> AgentParams:
    return AgentParams(
        reference=config.reference_point,
        directions=np.ascontiguousarray(config.ray_directions),
        action_values=config.actions,
        action_order=centre_out_order(config.n_actions),
        alpha=config.alpha,
        gamma=config.gamma,
        tau=config.tau,
        greedy=config.exploration == "greedy",
    )


def grid_params(config) -> GridParams:
    grid = config.rule_grid()
    return GridParams(grid.lows, grid.highs, grid.n_sets, grid.kind, grid.max_fired)


def new_tables(n_rules: int, n_actions: int, n_rays: int) -> QTables:
    """Q-sets initialised to `{(0, 0, 0)}` (paper eq. QQ); caches left for `refresh_all`."""
    return QTables(
        points=np.zeros((n_rules, n_actions, n_rays, 3)),
        counts=np.ones((n_rules, n_actions), dtype=np.int64),
        hypervolumes=np.zeros((n_rules, n_actions)),
        front_points=np.zeros((n_rules, n_actions * n_rays, 3)),
        front_actions=np.zeros((n_rules, n_actions * n_rays), dtype=np.int64),
        front_counts=np.zeros(n_rules, dtype=np.int64),
        best_points=np.zeros((n_rules, n_rays, 3)),
        best_actions=np.zeros((n_rules, n_rays), dtype=np.int64),
    )


def initial_tables(config) -> QTables:
    agent = agent_params(config)
    tables = new_tables(config.rule_grid().n_rules, config.n_actions, agent.directions.shape[0])
    refresh_all(tables, agent)
    return tables


@njit(cache=True)
def refresh_all(q: QTables, agent: AgentParams) -> None:
    """Recompute every cache from the Q-sets."""
    for rule in range(q.points.shape[0]):
        for action in range(q.points.shape[1]):
            q.hypervolumes[rule, action] = _hypervolume(
                q.points[rule, action], q.counts[rule, action], agent.reference
            )
        _refresh_front(q, agent, rule)


@njit(cache=True)
def _refresh_front(q: QTables, agent: AgentParams, rule: int) -> None:
    """`Q*_l = ND(union_a q(l, a))` (paper eq. globle-Q), then `G*_l(i)`, `A*_l(i)`."""
    n_actions = q.points.shape[1]
    union = np.empty((q.front_points.shape[1], 3))
    union_actions = np.empty(q.front_points.shape[1], dtype=np.int64)
    n = 0
    for o in range(n_actions):
        action = agent.action_order[o]
        for j in range(q.counts[rule, action]):
            union[n] = q.points[rule, action, j]
            union_actions[n] = action
            n += 1
    keep = _non_dominated_mask(union, n)
    front = q.front_points[rule]
    m = 0
    for j in range(n):
        if keep[j]:
            front[m] = union[j]
            q.front_actions[rule, m] = union_actions[j]
            m += 1
    q.front_counts[rule] = m
    for i in range(agent.directions.shape[0]):
        j = _closest_to_ray(front, m, agent.reference, agent.directions[i])
        q.best_points[rule, i] = front[j]
        q.best_actions[rule, i] = q.front_actions[rule, j]


@njit(cache=True)
def _global_q(q: QTables, rules, strengths, n_fired: int, out) -> None:
    """`Q*_i(x) = sum_l Phi^l(x) G*_l(i)` for every ray `i` (paper eq. quanju-Q)."""
    out[:, :] = 0.0
    for c in range(n_fired):
        best = q.best_points[rules[c]]
        s = strengths[c]
        for i in range(out.shape[0]):
            for d in range(3):
                out[i, d] += s * best[i, d]


@njit(cache=True)
def _select_action(q: QTables, agent: AgentParams, rule: int, uniform: float, probs) -> int:
    """Boltzmann exploration: sample `Pr(. | l)` with one uniform number; greedy: the most
    probable action (ties to the straighter one)."""
    _action_probabilities(q.hypervolumes[rule], agent.tau, probs)
    if agent.greedy:
        best = agent.action_order[0]
        for o in range(1, probs.shape[0]):
            a = agent.action_order[o]
            if probs[a] > probs[best]:
                best = a
        return best
    cumulative = 0.0
    for a in range(probs.shape[0]):
        cumulative += probs[a]
        if uniform < cumulative:
            return a
    return probs.shape[0] - 1


@njit(cache=True)
def _update_rule(
    q: QTables,
    agent: AgentParams,
    rule: int,
    action: int,
    strength: float,
    reward,
    q_next,
    bootstrap: bool,
    candidates,
    nd_buffer,
) -> None:
    """The update of paper eqs. (wu-cha, update-q), SPEC section 6:
    `T_i = r + gamma Q*_i(x')`, `C = union_i {q_j + alpha Phi^l (T_i - q_j)}`,
    `q(l, a) <- prune_H(ND(C))`; then the rule's caches are refreshed."""
    k = q.counts[rule, action]
    q_set = q.points[rule, action]
    n_rays = agent.directions.shape[0]
    step = agent.alpha * strength
    n = 0
    for i in range(n_rays):
        for j in range(k):
            for d in range(3):
                target = reward[d] + agent.gamma * q_next[i, d] if bootstrap else reward[d]
                candidates[n, d] = q_set[j, d] + step * (target - q_set[j, d])
            n += 1
    keep = _non_dominated_mask(candidates, n)
    m = 0
    for j in range(n):
        if keep[j]:
            nd_buffer[m] = candidates[j]
            m += 1
    if m > n_rays:
        m = _prune_to_rays(nd_buffer, m, agent.reference, agent.directions, q_set)
    else:
        q_set[:m] = nd_buffer[:m]
    q.counts[rule, action] = m
    q.hypervolumes[rule, action] = _hypervolume(q_set, m, agent.reference)
    _refresh_front(q, agent, rule)


@njit(cache=True)
def _run_episode(q: QTables, agent: AgentParams, game, grid: GridParams, start, uniforms):
    """One training episode from game state `start`; `uniforms[t, c]` is the random number
    that picks the action of the `c`-th fired rule at step `t`. Returns
    `(steps, outcome, return vector)`."""
    n_rays = agent.directions.shape[0]
    state = start.copy()
    next_state = np.empty(6)
    x = np.empty(4)
    rules = np.empty(grid.max_fired, dtype=np.int64)
    strengths = np.empty(grid.max_fired)
    next_rules = np.empty(grid.max_fired, dtype=np.int64)
    next_strengths = np.empty(grid.max_fired)
    chosen = np.empty(grid.max_fired, dtype=np.int64)
    probs = np.empty(agent.action_values.shape[0])
    q_next = np.empty((n_rays, 3))
    reward = np.empty(3)
    episode_return = np.zeros(3)
    candidates = np.empty((n_rays * n_rays, 3))
    nd_buffer = np.empty((n_rays * n_rays, 3))

    _observation(state, game, x)
    n_fired = _fire(x, grid.lows, grid.highs, grid.n_sets, grid.kind, rules, strengths)
    steps = 0
    outcome = RUNNING
    while outcome == RUNNING:
        # each fired rule picks an action; the global action psi = sum_l Phi^l a^l
        steering = 0.0
        for c in range(n_fired):
            chosen[c] = _select_action(q, agent, rules[c], uniforms[steps, c], probs)
            steering += strengths[c] * agent.action_values[chosen[c]]
        _step(state, steering, _pursuer_steering(state, game), game, next_state)
        steps += 1
        outcome = _outcome(next_state, steps, game)
        _reward(state, next_state, outcome, game, reward)
        episode_return += reward
        _observation(next_state, game, x)
        n_next = _fire(x, grid.lows, grid.highs, grid.n_sets, grid.kind, next_rules, next_strengths)
        # every fired rule is updated from the same Q*(x'), computed before the updates;
        # a time-limit truncation still bootstraps
        _global_q(q, next_rules, next_strengths, n_next, q_next)
        bootstrap = outcome in (RUNNING, TIMEOUT)
        for c in range(n_fired):
            _update_rule(
                q,
                agent,
                rules[c],
                chosen[c],
                strengths[c],
                reward,
                q_next,
                bootstrap,
                candidates,
                nd_buffer,
            )
        state, next_state = next_state, state
        rules, next_rules = next_rules, rules
        strengths, next_strengths = next_strengths, strengths
        n_fired = n_next
    return steps, outcome, episode_return


@njit(cache=True)
def _mean_global_hypervolume(q: QTables, agent: AgentParams, rules, strengths, counts) -> float:
    """Global hypervolume (SPEC section 8): the hypervolume of `{Q*_i(x0)}` over the rays,
    averaged over the starts whose fired rules are `rules[s, :counts[s]]`."""
    q_star = np.empty((agent.directions.shape[0], 3))
    total = 0.0
    for s in range(counts.shape[0]):
        _global_q(q, rules[s], strengths[s], counts[s], q_star)
        total += _hypervolume(q_star, q_star.shape[0], agent.reference)
    return total / counts.shape[0]
