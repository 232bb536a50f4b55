"""The pursuit-evasion game (docs/algorithm.md, "The game"), as compiled kernels.

A game state is six numbers `[evader x, y, heading, pursuer x, y, heading]`. Both players
follow the paper's kinematic model (docs/algorithm.md eq. 1) `x' = v cos b`, `y' = v sin b`,
`b' = v psi / L`, integrated by explicit Euler with step `dt`. The Gymnasium environment
(`mofql.env`), training and rollouts all step the game through `step_players`.

The arena's edge (`GameParams.arena_edge`) is one of `ARENA_EDGES`: `end` (leaving the arena
ends the episode, outcome out_of_bounds) or `wall` (the evader's position is clamped to the
arena after each step, its heading unchanged, so it slides along the wall until it turns
away; out_of_bounds never happens). The pursuer is never clamped: pure pursuit always heads
for the evader, so it stays within reach of the arena; lead and proportional navigation
aim where the evader is going and may overshoot a wall by a few metres before turning back.

The pursuer's strategy (`GameParams.pursuer`) is one of `PURSUERS`, each decided from the
present state alone (`steer_pursuer`, docs/algorithm.md "The game"):
- `pure_pursuit`: turns its heading onto the line of sight to the evader within one step;
- `straight`: never steers;
- `lead` (predictive pursuit): aims, with the same law, at the point where it would
  intercept an evader that keeps its present velocity: `r + v_E t`, `r` the evader's
  position relative to the pursuer, `v_E` its velocity, `t` the smallest positive root of
  `|r + v_E t| = v_P t` (without one, `t = d_EP / v_P`);
- `proportional_navigation`: turns at `NAVIGATION_CONSTANT` times the rate of rotation of
  the line of sight, `lambda' = (r_x v_y - r_y v_x) / |r|^2` with `v = v_E - v_P` the
  relative velocity, that is steers `psi_P = N lambda' L / v_P`; it turns so that the line
  of sight stops rotating, which puts it on a collision course.
Every steering is clipped to the steering limit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mofql.fuzzy import INPUTS_BEARINGS_OBSTACLE, INPUTS_PAPER

# outcomes; RUNNING means the episode goes on
RUNNING, TARGET, CAPTURED, COLLISION, OUT_OF_BOUNDS, TIMEOUT = range(6)
OUTCOMES = ("running", "target", "captured", "collision", "out_of_bounds", "timeout")
TERMINAL_OUTCOMES = OUTCOMES[TARGET:TIMEOUT]

# pursuer strategies
PURE_PURSUIT = 0
STRAIGHT = 1
LEAD = 2
PROPORTIONAL_NAVIGATION = 3
PURSUERS = {
    "pure_pursuit": PURE_PURSUIT,
    "straight": STRAIGHT,
    "lead": LEAD,
    "proportional_navigation": PROPORTIONAL_NAVIGATION,
}
# N of proportional navigation: the pursuer's turn rate per unit of line-of-sight rate (3,
# the usual choice of guidance: larger corrects sooner, smaller saturates the steering less)
NAVIGATION_CONSTANT = 3.0

# what the arena's edge does to the evader
EDGE_END = 0
EDGE_WALL = 1
ARENA_EDGES = {"end": EDGE_END, "wall": EDGE_WALL}


class GameParams(NamedTuple):
    """Every constant of the scenario, in the form the kernels read."""

    arena_width: float
    arena_height: float
    dt: float
    wheelbase: float
    evader_speed: float
    pursuer_speed: float
    max_steering: float
    target_x: float
    target_y: float
    target_radius: float
    obstacle_x: float
    obstacle_y: float
    obstacle_radius: float
    capture_radius: float
    max_steps: int
    pursuer: int
    arena_edge: int  # EDGE_END or EDGE_WALL
    terminal_bonus: np.ndarray  # (len(OUTCOMES), 3): bonus added to the reward on each outcome


@njit(cache=True)
def wrap_angle(angle: float) -> float:
    """`angle` wrapped to (-pi, pi]."""
    return angle - 2.0 * math.pi * math.ceil((angle - math.pi) / (2.0 * math.pi))


@njit(cache=True)
def distances(state, p: GameParams):
    """`(d_ET, d_EP, d_EO)`: evader to target centre, to pursuer, to obstacle boundary."""
    d_et = math.hypot(state[0] - p.target_x, state[1] - p.target_y)
    d_ep = math.hypot(state[0] - state[3], state[1] - state[4])
    d_eo = math.hypot(state[0] - p.obstacle_x, state[1] - p.obstacle_y) - p.obstacle_radius
    return d_et, d_ep, d_eo


@njit(cache=True)
def _bearing(state, x: float, y: float) -> float:
    """The bearing of the point `(x, y)` seen from the evader, relative to its heading,
    wrapped to (-pi, pi]: 0 straight ahead, positive to the left (counter-clockwise), pi
    behind."""
    return wrap_angle(math.atan2(y - state[1], x - state[0]) - state[2])


@njit(cache=True)
def observe(state, p: GameParams, inputs: int, out) -> None:
    """The fuzzy inputs of `state` for the input set `inputs` (a code of
    `mofql.fuzzy.INPUT_SETS`), into `out` (one value per input):
    - paper: `[d_ET, d_EP, d_EO, b_E]`, the heading wrapped to (-pi, pi];
    - bearings: `[d_ET, d_EP, d_EO, beta_T, beta_P]`, the bearings of the target centre and
      of the pursuer relative to the heading (`_bearing`);
    - bearings_obstacle: those and `beta_O`, the bearing of the obstacle centre."""
    d_et, d_ep, d_eo = distances(state, p)
    out[0] = d_et
    out[1] = d_ep
    out[2] = d_eo
    if inputs == INPUTS_PAPER:
        out[3] = wrap_angle(state[2])
        return
    out[3] = _bearing(state, p.target_x, p.target_y)
    out[4] = _bearing(state, state[3], state[4])
    if inputs == INPUTS_BEARINGS_OBSTACLE:
        out[5] = _bearing(state, p.obstacle_x, p.obstacle_y)


@njit(cache=True)
def clip(value: float, bound: float) -> float:
    return min(max(value, -bound), bound)


@njit(cache=True)
def _intercept_time(rx: float, ry: float, vx: float, vy: float, speed: float) -> float:
    """The time-to-go `t` of a pursuer of speed `speed` at the origin to an evader at
    `(rx, ry)` moving at `(vx, vy)`: the smallest positive root of `|r + v t| = speed t`,
    that is of `(|v|^2 - speed^2) t^2 + 2 (r.v) t + |r|^2 = 0`; without a positive root
    (a slower pursuer that cannot intercept), `|r| / speed`."""
    a = vx * vx + vy * vy - speed * speed
    half_b = rx * vx + ry * vy
    c = rx * rx + ry * ry
    best = math.inf
    discriminant = half_b * half_b - a * c
    if discriminant >= 0.0:
        # the roots as q / a and c / q, which loses no precision when a is near 0
        q = -(half_b + math.copysign(math.sqrt(discriminant), half_b))
        if a != 0.0 and q / a > 0.0:
            best = q / a
        if q != 0.0 and 0.0 < c / q < best:
            best = c / q
    if best == math.inf:
        return math.sqrt(c) / speed
    return best


@njit(cache=True)
def _steering_toward(state, x: float, y: float, p: GameParams) -> float:
    """The steering that turns the pursuer's heading onto the direction of `(x, y)` (a
    vector from the pursuer) within one step, clipped to the steering limit."""
    error = wrap_angle(math.atan2(y, x) - state[5])
    return clip(error * p.wheelbase / (p.pursuer_speed * p.dt), p.max_steering)


@njit(cache=True)
def steer_pursuer(state, p: GameParams) -> float:
    """The steering of the pursuer's strategy `p.pursuer` in `state` (the module's
    docstring): pure pursuit and lead turn onto the line of sight or onto the intercept
    point within one step, proportional navigation turns at N times the line of sight's
    rate; every steering clipped to the steering limit."""
    if p.pursuer == STRAIGHT:
        return 0.0
    rx = state[0] - state[3]
    ry = state[1] - state[4]
    if p.pursuer == PURE_PURSUIT:
        return _steering_toward(state, rx, ry, p)
    evader_vx = p.evader_speed * math.cos(state[2])
    evader_vy = p.evader_speed * math.sin(state[2])
    if p.pursuer == LEAD:
        t = _intercept_time(rx, ry, evader_vx, evader_vy, p.pursuer_speed)
        return _steering_toward(state, rx + evader_vx * t, ry + evader_vy * t, p)
    # proportional navigation
    distance_squared = rx * rx + ry * ry
    if distance_squared == 0.0:
        return 0.0  # no line of sight
    vx = evader_vx - p.pursuer_speed * math.cos(state[5])
    vy = evader_vy - p.pursuer_speed * math.sin(state[5])
    line_of_sight_rate = (rx * vy - ry * vx) / distance_squared
    turn_rate = NAVIGATION_CONSTANT * line_of_sight_rate
    return clip(turn_rate * p.wheelbase / p.pursuer_speed, p.max_steering)


@njit(cache=True)
def step_players(
    state, evader_steering: float, pursuer_steering: float, p: GameParams, out
) -> None:
    """One Euler step of both players from `state` into `out`; both steering angles are
    clipped to the limit (the pursuer's strategy decides from the same `state`). With a
    walled arena the evader's new position is clamped to it (its heading is not touched)."""
    psi_e = clip(evader_steering, p.max_steering)
    psi_p = clip(pursuer_steering, p.max_steering)
    out[0] = state[0] + p.dt * p.evader_speed * math.cos(state[2])
    out[1] = state[1] + p.dt * p.evader_speed * math.sin(state[2])
    if p.arena_edge == EDGE_WALL:
        out[0] = min(max(out[0], 0.0), p.arena_width)
        out[1] = min(max(out[1], 0.0), p.arena_height)
    out[2] = state[2] + p.dt * p.evader_speed * psi_e / p.wheelbase
    out[3] = state[3] + p.dt * p.pursuer_speed * math.cos(state[5])
    out[4] = state[4] + p.dt * p.pursuer_speed * math.sin(state[5])
    out[5] = state[5] + p.dt * p.pursuer_speed * psi_p / p.wheelbase


@njit(cache=True)
def outcome_of(state, steps: int, p: GameParams) -> int:
    """The outcome after `steps` steps; when several hold at once the first of
    captured, collision, target, out_of_bounds, timeout wins. A walled arena never ends
    out_of_bounds."""
    d_et, d_ep, d_eo = distances(state, p)
    if d_ep <= p.capture_radius:
        return CAPTURED
    if d_eo <= 0.0:
        return COLLISION
    if d_et <= p.target_radius:
        return TARGET
    if p.arena_edge == EDGE_END and (
        state[0] < 0.0 or state[0] > p.arena_width or state[1] < 0.0 or state[1] > p.arena_height
    ):
        return OUT_OF_BOUNDS
    if steps >= p.max_steps:
        return TIMEOUT
    return RUNNING


@njit(cache=True)
def reward_of(before, after, outcome: int, p: GameParams, out) -> None:
    """The vector reward (docs/algorithm.md eq. 2) plus the outcome's terminal bonus."""
    et0, ep0, eo0 = distances(before, p)
    et1, ep1, eo1 = distances(after, p)
    out[0] = ep1 - ep0 + p.terminal_bonus[outcome, 0]
    out[1] = et0 - et1 + p.terminal_bonus[outcome, 1]
    out[2] = eo1 - eo0 + p.terminal_bonus[outcome, 2]


def max_step_reward(p: GameParams) -> np.ndarray:
    """The largest magnitude of each per-step reward (before terminal bonuses): the
    distance to the pursuer changes by at most `(v_E + v_P) dt`, the others by `v_E dt`."""
    return np.array(
        [(p.evader_speed + p.pursuer_speed) * p.dt, p.evader_speed * p.dt, p.evader_speed * p.dt]
    )


def heading_toward(from_x: float, from_y: float, to_x: float, to_y: float) -> float:
    """The heading that points from one position to another."""
    return math.atan2(to_y - from_y, to_x - from_x)


def game_state(
    evader: tuple[float, float, float],
    pursuer: tuple[float, float] | tuple[float, float, float],
) -> np.ndarray:
    """A game state from `(x, y, heading)` of the evader and `(x, y[, heading])` of the
    pursuer; without a heading the pursuer faces the evader."""
    ex, ey, eh = (float(v) for v in evader)
    if len(pursuer) == 2:
        px, py = (float(v) for v in pursuer)
        ph = heading_toward(px, py, ex, ey)
    else:
        px, py, ph = (float(v) for v in pursuer)
    state = np.array([ex, ey, eh, px, py, ph])
    if not np.all(np.isfinite(state)):
        raise ValueError("a game state must be finite: found NaN or infinite values")
    return state


def random_start(
    rng: np.random.Generator,
    p: GameParams,
    evader_x: float,
    evader_y_range: tuple[float, float],
    min_distance: float,
) -> np.ndarray:
    """A start (docs/algorithm.md, "The game": starts): the evader at `x = evader_x`, `y` uniform in
    `evader_y_range`, heading 0; the pursuer uniform in the left half of the arena at least
    `min_distance` from the evader, heading toward it."""
    ey = rng.uniform(*evader_y_range)
    for _ in range(10_000):
        px = rng.uniform(0.0, p.arena_width / 2)
        py = rng.uniform(0.0, p.arena_height)
        if math.hypot(px - evader_x, py - ey) >= min_distance:
            return np.array([evader_x, ey, 0.0, px, py, heading_toward(px, py, evader_x, ey)])
    raise ValueError(
        f"no pursuer start in the left half of the arena is {min_distance} m from the evader"
    )
