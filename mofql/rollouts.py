"""Greedy episodes of a fixed evader, compiled and batched: what evaluation rolls out.

An evader here is one of two kinds, both fixed for the episode:
- a **rule table**: each fuzzy rule's action (`rule_actions[rule]`), as a learned policy
  gives it for one preference; the steering is `psi = sum_l Phi^l(x) a^l` over the rules
  the input `x` fires (docs/algorithm.md, equation (5)). MO-FQL for a preference
  (`Policy.rule_actions`) and a scalarised FQL run are both rule tables.
- a **controller** of `mofql.controllers`, which reads the whole game state.

`play_batch` plays every evader of a batch from every start, so that a policy's whole
preference grid is one compiled call.

The evader decides every `decision_interval` physics steps (the config's: a property of the
policy, not of the game, so it is kept when the batch is played in another game): its
steering is computed at physics steps 0, k, 2k, ... and held in between. Outcomes, the
return and the discounted return (discounted per physics step) are still taken at every
physics step, so evaders of different intervals are measured alike.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from mofql.agent import grid_params
from mofql.controllers import steer_controller
from mofql.fuzzy import fire_rules
from mofql.game import (
    OUTCOMES,
    RUNNING,
    distances,
    observe,
    outcome_of,
    reward_of,
    steer_pursuer,
    step_players,
)

RULE_TABLE = -1  # `controller` value of an evader that steers by its rule table


@njit(cache=True, nogil=True)
def play_greedy(
    rule_actions,
    controller,
    action_values,
    game,
    grid,
    interval,
    start,
    discount,
    trajectory,
    record,
):
    """One greedy episode from `start`, the steering recomputed every `interval` physics
    steps; with `record` the states go into `trajectory[: steps + 1]`. Returns `(steps,
    outcome, return, discounted return, least d_EO)`, all per physics step: the return is
    the sum of the vector rewards, the discounted one `sum_t discount^t r_t`."""
    state = start.copy()
    next_state = np.empty(6)
    x = np.empty(grid.lows.shape[0])
    rules = np.empty(grid.max_fired, dtype=np.int64)
    strengths = np.empty(grid.max_fired)
    reward = np.empty(3)
    episode_return = np.zeros(3)
    discounted = np.zeros(3)
    weight = 1.0
    if record:
        trajectory[0] = state
    least = distances(state, game)[2]
    steps = 0
    outcome = RUNNING
    steering = 0.0
    while outcome == RUNNING:
        if steps % interval == 0:  # a decision; in between, its steering is held
            if controller == RULE_TABLE:
                observe(state, game, grid.inputs, x)
                n = fire_rules(x, grid.lows, grid.highs, grid.n_sets, grid.kind, rules, strengths)
                steering = 0.0
                for c in range(n):
                    steering += strengths[c] * action_values[rule_actions[rules[c]]]
            else:
                steering = steer_controller(controller, state, game)
        step_players(state, steering, steer_pursuer(state, game), game, next_state)
        steps += 1
        outcome = outcome_of(next_state, steps, game)
        reward_of(state, next_state, outcome, game, reward)
        for d in range(3):
            episode_return[d] += reward[d]
            discounted[d] += weight * reward[d]
        weight *= discount
        least = min(least, distances(next_state, game)[2])
        if record:
            trajectory[steps] = next_state
        state, next_state = next_state, state
    return steps, outcome, episode_return, discounted, least


@njit(cache=True, nogil=True)
def _play_batch(
    rule_tables,
    controller,
    action_values,
    game,
    grid,
    interval,
    starts,
    discount,
    outcomes,
    steps,
    returns,
    discounted,
    least,
):
    """`play_greedy` of every rule table `p` (or the controller, for `p = 0` alone) from every
    start `s`, into the `(P, S, ...)` output arrays."""
    unused = np.empty((1, 6))
    for p in range(outcomes.shape[0]):
        for s in range(starts.shape[0]):
            n, outcome, total, total_discounted, nearest = play_greedy(
                rule_tables[p],
                controller,
                action_values,
                game,
                grid,
                interval,
                starts[s],
                discount,
                unused,
                False,
            )
            outcomes[p, s] = outcome
            steps[p, s] = n
            returns[p, s] = total
            discounted[p, s] = total_discounted
            least[p, s] = nearest


class Episodes(NamedTuple):
    """The greedy episodes of `P` evaders from `S` starts."""

    outcomes: np.ndarray  # (P, S) outcome codes of mofql.game
    steps: np.ndarray  # (P, S)
    returns: np.ndarray  # (P, S, 3) sums of the vector rewards
    discounted_returns: np.ndarray  # (P, S, 3)
    least_obstacle_distance: np.ndarray  # (P, S) least d_EO of each episode

    def outcome_counts(self, p: int) -> dict[str, int]:
        """How many of evader `p`'s episodes end in each outcome (target, captured,
        collision, out_of_bounds, timeout)."""
        codes = np.bincount(self.outcomes[p], minlength=len(OUTCOMES))
        return {name: int(codes[k]) for k, name in enumerate(OUTCOMES) if k != RUNNING}

    def outcome_rates(self, p: int) -> dict[str, float]:
        """Evader `p`'s share of its episodes ending in each outcome."""
        n = self.outcomes.shape[1]
        return {name: count / n for name, count in self.outcome_counts(p).items()}


def new_episodes(evaders: int, starts: int) -> Episodes:
    """Zeroed `Episodes` of `evaders` x `starts` episodes, to be filled."""
    return Episodes(
        outcomes=np.zeros((evaders, starts), dtype=np.int64),
        steps=np.zeros((evaders, starts), dtype=np.int64),
        returns=np.zeros((evaders, starts, 3)),
        discounted_returns=np.zeros((evaders, starts, 3)),
        least_obstacle_distance=np.zeros((evaders, starts)),
    )


def play_batch(
    config, starts, discount: float, rule_tables=None, controller: int = RULE_TABLE, game=None
) -> Episodes:
    """Greedy episodes from every start (`(S, 6)` game states) of each row of `rule_tables`
    (`(P, rules)` action indices of the rule grid and actions of `config`), or of
    `controller` (P = 1). The game is `game` (`GameParams`), by default `config`'s; a
    policy's evader decides every `config.decision_interval` physics steps whatever the
    game, a controller at every physics step (it learns nothing and has no interval)."""
    starts = np.ascontiguousarray(starts, dtype=np.float64).reshape(-1, 6)
    if controller == RULE_TABLE:
        if rule_tables is None:
            raise ValueError("give the rule tables to play, or a controller")
        tables = np.ascontiguousarray(rule_tables, dtype=np.int64)
        n_rules = config.rule_grid().n_rules
        if tables.ndim != 2 or tables.shape[1] != n_rules:
            raise ValueError(f"rule_tables must be (P, {n_rules}), got shape {tables.shape}")
        if tables.size and (tables.min() < 0 or tables.max() >= config.n_actions):
            raise ValueError(f"rule actions must be in [0, {config.n_actions})")
    else:
        tables = np.zeros((1, 1), dtype=np.int64)
    if not 0.0 <= discount <= 1.0:
        raise ValueError(f"discount must be in [0, 1], got {discount!r}")
    episodes = new_episodes(tables.shape[0], starts.shape[0])
    _play_batch(
        tables,
        controller,
        config.actions,
        config.game_params() if game is None else game,
        grid_params(config),
        config.decision_interval if controller == RULE_TABLE else 1,
        starts,
        float(discount),
        *episodes,
    )
    return episodes
