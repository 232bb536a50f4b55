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
- `flee`: turns directly away from the pursuer. It knows nothing of walls or the obstacle:
  driven into a wall it leaves the arena (outcome out_of_bounds, as on all of those 200
  starts), and the obstacle can stop it (collision).

All steer with the law the pure-pursuit pursuer uses (`mofql.game._pursuer_steering`): the
angle that would turn the heading onto the desired direction within one step, clipped to
the steering limit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mofql.config import TrainConfig
from mofql.game import GameParams, _clip, _wrap_angle

CONTROLLERS = {"straight": 0, "go_to_target": 1, "flee": 2}
STRAIGHT, GO_TO_TARGET, FLEE = 0, 1, 2

# beyond the obstacle radius, the clearance go_to_target keeps: about the evader's turning
# radius L / max_steering (0.48 m by default), so a path that swings wide on a turn still
# misses the disc
OBSTACLE_MARGIN = 0.5


@njit(cache=True)
def _steer_toward(direction: float, state, game: GameParams) -> float:
    error = _wrap_angle(direction - state[2])
    return _clip(error * game.wheelbase / (game.evader_speed * game.dt), game.max_steering)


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


@njit(cache=True)
def _controller_steering(controller: int, state, game: GameParams) -> float:
    """The steering angle of controller `controller` (a value of `CONTROLLERS`) in `state`."""
    if controller == GO_TO_TARGET:
        return _steer_toward(_target_direction(state, game), state, game)
    if controller == FLEE:
        away = math.atan2(state[1] - state[4], state[0] - state[3])
        return _steer_toward(away, state, game)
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
    return float(_controller_steering(CONTROLLERS[name], array, config.game_params()))
