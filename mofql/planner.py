"""A planner that knows the model: the yardstick of what a policy could attain.

The game is deterministic and known: from a start, each sequence of the evader's steering
choices (one of the config's `n_actions` angles every `decision_interval` physics steps, as
a learned policy decides) gives one episode. The planner searches those sequences for the
one that maximises the weighted discounted return `w . sum_t discount^t r_t` (the harness's
measure: per physics step, the measurement game's rewards, docs/algorithm.md eq. 2), with a
**beam search over decisions**:

- the beam starts as the start state alone; each decision expands every beam node by every
  action, playing its `decision_interval` physics steps (the pursuer following its strategy
  and the outcome checked after every step, as in `mofql.rollouts`);
- a child that ends the episode (target, capture, collision, out of the arena, or the time
  limit) is a complete plan: the best complete plan so far is kept;
- the other children are ranked by their weighted discounted return so far; at most one is
  kept per cell of the evader's pose (`cell` metres in x and y, `headings` bins of its
  heading), the best of each cell, and the best `beam` of those form the next beam. The
  cells keep the beam spread over the arena, so a detour (around the obstacle, away from the
  pursuer) survives beside the greedy paths.

The result is the best complete plan found: a steering sequence that really attains the
reported return (replaying it gives the same episode), so the planner's value is an
**approximation from below** of the attainable (a larger beam can only find as good or
better plans in practice, not in theory). It plans from the full, exact state, open loop
(the game has no noise), for one start and one weight vector at a time: a yardstick, not a
policy that could be served.

With `PlannerSettings.controllers` (the default) each start's plan is then the better of the
beam's plan and the plays of the full-state controllers (`mofql.controllers.CONTROLLERS`,
which steer every physics step) from that start, by the same weighted discounted return:
where the beam's pose cells prune a path a controller takes (a late dash past a pursuer that
leads its aim), the yardstick still sits at or above every controller. It stays a play that
is attained, so still an approximation from below; `Plans.played_by` says which one it is.

Cost: about `decisions x beam x n_actions x decision_interval` physics steps per plan
(80 x 512 x 7 x 5 = 1.4 million at the defaults), plus the controllers' plays of each start
once per call; docs/performance.md ("The planner") gives the measured time.

Per start, `decide` answers two questions with the axis preferences' plans: **winnable**
(the target-only plan reaches the target) and **evadable** (the evade-only plan is not
captured before the episode ends: it survives to the time limit or reaches the target, which
ends the game). For these two searches the outcome asked about carries a bonus of
`DECISION_BONUS` on the objective (the target-only search gains it on reaching the target,
the evade-only search loses it on capture): discounted returns alone could prefer a fast
path that is captured just short of the target to a slower one that reaches it.
"""

from __future__ import annotations

import functools
import hashlib
import math
import numbers
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.game import (
    CAPTURED,
    RUNNING,
    TARGET,
    GameParams,
    distances,
    outcome_of,
    reward_of,
    steer_pursuer,
    step_players,
    wrap_angle,
)
from mofql.rollouts import Episodes, play_batch

# the planner's settings by default (docs/quality.md measures them against a beam four times
# as wide)
BEAM = 512
CELL = 0.125  # m
HEADINGS = 16
MAX_BEAM = 100_000
# the bonus of the outcome a decision asks about: larger than any distance return can be (at
# most the arena's diagonal), even discounted over a whole episode (0.99 ** 400 * 1e4 = 180)
DECISION_BONUS = 1e4
BEAM_PLAN = -1  # `Plans.played_by` of the beam's own plan (else the controller's code)
# a plan's action indices (at most 101 actions, -1 past the end): one byte a decision
ACTION_DTYPE = np.int8
# the bytes of one plan beside its actions: outcome, steps, the two returns (3 each), least
# d_EO, decisions and played_by
PLAN_BYTES = 8 * (2 + 3 + 3 + 1 + 1 + 1)

_COORDINATE_BITS = 12  # a cell index in x or y, offset by half the range, packed in the key
_HALF_RANGE = 1 << (_COORDINATE_BITS - 1)


@njit(cache=True, inline="always")
def _cell_key(state, cell: float, headings: int) -> int:
    """The evader's pose cell of `state` as one integer: x and y in cells of `cell` metres
    (clipped to +-2048 cells), the heading in `headings` bins."""
    ix = min(max(math.floor(state[0] / cell), -_HALF_RANGE), _HALF_RANGE - 1) + _HALF_RANGE
    iy = min(max(math.floor(state[1] / cell), -_HALF_RANGE), _HALF_RANGE - 1) + _HALF_RANGE
    heading = wrap_angle(state[2]) + math.pi  # (0, 2 pi]
    ih = min(int(heading / (2.0 * math.pi) * headings), headings - 1)
    return (ix << (2 * _COORDINATE_BITS)) | (iy << _COORDINATE_BITS) | ih


@njit(cache=True, nogil=True)
def _plan(start, weights, actions, interval, game, discount, beam, cell, headings, plan_out):
    """The best plan from `start` for `weights`: its decisions' action indices go into
    `plan_out[:decisions]`. Returns `(outcome, steps, discounted return (3,), return (3,),
    least d_EO, decisions)`; the return is the undiscounted sum of the rewards."""
    n_actions = actions.shape[0]
    depth_limit = (game.max_steps + interval - 1) // interval
    children = beam * n_actions
    states = np.empty((beam, 6))
    returns = np.empty((beam, 3))
    plain = np.empty((beam, 3))
    least = np.empty(beam)
    factors = np.empty(beam)
    parents = np.empty((depth_limit, beam), dtype=np.int64)
    choices = np.empty((depth_limit, beam), dtype=np.int64)
    child_states = np.empty((children, 6))
    child_returns = np.empty((children, 3))
    child_plain = np.empty((children, 3))
    child_least = np.empty(children)
    child_factors = np.empty(children)
    child_parents = np.empty(children, dtype=np.int64)
    child_actions = np.empty(children, dtype=np.int64)
    child_scores = np.empty(children)
    table_size = 1
    while table_size < 4 * beam:
        table_size *= 2
    table_keys = np.empty(table_size, dtype=np.int64)
    table_stamps = np.full(table_size, -1, dtype=np.int64)
    state = np.empty(6)
    next_state = np.empty(6)
    reward = np.empty(3)
    total = np.empty(3)
    total_plain = np.empty(3)

    states[0] = start
    returns[0] = 0.0
    plain[0] = 0.0
    least[0] = distances(start, game)[2]
    factors[0] = 1.0
    n = 1
    best_score = -np.inf
    best_outcome = RUNNING
    best_steps = 0
    best_return = np.zeros(3)
    best_plain = np.zeros(3)
    best_least = 0.0
    best_depth = -1
    best_slot = 0
    best_action = 0
    for depth in range(depth_limit):
        m = 0
        for i in range(n):
            for a in range(n_actions):
                state[:] = states[i]
                total[:] = returns[i]
                total_plain[:] = plain[i]
                nearest = least[i]
                factor = factors[i]
                steps = depth * interval
                outcome = RUNNING
                for _ in range(interval):
                    step_players(state, actions[a], steer_pursuer(state, game), game, next_state)
                    steps += 1
                    outcome = outcome_of(next_state, steps, game)
                    reward_of(state, next_state, outcome, game, reward)
                    for d in range(3):
                        total[d] += factor * reward[d]
                        total_plain[d] += reward[d]
                    factor *= discount
                    nearest = min(nearest, distances(next_state, game)[2])
                    state[:] = next_state
                    if outcome != RUNNING:
                        break
                score = weights[0] * total[0] + weights[1] * total[1] + weights[2] * total[2]
                if outcome != RUNNING:
                    if score > best_score:
                        best_score = score
                        best_outcome = outcome
                        best_steps = steps
                        best_return[:] = total
                        best_plain[:] = total_plain
                        best_least = nearest
                        best_depth = depth
                        best_slot = i
                        best_action = a
                    continue
                child_states[m] = state
                child_returns[m] = total
                child_plain[m] = total_plain
                child_least[m] = nearest
                child_factors[m] = factor
                child_parents[m] = i
                child_actions[m] = a
                child_scores[m] = score
                m += 1
        if m == 0:
            break
        # the best child of each pose cell, best first, until the beam is full
        order = np.argsort(-child_scores[:m], kind="mergesort")
        kept = 0
        for c in order:
            key = _cell_key(child_states[c], cell, headings)
            slot = (key * 0x9E3779B1) & (table_size - 1)
            seen = False
            while table_stamps[slot] == depth:
                if table_keys[slot] == key:
                    seen = True
                    break
                slot = (slot + 1) & (table_size - 1)
            if seen:
                continue
            table_stamps[slot] = depth
            table_keys[slot] = key
            states[kept] = child_states[c]
            returns[kept] = child_returns[c]
            plain[kept] = child_plain[c]
            least[kept] = child_least[c]
            factors[kept] = child_factors[c]
            parents[depth, kept] = child_parents[c]
            choices[depth, kept] = child_actions[c]
            kept += 1
            if kept == beam:
                break
        n = kept
    # the best complete plan, read back from its last decision
    decisions = best_depth + 1
    plan_out[best_depth] = best_action
    slot = best_slot
    for d in range(best_depth - 1, -1, -1):
        plan_out[d] = choices[d, slot]
        slot = parents[d, slot]
    return best_outcome, best_steps, best_return, best_plain, best_least, decisions


@njit(cache=True, nogil=True)
def _plan_batch(
    starts,
    weights,
    actions,
    interval,
    game,
    discount,
    beam,
    cell,
    headings,
    outcomes,
    steps,
    returns,
    discounted,
    least,
    plans,
    decisions,
):
    """`_plan` for every weight vector `w` and start `s`, into the `(W, S, ...)` outputs."""
    for w in range(weights.shape[0]):
        for s in range(starts.shape[0]):
            outcome, n, total_discounted, total, nearest, k = _plan(
                starts[s],
                weights[w],
                actions,
                interval,
                game,
                discount,
                beam,
                cell,
                headings,
                plans[w, s],
            )
            outcomes[w, s] = outcome
            steps[w, s] = n
            returns[w, s] = total
            discounted[w, s] = total_discounted
            least[w, s] = nearest
            decisions[w, s] = k


class Plans(NamedTuple):
    """The planner's best plans for `W` weight vectors from `S` starts; the first five
    fields are those of `mofql.rollouts.Episodes` (`episodes()`)."""

    outcomes: np.ndarray  # (W, S) outcome codes of mofql.game
    steps: np.ndarray  # (W, S) physics steps of each planned episode
    returns: np.ndarray  # (W, S, 3) sums of the vector rewards
    discounted_returns: np.ndarray  # (W, S, 3) sum_t discount^t r_t of each plan
    least_obstacle_distance: np.ndarray  # (W, S) least d_EO of each planned episode
    actions: np.ndarray  # (W, S, decisions) action index of each decision (-1 past the end)
    decisions: np.ndarray  # (W, S) decisions of each plan
    # (W, S) BEAM_PLAN, or the code in CONTROLLERS of the controller whose play scored higher
    # (its actions are then all -1 and its decisions 0: it steered every physics step)
    played_by: np.ndarray

    def scalarised(self, weights) -> np.ndarray:
        """`(W, S)` each plan's weighted discounted return, `w . G`."""
        w = np.asarray(weights, dtype=np.float64).reshape(-1, 1, 3)
        return (self.discounted_returns * w).sum(axis=2)

    def episodes(self) -> Episodes:
        """The planned episodes as `mofql.rollouts.Episodes`, one evader per weight vector."""
        return Episodes(*self[:5])


@dataclass(frozen=True)
class PlannerSettings:
    """The beam search's settings: `beam` nodes kept per decision, at most one per pose cell
    of `cell` metres and `headings` heading bins; with `controllers`, a controller's play of
    a start replaces the beam's plan where it scores higher."""

    beam: int = BEAM
    cell: float = CELL
    headings: int = HEADINGS
    controllers: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.beam, bool) or not isinstance(self.beam, numbers.Integral):
            raise ValueError(f"beam must be an integer, got {self.beam!r}")
        if not 1 <= self.beam <= MAX_BEAM:
            raise ValueError(f"beam must be in [1, {MAX_BEAM}], got {self.beam!r}")
        if isinstance(self.headings, bool) or not isinstance(self.headings, numbers.Integral):
            raise ValueError(f"headings must be an integer, got {self.headings!r}")
        if not 1 <= self.headings <= 4096:
            raise ValueError(f"headings must be in [1, 4096], got {self.headings!r}")
        if (
            isinstance(self.cell, bool)
            or not isinstance(self.cell, numbers.Real)
            or not (math.isfinite(self.cell) and self.cell > 0)
        ):
            raise ValueError(f"cell must be a positive number of metres, got {self.cell!r}")
        if not isinstance(self.controllers, bool):
            raise ValueError(f"controllers must be true or false, got {self.controllers!r}")


def _batch(values, name: str, width: int, what: str) -> np.ndarray:
    """`values` as a contiguous `(N, width)` array of finite floats, N >= 1 (one row may
    come alone), or a ValueError naming `name`."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 1:
        array = array.reshape(1, -1)
    if array.ndim != 2 or array.shape[1] != width or array.shape[0] == 0:
        raise ValueError(f"{name} must be {what}, got shape {np.shape(values)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite: found NaN or infinite values")
    return np.ascontiguousarray(array)


def _weights(weights) -> np.ndarray:
    array = _batch(weights, "weights", 3, "(W, 3) weight vectors (evade, target, obstacle)")
    if np.any(array < 0):
        raise ValueError("weights must be non-negative")
    return array


def _starts(starts) -> np.ndarray:
    what = "(S, 6) game states (evader x y heading, pursuer x y heading)"
    return _batch(starts, "starts", 6, what)


def plan(
    config: TrainConfig,
    starts,
    weights,
    discount: float,
    game: GameParams | None = None,
    settings: PlannerSettings | None = None,
    cache: bool = False,
) -> Plans:
    """The best plans the beam search finds from every start (`(S, 6)` game states) for
    every weight vector (`(W, 3)`, evade, target, obstacle), in `game` (default `config`'s)
    with `config`'s actions and decision interval, returns discounted by `discount` per
    physics step. With `cache`, plans made before for the same question are read from the
    plan cache (`plan_cache_dir`) and new ones written there."""
    settings = settings or PlannerSettings()
    starts = _starts(starts)
    weights = _weights(weights)
    if isinstance(discount, bool) or not isinstance(discount, numbers.Real):
        raise ValueError(f"discount must be a number in (0, 1], got {discount!r}")
    if not 0.0 < discount <= 1.0:
        raise ValueError(f"discount must be in (0, 1], got {discount!r}")
    game = config.game_params() if game is None else game
    interval = config.decision_interval
    key = ""
    if cache:
        key = _cache_key(config.actions, interval, game, starts, weights, discount, settings)
        cached = _read_cached(key)
        if cached is not None:
            return cached
    depth = (game.max_steps + interval - 1) // interval
    shape = (weights.shape[0], starts.shape[0])
    plans = Plans(
        outcomes=np.zeros(shape, dtype=np.int64),
        steps=np.zeros(shape, dtype=np.int64),
        returns=np.zeros((*shape, 3)),
        discounted_returns=np.zeros((*shape, 3)),
        least_obstacle_distance=np.zeros(shape),
        actions=np.full((*shape, depth), -1, dtype=ACTION_DTYPE),
        decisions=np.zeros(shape, dtype=np.int64),
        played_by=np.full(shape, BEAM_PLAN, dtype=np.int64),
    )
    _plan_batch(
        starts,
        weights,
        config.actions,
        interval,
        game,
        float(discount),
        settings.beam,
        float(settings.cell),
        settings.headings,
        plans.outcomes,
        plans.steps,
        plans.returns,
        plans.discounted_returns,
        plans.least_obstacle_distance,
        plans.actions,
        plans.decisions,
    )
    if settings.controllers:
        _take_better_plays(plans, config, starts, weights, discount, game)
    if cache:
        _write_cached(key, plans)
    return plans


def _take_better_plays(plans: Plans, config, starts, weights, discount: float, game) -> None:
    """Replace, in place, each plan by the play of a controller (`CONTROLLERS`) from its
    start where that play's weighted discounted return is higher."""
    scores = plans.scalarised(weights)
    for code in CONTROLLERS.values():
        played = play_batch(config, starts, discount, controller=code, game=game)
        played_scores = played.discounted_returns[0] @ weights.T  # (S, W)
        better = scores < played_scores.T
        if not better.any():
            continue
        _, columns = np.nonzero(better)
        plans.outcomes[better] = played.outcomes[0][columns]
        plans.steps[better] = played.steps[0][columns]
        plans.returns[better] = played.returns[0][columns]
        plans.discounted_returns[better] = played.discounted_returns[0][columns]
        plans.least_obstacle_distance[better] = played.least_obstacle_distance[0][columns]
        plans.actions[better] = -1
        plans.decisions[better] = 0
        plans.played_by[better] = code
        scores[better] = played_scores.T[better]


# --- the plan cache ----------------------------------------------------------------------
# Plans depend on nothing but their question (the game, the actions and interval, the starts,
# the weights, the discount, the settings) and the code: a stored evaluation asks the same
# question for every policy of one game, so it is answered once. Entries are .npz files named
# by the question's hash, which covers the package's source; past PLAN_CACHE_ENTRIES the
# oldest go. A damaged or unreadable entry is planned again.
PLAN_CACHE_ENTRIES = 500


def plan_cache_dir() -> Path | None:
    """`MOFQL_PLAN_CACHE` (empty: no cache), else `$XDG_CACHE_HOME/mofql/plans`, else
    `~/.cache/mofql/plans`."""
    configured = os.environ.get("MOFQL_PLAN_CACHE")
    if configured is not None:
        return Path(configured) if configured else None
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mofql" / "plans"


@functools.lru_cache(maxsize=1)
def _source_digest() -> bytes:
    package = Path(__file__).parent
    digest = hashlib.sha256()
    for source in sorted(package.rglob("*.py")):
        digest.update(source.relative_to(package).as_posix().encode() + source.read_bytes())
    return digest.digest()


def _cache_key(actions, interval, game, starts, weights, discount, settings) -> str:
    digest = hashlib.sha256(_source_digest())
    for array in (actions, starts, weights, game.terminal_bonus):
        digest.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        digest.update(repr(np.shape(array)).encode())
    fields = tuple(v for v in game if not isinstance(v, np.ndarray))
    digest.update(repr((fields, interval, float(discount), settings)).encode())
    return digest.hexdigest()


def _read_cached(key: str) -> Plans | None:
    folder = plan_cache_dir()
    if folder is None:
        return None
    try:
        with np.load(folder / f"{key}.npz", allow_pickle=False) as stored:
            return Plans(*(stored[name].copy() for name in Plans._fields))
    except (OSError, KeyError, ValueError):
        return None


def _write_cached(key: str, plans: Plans) -> None:
    folder = plan_cache_dir()
    if folder is None:
        return
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, suffix=".tmp", delete=False) as out:
            np.savez(out, **plans._asdict())
        os.replace(out.name, folder / f"{key}.npz")
        entries = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime)
        for old in entries[:-PLAN_CACHE_ENTRIES]:
            old.unlink(missing_ok=True)
    except OSError:
        return  # a read-only or full disk: the plans were made, only not kept


class Decisions(NamedTuple):
    """What the planner decides per start, with the plans that decided it."""

    winnable: np.ndarray  # (S,) bool: the target-only plan reaches the target
    evadable: np.ndarray  # (S,) bool: the evade-only plan is not captured
    target_plans: Plans  # (1, S): the target-only search, reaching the target rewarded
    evade_plans: Plans  # (1, S): the evade-only search, capture penalised


def decide(
    config: TrainConfig,
    starts,
    discount: float,
    game: GameParams | None = None,
    settings: PlannerSettings | None = None,
    cache: bool = False,
) -> Decisions:
    """Which starts are winnable and which evadable in `game` (default `config`'s, its own
    terminal bonuses replaced by the decision's), returns discounted by `discount` (so the
    bonus, discounted too, makes the target-only search reach the target as soon as it can;
    the plans' returns include the bonus)."""
    game = config.game_params() if game is None else game

    def asked(outcome: int, objective: int, bonus: float, weights) -> Plans:
        """The plans of `weights` with `bonus` on `objective` for `outcome` alone."""
        bonuses = np.zeros_like(game.terminal_bonus)
        bonuses[outcome, objective] = bonus
        changed = game._replace(terminal_bonus=bonuses)
        return plan(config, starts, weights, discount, changed, settings, cache)

    target_plans = asked(TARGET, 1, DECISION_BONUS, [0.0, 1.0, 0.0])
    evade_plans = asked(CAPTURED, 0, -DECISION_BONUS, [1.0, 0.0, 0.0])
    return Decisions(
        winnable=target_plans.outcomes[0] == TARGET,
        evadable=evade_plans.outcomes[0] != CAPTURED,
        target_plans=target_plans,
        evade_plans=evade_plans,
    )
