"""The training episode: one compiled loop that every fuzzy learner of the project plays.

A learner is two steps the loop calls at each decision (docs/algorithm.md, "Decision
interval" and "Q-sets, selection, fronts, update"):

- `select(learner, q, work, rule, uniform, preference)`: the action of a fired rule, from
  one uniform number (and, for a learner that explores toward one, the episode's
  preference); the loop blends the fired rules' actions into the steering
  `psi = sum_l Phi_l a_l` (docs/algorithm.md eq. 5);
- `learn(learner, q, work, fired, chosen, reward, next_fired, bootstrap)`: the update of
  the fired rules `fired = (rules, strengths, n)` and their actions `chosen` from the
  decision's summed `reward` and the rules `x'` fires (`next_fired`; `bootstrap` False at
  a terminal outcome, True on a timeout or a cut, which truncate).

`q` is the learner's tables, updated in place, and `work` its scratch, allocated by its
caller once for many episodes. Both steps are generic functions: each learner registers
its implementations for the type of its parameters with numba's `overload` (the MO-FQL
agent for `mofql.agent.AgentParams`, in `mofql.agent`; scalarised FQL for
`ScalarisedParams`, in `mofql.quality.scalarised`), and numba compiles, and caches on
disk, one loop per learner type, as it would for any argument type. The learner's
parameters carry `decision_interval` and `action_values`, which the loop reads.

The loop itself: the episode starts at `start`; each decision holds its steering for
`decision_interval` physics steps, or fewer when an outcome (checked after every physics
step) or the step budget `limit` ends the episode first; its reward is the sum of those
steps' rewards and `x'` the input after them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mofql.fuzzy import fire_rules
from mofql.game import RUNNING, TIMEOUT, observe, outcome_of, reward_of, steer_pursuer, step_players


def select(learner, q, work, rule, uniform, preference):
    """The action of fired rule `rule` (the module's docstring); compiled code only,
    implemented per learner type."""
    raise NotImplementedError("select is implemented per learner, in compiled code")


def learn(learner, q, work, fired, chosen, reward, next_fired, bootstrap):
    """The update of a decision's fired rules (the module's docstring); compiled code only,
    implemented per learner type."""
    raise NotImplementedError("learn is implemented per learner, in compiled code")


@njit(cache=True)
def falling_step(alpha, kappa, strength, visits, rule, action):
    """The step size of rule `rule`'s action `action` fired at `strength`, for either
    learner: `alpha Phi / (1 + n)^kappa` with `n = visits[rule, action]` the summed firing
    strength of the pair's earlier updates (kappa 0: the paper's constant alpha), then
    this update counted in `visits` (docs/algorithm.md, "Step sizes")."""
    step = alpha * strength
    if kappa > 0.0:
        step = step / (1.0 + visits[rule, action]) ** kappa
    visits[rule, action] += strength
    return step


@njit(cache=True)
def play_decision(
    state, next_state, steering, game, interval, limit, steps, step_reward, reward, total
):
    """Hold `steering` for up to `interval` physics steps from `state` (the pursuer following
    its strategy), stopping at an outcome or when `steps` reaches `limit`; `reward` becomes
    the sum of the steps' rewards, each also added to `total` (`step_reward` is scratch).
    Returns `(state, next_state, steps, outcome)`: the buffers swapped as many times as
    steps were played, so that the first holds the state reached, and the step count after
    them."""
    outcome = RUNNING
    for k in range(interval):
        step_players(state, steering, steer_pursuer(state, game), game, next_state)
        steps += 1
        outcome = outcome_of(next_state, steps, game)
        reward_of(state, next_state, outcome, game, step_reward)
        total += step_reward
        if k == 0:
            reward[:] = step_reward
        else:
            reward += step_reward
        state, next_state = next_state, state
        if outcome != RUNNING or steps >= limit:
            break
    return state, next_state, steps, outcome


@njit(cache=True, nogil=True)
def play_episode(learner, q, work, game, grid, start, uniforms, limit, preference):
    """One training episode of `learner` from game state `start`, updating `q` in place;
    `uniforms[t, c]` picks the action of the `c`-th fired rule at decision `t`;
    `preference` is the episode's preference direction (for a learner that explores toward
    one). The episode ends at its outcome or after `limit` physics steps, a cut at `limit`
    being a truncation. Returns `(physics steps, outcome, return vector)`, outcome RUNNING
    for a cut episode, the return summing every physics step's reward. It releases the GIL,
    so other threads of the process (a service worker's lease keeper) run meanwhile."""
    state = start.copy()
    next_state = np.empty(6)
    x = np.empty(grid.lows.shape[0])
    rules = np.empty(grid.max_fired, dtype=np.int64)
    strengths = np.empty(grid.max_fired)
    next_rules = np.empty(grid.max_fired, dtype=np.int64)
    next_strengths = np.empty(grid.max_fired)
    chosen = np.empty(grid.max_fired, dtype=np.int64)
    step_reward = np.empty(3)
    reward = np.empty(3)
    episode_return = np.zeros(3)

    observe(state, game, grid.inputs, x)
    n_fired = fire_rules(x, grid.lows, grid.highs, grid.n_sets, grid.kind, rules, strengths)
    steps = 0
    decisions = 0
    while True:
        # each fired rule picks an action; the global action psi = sum_l Phi_l a_l
        steering = 0.0
        for c in range(n_fired):
            chosen[c] = select(learner, q, work, rules[c], uniforms[decisions, c], preference)
            steering += strengths[c] * learner.action_values[chosen[c]]
        decisions += 1
        state, next_state, steps, outcome = play_decision(
            state,
            next_state,
            steering,
            game,
            learner.decision_interval,
            limit,
            steps,
            step_reward,
            reward,
            episode_return,
        )
        observe(state, game, grid.inputs, x)
        n_next = fire_rules(
            x, grid.lows, grid.highs, grid.n_sets, grid.kind, next_rules, next_strengths
        )
        # a timeout or a cut truncates: the value of x' still counts
        bootstrap = outcome in (RUNNING, TIMEOUT)
        fired, next_fired = (rules, strengths, n_fired), (next_rules, next_strengths, n_next)
        learn(learner, q, work, fired, chosen, reward, next_fired, bootstrap)
        if outcome != RUNNING or steps >= limit:
            return steps, outcome, episode_return
        rules, next_rules = next_rules, rules
        strengths, next_strengths = next_strengths, strengths
        n_fired = n_next
