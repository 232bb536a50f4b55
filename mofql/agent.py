"""The MO-FQL agent: Q-sets, hypervolume action selection, per-rule fronts, the global
Q-function per ray and the update with pruning to H (docs/algorithm.md, "Q-sets,
selection, fronts, update"; the equations cited are its).

Data layout (docs/algorithm.md, "Data layout"): the ragged Q-sets live in one fixed array
`points[rule, action, :H]` with `counts[rule, action]` rows in use. What changes only when
a rule is updated is cached per rule: each action's hypervolume, the rule's front
`Q*_l = ND(union_a q(l, a))` with the action of each point, and per training ray `i` the
point `G*_l(i)` of the front closest to it with its action `A*_l(i)`.

A whole episode runs in compiled code (`_run_episode`); Python only sees episodes.
"""

from __future__ import annotations

import types
from typing import NamedTuple

import numpy as np
from numba import njit, prange
from numba.typed import List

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
    PREFERENCE_MEASURES,
    RAY,
    SetScratch,
    _hypervolume,
    _hypervolume_sorted,
    _keep_marked,
    _kept_rows,
    _non_dominated_columns,
    _order_desc_small,
    _preferred_per_ray,
    _preferred_point,
    _set_bounds,
    new_set_scratch,
)
from mofql.selection import (
    EPSILON,
    EXPLORATIONS,
    GREEDY,
    MINMAX,
    _action_probabilities,
    _minmax_probabilities,
)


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
    directions_t: np.ndarray  # (3, H) the same, as columns
    action_values: np.ndarray  # (actions,) steering angle of each action
    action_order: np.ndarray  # (actions,) actions from the centre out: the tie order
    alpha: float
    gamma: float
    tau: float
    exploration: int  # its index in EXPLORATIONS
    epsilon: float
    measure: int  # the preference measure: its index in PREFERENCE_MEASURES


class GridParams(NamedTuple):
    """The rule grid and the input set, in the form the kernels read: they belong to the
    evader (its config), not to the game, like the decision interval."""

    lows: np.ndarray
    highs: np.ndarray
    n_sets: np.ndarray
    kind: int
    max_fired: int
    inputs: int  # the input set's code (mofql.fuzzy.INPUT_SETS), for _observation


def centre_out_order(n_actions: int) -> np.ndarray:
    """Actions ordered by growing |steering|, left before right: where two actions tie
    (equal points, equal probabilities), the straighter one is taken."""
    centre = (n_actions - 1) / 2
    return np.array(sorted(range(n_actions), key=lambda a: (abs(a - centre), a)), dtype=np.int64)


def agent_params(config) -> AgentParams:
    return AgentParams(
        reference=config.reference_point,
        directions=np.ascontiguousarray(config.ray_directions),
        directions_t=np.ascontiguousarray(config.ray_directions.T),
        action_values=config.actions,
        action_order=centre_out_order(config.n_actions),
        alpha=config.alpha,
        gamma=config.gamma,
        tau=config.tau,
        exploration=EXPLORATIONS.index(config.exploration),
        epsilon=config.epsilon,
        measure=PREFERENCE_MEASURES.index(config.preference_measure),
    )


def grid_params(config) -> GridParams:
    grid = config.rule_grid()
    return GridParams(grid.lows, grid.highs, grid.n_sets, grid.kind, grid.max_fired, grid.inputs)


def new_tables(n_rules: int, n_actions: int, n_rays: int) -> QTables:
    """Q-sets initialised to `{(0, 0, 0)}` (eq. 6); caches left for `refresh_all`."""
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
def new_scratch(n_actions: int, n_rays: int) -> SetScratch:
    """The work buffers of one update and of a rule's front (`mofql.pareto.SetScratch`),
    allocated once per episode (no allocation per step), for the largest set either
    handles: the k*H <= H*H candidates of an update, the m*H points of a rule's union."""
    return new_set_scratch(max(n_rays * n_rays, n_actions * n_rays), n_rays)


@njit(cache=True)
def refresh_all(q: QTables, agent: AgentParams) -> None:
    """Recompute every cache from the Q-sets."""
    work = new_scratch(q.points.shape[1], q.points.shape[2])
    for rule in range(q.points.shape[0]):
        for action in range(q.points.shape[1]):
            q.hypervolumes[rule, action] = _hypervolume(
                q.points[rule, action], q.counts[rule, action], agent.reference
            )
        _refresh_front(q, agent, rule, work)


@njit(cache=True)
def _preferred_kept_per_ray(work: SetScratch, agent: AgentParams, m: int) -> None:
    """`work.chosen[i]`: the point of `work.kept_*[:m]` that training ray i picks under the
    preference measure (under "ray", the closest to the ray)."""
    _preferred_per_ray(
        work.kept_x,
        work.kept_y,
        work.kept_z,
        m,
        agent.measure,
        agent.reference,
        agent.directions_t,
        work.distance,
        work.projection,
        work.bounds,
        work.chosen,
    )


@njit(cache=True)
def _refresh_front(q: QTables, agent: AgentParams, rule: int, work: SetScratch) -> None:
    """`Q*_l = ND(union_a q(l, a))` (eq. 13), then `G*_l(i)`, `A*_l(i)`: the
    front point training ray i picks under the preference measure, and its action."""
    n = 0
    for o in range(q.points.shape[1]):
        action = agent.action_order[o]
        for j in range(q.counts[rule, action]):
            work.xs[n] = q.points[rule, action, j, 0]
            work.ys[n] = q.points[rule, action, j, 1]
            work.zs[n] = q.points[rule, action, j, 2]
            work.labels[n] = action
            n += 1
    m = _non_dominated_columns(work, n)
    front = q.front_points[rule]
    actions = q.front_actions[rule]
    _kept_rows(work, m, front)
    actions[:m] = work.kept_labels[:m]
    q.front_counts[rule] = m
    _preferred_kept_per_ray(work, agent, m)
    for i in range(agent.directions.shape[0]):
        j = work.chosen[i]
        q.best_points[rule, i] = front[j]
        q.best_actions[rule, i] = actions[j]


@njit(cache=True)
def _global_q(q: QTables, rules, strengths, n_fired: int, out) -> None:
    """`Q*_i(x) = sum_l Phi^l(x) G*_l(i)` for every ray `i` (eq. 14)."""
    out[:, :] = 0.0
    for c in range(n_fired):
        best = q.best_points[rules[c]]
        s = strengths[c]
        for i in range(out.shape[0]):
            for d in range(3):
                out[i, d] += s * best[i, d]


@njit(cache=True)
def _rule_action_for_ray(q: QTables, agent: AgentParams, rule: int, direction, bounds) -> int:
    """The action of the point of the rule's front `Q*_l` that the preference of the unit
    `direction` picks under the agent's preference measure (eq. 17; under "ray" the
    point closest to the ray): what rule `l` does for that preference. `bounds`: scratch
    (2, 3) for the front's ideal and nadir."""
    front = q.front_points[rule]
    n = q.front_counts[rule]
    if agent.measure != RAY:
        _set_bounds(front[:, 0], front[:, 1], front[:, 2], n, bounds)
    j = _preferred_point(
        front[:, 0],
        front[:, 1],
        front[:, 2],
        n,
        agent.measure,
        agent.reference,
        direction[0],
        direction[1],
        direction[2],
        bounds,
    )
    return q.front_actions[rule, j]


@njit(cache=True)
def _select_action(
    q: QTables, agent: AgentParams, rule: int, uniform: float, probs, direction, bounds
) -> int:
    """A fired rule's action during training, from one uniform number `uniform`:
    - boltzmann (eq. 11): sample `Pr(. | l) = softmax(tau * HV / sum HV)`;
    - minmax: sample `softmax(tau * (HV - min HV) / (max HV - min HV))`, the rule's
      hypervolumes stretched to [0, 1] so that tau acts;
    - greedy: the most probable action of boltzmann (ties to the straighter one);
    - epsilon: below `epsilon`, the same number rescaled picks a uniform random action;
      else the action the episode's preference `direction` picks (as the policy serves
      it; `bounds` is its scratch)."""
    if agent.exploration == EPSILON:
        if uniform < agent.epsilon:
            return min(int(uniform / agent.epsilon * probs.shape[0]), probs.shape[0] - 1)
        return _rule_action_for_ray(q, agent, rule, direction, bounds)
    if agent.exploration == MINMAX:
        _minmax_probabilities(q.hypervolumes[rule], agent.tau, probs)
    else:
        _action_probabilities(q.hypervolumes[rule], agent.tau, probs)
    if agent.exploration == GREEDY:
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
def _candidates(
    q_set, k: int, step: float, gamma: float, reward, q_next, bootstrap: bool, work: SetScratch
) -> int:
    """Eqs. 15 and 16 before the filter: for every ray `i` the target
    `T_i = r + gamma Q*_i(x')` (`T_i = r` at a terminal outcome) and the TD errors
    `eps_i = T_i (-) q`; then `C = union_i {q_j + alpha Phi^l eps_ij : j = 1..k}` into the
    columns `work.xs/ys/zs`, ray-major and row-minor (`step = alpha Phi^l`). Returns `|C|`."""
    n = 0
    for i in range(q_next.shape[0]):
        t0 = reward[0] + gamma * q_next[i, 0] if bootstrap else reward[0]
        t1 = reward[1] + gamma * q_next[i, 1] if bootstrap else reward[1]
        t2 = reward[2] + gamma * q_next[i, 2] if bootstrap else reward[2]
        for j in range(k):
            work.xs[n] = q_set[j, 0] + step * (t0 - q_set[j, 0])
            work.ys[n] = q_set[j, 1] + step * (t1 - q_set[j, 1])
            work.zs[n] = q_set[j, 2] + step * (t2 - q_set[j, 2])
            n += 1
    return n


@njit(cache=True)
def _prune_to_rays(work: SetScratch, agent: AgentParams, m: int) -> int:
    """The paper's "uniform sampling to retain H representative Q-values": of the `m`
    non-dominated candidates `work.kept_*[:m]`, each training ray keeps the point it picks
    (under the preference measure; under "ray" the closest), each point once; the kept
    points are compacted in order at the front of `work.kept_*`. Returns how many."""
    _preferred_kept_per_ray(work, agent, m)
    work.keep[:m] = False
    for i in range(agent.directions.shape[0]):
        work.keep[work.chosen[i]] = True
    return _keep_marked(work, m, work.kept_x, work.kept_y, work.kept_z, work.kept_labels)


@njit(cache=True)
def _store(q: QTables, agent: AgentParams, rule: int, action: int, work: SetScratch, m):
    """`q(l, a) <-` the `m` points `work.kept_*[:m]`, in candidate order; then `HV(l, a)`
    and the rule's front refreshed."""
    q_set = q.points[rule, action]
    _kept_rows(work, m, q_set)
    q.counts[rule, action] = m
    _order_desc_small(q_set[:, 2], m, work.hv_order)
    q.hypervolumes[rule, action] = _hypervolume_sorted(
        q_set, m, agent.reference, work.hv_order, work.hv_x, work.hv_y
    )
    _refresh_front(q, agent, rule, work)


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
    work: SetScratch,
) -> None:
    """The update of one fired rule `l` and its chosen action `a` (eqs. 15 and 16,
    docs/algorithm.md "Update"), in the paper's steps:

        C = union_i { q_j + alpha Phi^l (T_i - q_j) },  T_i = r + gamma Q*_i(x')
        q(l, a) <- prune_H( ND(C) )

    `_candidates` builds C, `_non_dominated_columns` is ND, `_prune_to_rays` is prune_H
    (only when more than H points remain), `_store` writes q(l, a) back with its caches.
    tests/reference.py is the same update in plain numpy, one statement per equation; the
    compiled episodes must match it exactly (tests/test_agent.py)."""
    n = _candidates(
        q.points[rule, action],
        q.counts[rule, action],
        agent.alpha * strength,
        agent.gamma,
        reward,
        q_next,
        bootstrap,
        work,
    )
    m = _non_dominated_columns(work, n)
    if m > agent.directions.shape[0]:
        m = _prune_to_rays(work, agent, m)
    _store(q, agent, rule, action, work, m)


@njit(cache=True)
def _update_fired(
    q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, work, first, stride
) -> None:
    """The updates of the fired rules `first, first + stride, ...` of a step."""
    for c in range(first, n_fired, stride):
        _update_rule(q, agent, rules[c], chosen[c], strengths[c], reward, q_next, bootstrap, work)


@njit(cache=True, parallel=True, nogil=True)
def _update_fired_threads(
    q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, works
) -> None:
    """The fired rules' updates spread over `len(works)` threads, thread `t` updating the
    rules `t, t + threads, ...` with its own scratch. The updates of one step touch
    distinct rules and read the same `Q*(x')`, so the result is the serial one exactly."""
    threads = len(works)
    for t in prange(threads):
        first = np.int64(t)
        _update_fired(
            q,
            agent,
            rules,
            chosen,
            strengths,
            n_fired,
            reward,
            q_next,
            bootstrap,
            works[first],
            first,
            threads,
        )


@njit(cache=True)
def _update_fired_serial(
    q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, works
) -> None:
    """The fired rules' updates one after another, with the scratch `works[0]`."""
    _update_fired(
        q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, works[0], 0, 1
    )


def _episode(
    q: QTables,
    agent: AgentParams,
    game,
    grid: GridParams,
    start,
    uniforms,
    threads,
    decision_interval,
    preference,
):
    """One training episode from game state `start`; `uniforms[t, c]` is the random number
    that picks the action of the `c`-th fired rule at decision `t`; `preference` is the
    episode's preference direction (what epsilon exploration steers toward). Returns
    `(steps, outcome, return vector)`, steps counting physics steps and the return summing
    every physics step's reward. It releases the GIL, so other threads of the process
    (a service worker's lease keeper) run during a long episode. `_run_episode_threads`
    runs each step's updates on `threads` threads (numba's, set by the caller).

    A decision holds its steering for `decision_interval` physics steps, or fewer when an
    outcome (checked after every physics step) ends the episode first; its reward is the
    sum of those steps' rewards, `x'` the input after them, and `gamma` applies once per
    decision."""
    n_rays = agent.directions.shape[0]
    state = start.copy()
    next_state = np.empty(6)
    x = np.empty(grid.lows.shape[0])
    rules = np.empty(grid.max_fired, dtype=np.int64)
    strengths = np.empty(grid.max_fired)
    next_rules = np.empty(grid.max_fired, dtype=np.int64)
    next_strengths = np.empty(grid.max_fired)
    chosen = np.empty(grid.max_fired, dtype=np.int64)
    probs = np.empty(agent.action_values.shape[0])
    bounds = np.empty((2, 3))
    q_next = np.empty((n_rays, 3))
    step_reward = np.empty(3)
    reward = np.empty(3)
    episode_return = np.zeros(3)
    works = List()
    for _ in range(threads):
        works.append(new_scratch(agent.action_values.shape[0], n_rays))

    _observation(state, game, grid.inputs, x)
    n_fired = _fire(x, grid.lows, grid.highs, grid.n_sets, grid.kind, rules, strengths)
    steps = 0
    decisions = 0
    outcome = RUNNING
    while outcome == RUNNING:
        # each fired rule picks an action; the global action psi = sum_l Phi^l a^l
        steering = 0.0
        for c in range(n_fired):
            chosen[c] = _select_action(
                q, agent, rules[c], uniforms[decisions, c], probs, preference, bounds
            )
            steering += strengths[c] * agent.action_values[chosen[c]]
        decisions += 1
        # the steering is held for the decision's physics steps; their rewards are summed
        for k in range(decision_interval):
            _step(state, steering, _pursuer_steering(state, game), game, next_state)
            steps += 1
            outcome = _outcome(next_state, steps, game)
            _reward(state, next_state, outcome, game, step_reward)
            episode_return += step_reward
            if k == 0:
                reward[:] = step_reward
            else:
                reward += step_reward
            state, next_state = next_state, state
            if outcome != RUNNING:
                break
        _observation(state, game, grid.inputs, x)
        n_next = _fire(x, grid.lows, grid.highs, grid.n_sets, grid.kind, next_rules, next_strengths)
        # every fired rule is updated from the same Q*(x'), computed before the updates;
        # a time-limit truncation still bootstraps
        _global_q(q, next_rules, next_strengths, n_next, q_next)
        bootstrap = outcome in (RUNNING, TIMEOUT)
        update_fired(q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, works)  # type: ignore[name-defined]  # noqa: F821 (bound by _episode_kernel)
        rules, next_rules = next_rules, rules
        strengths, next_strengths = next_strengths, strengths
        n_fired = n_next
    return steps, outcome, episode_return


def _episode_kernel(name: str, update_fired):
    """`_episode` compiled with `update_fired` as the update of a step's fired rules: one
    body, two kernels, each cached under its own name, so that a serial run never compiles
    (nor loads) the threaded update, whose compilation is slow."""
    function = types.FunctionType(
        _episode.__code__, {**globals(), "update_fired": update_fired}, name, _episode.__defaults__
    )
    function.__qualname__ = name
    function.__doc__ = _episode.__doc__
    return njit(cache=True, nogil=True)(function)


_run_episode = _episode_kernel("_run_episode", _update_fired_serial)
_run_episode_threads = _episode_kernel("_run_episode_threads", _update_fired_threads)


@njit(cache=True)
def _mean_global_hypervolume(q: QTables, agent: AgentParams, rules, strengths, counts) -> float:
    """Global hypervolume (eq. 18): the hypervolume of `{Q*_i(x0)}` over the rays,
    averaged over the starts whose fired rules are `rules[s, :counts[s]]`."""
    q_star = np.empty((agent.directions.shape[0], 3))
    total = 0.0
    for s in range(counts.shape[0]):
        _global_q(q, rules[s], strengths[s], counts[s], q_star)
        total += _hypervolume(q_star, q_star.shape[0], agent.reference)
    return total / counts.shape[0]
