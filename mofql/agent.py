"""The MO-FQL agent: Q-sets, hypervolume action selection, per-rule fronts, the global
Q-function per ray and the update with pruning to H (docs/algorithm.md, "Q-sets,
selection, fronts, update"; the equations cited are its).

Data layout (docs/algorithm.md, "Data layout"): the ragged Q-sets live in one fixed array
`points[rule, action, :H]` with `counts[rule, action]` rows in use. What changes only when
a rule is updated is cached per rule: each action's hypervolume, the rule's front
`Q*_l = ND(union_a q(l, a))` with the action of each point, and per training ray `i` the
point `G*_l(i)` of the front closest to it with its action `A*_l(i)`.

A whole episode runs in compiled code: the agent is a learner of `mofql.episode`'s loop
(its `select` and `learn` for `AgentParams`, below; `run_episode`); Python only sees
episodes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange, types
from numba.extending import overload
from numba.typed import List

from mofql.episode import falling_step, learn, play_episode, select
from mofql.pareto import (
    PREFERENCE_MEASURES,
    RAY,
    SetScratch,
    hypervolume_rows,
    hypervolume_sorted_rows,
    keep_marked,
    kept_rows,
    new_set_scratch,
    non_dominated_columns,
    order_desc_small,
    preferred_per_ray,
    preferred_point_of,
    set_bounds,
)
from mofql.selection import (
    EPSILON,
    EXPLORATIONS,
    GREEDY,
    MINMAX,
    minmax_probabilities,
    softmax_probabilities,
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
    visits: np.ndarray  # (rules, actions) n(l, a): the summed firing strength of its updates


class AgentParams(NamedTuple):
    """The agent's constants, in the form the kernels read."""

    reference: np.ndarray  # (3,) R
    directions: np.ndarray  # (H, 3) unit ray directions
    directions_t: np.ndarray  # (3, H) the same, as columns
    action_values: np.ndarray  # (actions,) steering angle of each action
    action_order: np.ndarray  # (actions,) actions from the centre out: the tie order
    alpha: float
    alpha_decay: float  # kappa: the step size is alpha Phi / (1 + n(l, a))^kappa
    gamma: float
    decision_interval: int  # physics steps per decision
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
        alpha_decay=config.alpha_decay,
        gamma=config.gamma,
        decision_interval=config.decision_interval,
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
        visits=np.zeros((n_rules, n_actions)),
    )


def stored_tables(tables: QTables) -> QTables:
    """`tables` as a file stores them: copies with every entry past a set's count (a Q-set's
    `counts`, a front's `front_counts`) zero, as `new_tables` leaves it. Those entries are
    never read, but a run that was resumed and one that was not leave different ones there:
    stored this way their files are equal byte for byte."""
    n_rays, front_size = tables.points.shape[2], tables.front_points.shape[1]
    past = np.arange(n_rays) >= tables.counts[..., None]
    points = tables.points.copy()
    points[past] = 0.0
    past_front = np.arange(front_size) >= tables.front_counts[:, None]
    front_points, front_actions = tables.front_points.copy(), tables.front_actions.copy()
    front_points[past_front] = 0.0
    front_actions[past_front] = 0
    return tables._replace(points=points, front_points=front_points, front_actions=front_actions)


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


@njit(cache=True, nogil=True)  # loading a policy: the service answers others meanwhile
def refresh_all(q: QTables, agent: AgentParams) -> None:
    """Recompute every cache from the Q-sets."""
    work = new_scratch(q.points.shape[1], q.points.shape[2])
    for rule in range(q.points.shape[0]):
        for action in range(q.points.shape[1]):
            q.hypervolumes[rule, action] = hypervolume_rows(
                q.points[rule, action], q.counts[rule, action], agent.reference
            )
        refresh_front(q, agent, rule, work)


@njit(cache=True)
def preferred_kept_per_ray(work: SetScratch, agent: AgentParams, m: int) -> None:
    """`work.chosen[i]`: the point of `work.kept_*[:m]` that training ray i picks under the
    preference measure (under "ray", the closest to the ray)."""
    preferred_per_ray(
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
def refresh_front(q: QTables, agent: AgentParams, rule: int, work: SetScratch) -> None:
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
    m = non_dominated_columns(work, n)
    front = q.front_points[rule]
    actions = q.front_actions[rule]
    kept_rows(work, m, front)
    actions[:m] = work.kept_labels[:m]
    q.front_counts[rule] = m
    preferred_kept_per_ray(work, agent, m)
    for i in range(agent.directions.shape[0]):
        j = work.chosen[i]
        q.best_points[rule, i] = front[j]
        q.best_actions[rule, i] = actions[j]


@njit(cache=True)
def global_q_into(q: QTables, rules, strengths, n_fired: int, out) -> None:
    """`Q*_i(x) = sum_l Phi^l(x) G*_l(i)` for every ray `i` (eq. 14)."""
    out[:, :] = 0.0
    for c in range(n_fired):
        best = q.best_points[rules[c]]
        s = strengths[c]
        for i in range(out.shape[0]):
            for d in range(3):
                out[i, d] += s * best[i, d]


@njit(cache=True)
def rule_action_for_ray(q: QTables, agent: AgentParams, rule: int, direction, bounds) -> int:
    """The action of the point of the rule's front `Q*_l` that the preference of the unit
    `direction` picks under the agent's preference measure (eq. 17; under "ray" the
    point closest to the ray): what rule `l` does for that preference. `bounds`: scratch
    (2, 3) for the front's ideal and nadir."""
    front = q.front_points[rule]
    n = q.front_counts[rule]
    if agent.measure != RAY:
        set_bounds(front[:, 0], front[:, 1], front[:, 2], n, bounds)
    j = preferred_point_of(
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
def select_action(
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
        return rule_action_for_ray(q, agent, rule, direction, bounds)
    if agent.exploration == MINMAX:
        minmax_probabilities(q.hypervolumes[rule], agent.tau, probs)
    else:
        softmax_probabilities(q.hypervolumes[rule], agent.tau, probs)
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
    preferred_kept_per_ray(work, agent, m)
    work.keep[:m] = False
    for i in range(agent.directions.shape[0]):
        work.keep[work.chosen[i]] = True
    return keep_marked(work, m, work.kept_x, work.kept_y, work.kept_z, work.kept_labels)


@njit(cache=True)
def _store(q: QTables, agent: AgentParams, rule: int, action: int, work: SetScratch, m):
    """`q(l, a) <-` the `m` points `work.kept_*[:m]`, in candidate order; then `HV(l, a)`
    and the rule's front refreshed."""
    q_set = q.points[rule, action]
    kept_rows(work, m, q_set)
    q.counts[rule, action] = m
    order_desc_small(q_set[:, 2], m, work.hv_order)
    q.hypervolumes[rule, action] = hypervolume_sorted_rows(
        q_set, m, agent.reference, work.hv_order, work.hv_x, work.hv_y
    )
    refresh_front(q, agent, rule, work)


@njit(cache=True)
def update_rule(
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

        C = union_i { q_j + alpha_n Phi^l (T_i - q_j) },  T_i = r + gamma Q*_i(x')
        q(l, a) <- prune_H( ND(C) )

    with `alpha_n = alpha / (1 + n(l, a))^kappa` (`alpha_decay`; kappa = 0, the paper's
    constant alpha, by default), `n(l, a)` the summed firing strength of the pair's earlier
    updates, which this one then adds to. `_candidates` builds C, `non_dominated_columns`
    is ND, `_prune_to_rays` is prune_H (only when more than H points remain), `_store`
    writes q(l, a) back with its caches. tests/reference.py is the same update in plain
    numpy, one statement per equation; the compiled episodes must match it exactly
    (tests/test_agent.py)."""
    step = falling_step(agent.alpha, agent.alpha_decay, strength, q.visits, rule, action)
    n = _candidates(
        q.points[rule, action],
        q.counts[rule, action],
        step,
        agent.gamma,
        reward,
        q_next,
        bootstrap,
        work,
    )
    m = non_dominated_columns(work, n)
    if m > agent.directions.shape[0]:
        m = _prune_to_rays(work, agent, m)
    _store(q, agent, rule, action, work, m)


@njit(cache=True)
def _update_fired(
    q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, work, first, stride
) -> None:
    """The updates of the fired rules `first, first + stride, ...` of a step."""
    for c in range(first, n_fired, stride):
        update_rule(q, agent, rules[c], chosen[c], strengths[c], reward, q_next, bootstrap, work)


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


class EpisodeWork(NamedTuple):
    """The agent's scratch for its training episodes (`mofql.episode.play_episode`'s
    `work`), allocated once per run: the set buffers of the rule updates (one `SetScratch`
    updates the fired rules one after another; a typed list of them, one per thread,
    spreads them over threads), the action probabilities, the preference measure's bounds
    and `Q*(x')`."""

    works: object  # SetScratch, or numba.typed.List of SetScratch
    probs: np.ndarray  # (actions,)
    bounds: np.ndarray  # (2, 3)
    q_next: np.ndarray  # (H, 3)


def episode_work(agent: AgentParams, threads: int = 1) -> EpisodeWork:
    """The scratch of `agent`'s episodes: with `threads` > 1 each step's rule updates run on
    that many threads (numba's, set by the caller), else serially. The threaded update is
    compiled only when a run asks for threads (its compilation is slow)."""
    n_actions, n_rays = agent.action_values.shape[0], agent.directions.shape[0]
    if threads > 1:
        works = List()
        for _ in range(threads):
            works.append(new_scratch(n_actions, n_rays))
    else:
        works = new_scratch(n_actions, n_rays)
    return EpisodeWork(works, np.empty(n_actions), np.empty((2, 3)), np.empty((n_rays, 3)))


def _is_agent(learner) -> bool:
    return getattr(learner, "instance_class", None) is AgentParams  # a numba named tuple


@overload(select)
def _select(learner, q, work, rule, uniform, preference):
    """MO-FQL's choice of a fired rule's action: `select_action` (docs/algorithm.md,
    "Exploration")."""
    if not _is_agent(learner):
        return None

    def select_agent(learner, q, work, rule, uniform, preference):
        return select_action(q, learner, rule, uniform, work.probs, preference, work.bounds)

    return select_agent


@overload(learn)
def _learn(learner, q, work, fired, chosen, reward, next_fired, bootstrap):
    """MO-FQL's update (docs/algorithm.md, "Update"): every fired rule is updated from the
    same `Q*(x')`, computed before the updates; serially with one scratch, on threads with
    a list of them (`EpisodeWork.works`)."""
    if not _is_agent(learner):
        return None
    update_fired = (
        _update_fired_threads if isinstance(work.types[0], types.ListType) else _update_fired_serial
    )

    def learn_agent(learner, q, work, fired, chosen, reward, next_fired, bootstrap):
        rules, strengths, n_fired = fired
        next_rules, next_strengths, n_next = next_fired
        global_q_into(q, next_rules, next_strengths, n_next, work.q_next)
        update_fired(
            q,
            learner,
            rules,
            chosen,
            strengths,
            n_fired,
            reward,
            work.q_next,
            bootstrap,
            work.works,
        )

    return learn_agent


@njit(cache=True)
def _update_fired_serial(
    q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, work
) -> None:
    """The fired rules' updates one after another, with the one scratch `work`."""
    _update_fired(
        q, agent, rules, chosen, strengths, n_fired, reward, q_next, bootstrap, work, 0, 1
    )


def run_episode(
    q: QTables, agent: AgentParams, work: EpisodeWork, game, grid, start, uniforms, preference
):
    """One MO-FQL training episode (`mofql.episode.play_episode`) from game state `start`,
    to the game's time limit; `uniforms[t, c]` picks the action of the `c`-th fired rule at
    decision `t`, `preference` is the direction epsilon exploration steers toward. Returns
    `(physics steps, outcome, return vector)`."""
    return play_episode(agent, q, work, game, grid, start, uniforms, game.max_steps, preference)


@njit(cache=True)
def mean_global_hypervolume(q: QTables, agent: AgentParams, rules, strengths, counts) -> float:
    """Global hypervolume (eq. 18): the hypervolume of `{Q*_i(x0)}` over the rays,
    averaged over the starts whose fired rules are `rules[s, :counts[s]]`."""
    q_star = np.empty((agent.directions.shape[0], 3))
    total = 0.0
    for s in range(counts.shape[0]):
        global_q_into(q, rules[s], strengths[s], counts[s], q_star)
        total += hypervolume_rows(q_star, q_star.shape[0], agent.reference)
    return total / counts.shape[0]
