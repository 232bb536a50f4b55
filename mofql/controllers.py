"""Hand-written evader controllers: the baselines a user could run instead of a learned policy.

Each controller maps the whole game state `[evader x, y, heading, pursuer x, y, heading]` to
a steering angle. That is more than the learned policy sees: its fuzzy inputs are only the
distances d_ET, d_EP, d_EO and the heading, with no positions and no bearings, so a
controller here can aim where the learned policy can only infer. A comparison with them
measures the policy against full-state knowledge, not against an equal.

- `straight`: always steers 0, so the evader keeps its start heading.
- `go_to_target`: turns toward the target centre; when the straight path to it would pass
  within `obstacle radius + OBSTACLE_MARGIN` of the obstacle centre, it aims instead at the
  tangent point of that inflated circle on the side the path already passes. It ignores the
  pursuer, so the faster pursuer catches it on many starts (on 200 standard starts, seed
  4242: 58.5% target, 41.5% captured, no collision, never out of the arena).
- `evade_to_target`: go_to_target that looks ahead. At every step it tries `HEADINGS`
  directions evenly spaced from go_to_target's: each is held for `LOOKAHEAD` s and then
  go_to_target steers for `CONTINUATION` s more, in a copy of the game played by its own
  model (the pursuer's strategy and speed included, so it knows what the pursuer will do).
  A lookahead that reaches the target scores above every other (sooner better); one that
  is captured, collides or leaves the arena below every other (later better); the rest
  score `W_PROGRESS` per metre gained on the obstacle-avoiding path to the target, plus
  `W_PURSUER` per metre of the pursuer's distance and `W_OBSTACLE` per metre of the
  obstacle's clearance at the end, each capped (`PURSUER_CAP`, `OBSTACLE_CAP`). It steers
  toward the best direction (ties to go_to_target's own). The gains were tuned by
  `experiments/tune_controller.py` on 200 selection starts of each scenario of
  `mofql.scenarios` (76 settings): mean target rate over the seven 0.731 against
  go_to_target's 0.456. A call simulates 2,160 physics steps, about 14 ms an episode.
- `flee`: turns directly away from the pursuer. It knows nothing of walls or the obstacle:
  driven into a wall it leaves the arena (outcome out_of_bounds, as on all of those 200
  starts), and the obstacle can stop it (collision).

All steer with the law the pure-pursuit pursuer uses (`mofql.game.steer_pursuer`): the
angle that would turn the heading onto the desired direction within one step, clipped to
the steering limit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mofql.config import TrainConfig
from mofql.game import (
    RUNNING,
    TARGET,
    GameParams,
    clip,
    distances,
    outcome_of,
    steer_pursuer,
    step_players,
    wrap_angle,
)

CONTROLLERS = {"straight": 0, "go_to_target": 1, "flee": 2, "evade_to_target": 3}
STRAIGHT, GO_TO_TARGET, FLEE, EVADE_TO_TARGET = 0, 1, 2, 3

# beyond the obstacle radius, the clearance go_to_target keeps: about the evader's turning
# radius L / max_steering (0.48 m by default), so a path that swings wide on a turn still
# misses the disc
OBSTACLE_MARGIN = 0.5


@njit(cache=True)
def steer_toward(direction: float, state, game: GameParams) -> float:
    error = wrap_angle(direction - state[2])
    return clip(error * game.wheelbase / (game.evader_speed * game.dt), game.max_steering)


@njit(cache=True)
def _target_direction(state, game: GameParams) -> float:
    """The heading toward the target centre, or around the inflated obstacle when the
    straight path to the target crosses it."""
    tx, ty = game.target_x - state[0], game.target_y - state[1]
    ox, oy = game.obstacle_x - state[0], game.obstacle_y - state[1]
    to_target = math.hypot(tx, ty)
    if to_target == 0.0:
        return state[2]
    along = (ox * tx + oy * ty) / to_target  # the obstacle centre's position along the path
    across = (tx * oy - ty * ox) / to_target  # and beside it, positive to the left
    clearance = game.obstacle_radius + OBSTACLE_MARGIN
    if along <= 0.0 or along >= to_target or abs(across) >= clearance:
        return math.atan2(ty, tx)
    # pass on the side away from the obstacle centre (the right when dead ahead)
    side = -1.0 if across >= 0.0 else 1.0
    to_obstacle = math.hypot(ox, oy)
    bearing = math.atan2(oy, ox)
    if to_obstacle <= clearance:  # inside the inflated circle: move along its boundary
        return bearing + side * math.pi / 2
    return bearing + side * math.asin(clearance / to_obstacle)


# evade_to_target's gains (the module's docstring), tuned on the selection stream by
# experiments/tune_controller.py (docs/quality.md has the run)
HEADINGS = 24  # K candidate directions, evenly spaced from go_to_target's
LOOKAHEAD = 1.0  # s a candidate direction is held in the lookahead
CONTINUATION = 8.0  # s of go_to_target after it, to the end of the lookahead
W_PROGRESS = 2.0  # per metre of the path length to the target gained
W_PURSUER = 2.0  # per metre of the pursuer's distance at the end, up to PURSUER_CAP
PURSUER_CAP = 3.0  # m
W_OBSTACLE = 1.0  # per metre of the obstacle's clearance at the end, up to OBSTACLE_CAP
OBSTACLE_CAP = 2.0  # m
# the score of a lookahead that ends the game: reaching the target beats every running one
# (sooner better), capture, collision or leaving the arena is below all (later better)
DECISIVE = 1.0e6


@njit(cache=True)
def _path_length(x: float, y: float, game: GameParams) -> float:
    """The length of the shortest path from `(x, y)` to the target centre that keeps out of
    the obstacle inflated by `OBSTACLE_MARGIN`: the straight line when it misses the
    inflated disc, else the tangents to it and the arc between them (from a point inside
    the inflated disc, the arc from the nearest boundary point)."""
    tx, ty = game.target_x - x, game.target_y - y
    to_target = math.hypot(tx, ty)
    if to_target == 0.0:
        return 0.0
    radius = game.obstacle_radius + OBSTACLE_MARGIN
    px, py = x - game.obstacle_x, y - game.obstacle_y  # from the obstacle centre
    qx, qy = game.target_x - game.obstacle_x, game.target_y - game.obstacle_y
    along = -(px * tx + py * ty) / to_target  # the obstacle centre along the line
    across = abs(tx * py - ty * px) / to_target
    if along <= 0.0 or along >= to_target or across >= radius:
        return to_target
    a = math.hypot(px, py)
    b = math.hypot(qx, qy)
    if a == 0.0 or b <= radius:
        return to_target
    between = math.acos(clip((px * qx + py * qy) / (a * b), 1.0))
    a = max(a, radius)
    arc = between - math.acos(radius / a) - math.acos(radius / b)
    return (
        math.sqrt(a * a - radius * radius)
        + math.sqrt(b * b - radius * radius)
        + radius * max(arc, 0.0)
        + max(radius - math.hypot(px, py), 0.0)
    )


@njit(cache=True)
def _lookahead_score(state, direction: float, game: GameParams, gains, a, b) -> float:
    """The score of holding `direction`, then going to the target, for the lookahead of
    `gains` (`_evade_gains`), from a copy of `state` in the game model (the module's
    docstring); `a` and `b` are scratch states."""
    hold = max(1, round(gains[1] / game.dt))
    follow = max(0, round(gains[2] / game.dt))
    a[:] = state
    start = _path_length(a[0], a[1], game)
    for k in range(1, hold + follow + 1):
        if k <= hold:
            steering = steer_toward(direction, a, game)
        else:
            steering = steer_toward(_target_direction(a, game), a, game)
        step_players(a, steering, steer_pursuer(a, game), game, b)
        a[:] = b
        outcome = outcome_of(a, 0, game)  # 0 steps: the time limit is the episode's, not ours
        if outcome == TARGET:
            return DECISIVE - k
        if outcome != RUNNING:
            return -DECISIVE + k
    _, d_ep, d_eo = distances(a, game)
    return (
        gains[3] * (start - _path_length(a[0], a[1], game))
        + gains[4] * min(d_ep, gains[5])
        + gains[6] * min(d_eo, gains[7])
    )


@njit(cache=True)
def evade_direction(state, game: GameParams, gains) -> float:
    """The best of `gains[0]` directions evenly spaced from go_to_target's, by
    `_lookahead_score` (ties to the first, go_to_target's own)."""
    a = np.empty(6)
    b = np.empty(6)
    anchor = _target_direction(state, game)
    best_direction = anchor
    best = -math.inf
    for i in range(gains[0]):
        direction = anchor + 2.0 * math.pi * i / gains[0]
        score = _lookahead_score(state, direction, game, gains, a, b)
        if score > best:
            best = score
            best_direction = direction
    return best_direction


@njit(cache=True)
def _evade_gains():
    """The module's gains as the tuple `evade_direction` reads: `(HEADINGS, LOOKAHEAD,
    CONTINUATION, W_PROGRESS, W_PURSUER, PURSUER_CAP, W_OBSTACLE, OBSTACLE_CAP)`."""
    return (
        HEADINGS,
        LOOKAHEAD,
        CONTINUATION,
        W_PROGRESS,
        W_PURSUER,
        PURSUER_CAP,
        W_OBSTACLE,
        OBSTACLE_CAP,
    )


@njit(cache=True)
def steer_controller(controller: int, state, game: GameParams) -> float:
    """The steering angle of controller `controller` (a value of `CONTROLLERS`) in `state`."""
    if controller == GO_TO_TARGET:
        return steer_toward(_target_direction(state, game), state, game)
    if controller == EVADE_TO_TARGET:
        return steer_toward(evade_direction(state, game, _evade_gains()), state, game)
    if controller == FLEE:
        away = math.atan2(state[1] - state[4], state[0] - state[3])
        return steer_toward(away, state, game)
    return 0.0


def controller_steering(name: str, state, config: TrainConfig) -> float:
    """The steering angle controller `name` (a key of `CONTROLLERS`) chooses in `state`, a
    game state of 6 finite numbers, under the scenario of `config`."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    array = np.asarray(state, dtype=np.float64)
    if array.shape != (6,) or not np.all(np.isfinite(array)):
        raise ValueError(
            "state must be 6 finite numbers (evader x y heading, pursuer x y heading), "
            f"got {state!r}"
        )
    return float(steer_controller(CONTROLLERS[name], array, config.game_params()))
