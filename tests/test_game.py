"""The game (mofql/game.py; docs/algorithm.md, "The game"): the kinematics (eq. 1), the
rewards (eq. 2), the outcomes, the bearings of the inputs (eq. 3) and game states, played
through the Gymnasium environment, which steps the game's kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mofql.config import TrainConfig
from mofql.env import PursuitEvasionEnv
from mofql.game import (
    OUTCOMES,
    PURSUERS,
    game_state,
    outcome_of,
    steer_pursuer,
    step_players,
    wrap_angle,
)
from tests.configs import paper_game


def run_to_end(env, steering=0.0):
    total = np.zeros(3)
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([steering]))
        total += reward
        if terminated or truncated:
            return total, info, terminated, truncated


def test_straight_line_motion():
    env = PursuitEvasionEnv(paper_game(), pursuer="straight")  # one env step: one dt
    env.reset(options={"state": [1.0, 8.0, 0.0, 1.0, 1.0, 0.0]})
    for _ in range(10):
        env.step(0.0)
    ex, ey, eh, px, py, ph = env.state
    assert ex == pytest.approx(2.0) and ey == pytest.approx(8.0) and eh == 0.0
    assert px == pytest.approx(1.0 + 1.1) and py == pytest.approx(1.0) and ph == 0.0


def test_turning_rate_is_v_psi_over_l_and_steering_is_clipped():
    env = PursuitEvasionEnv(paper_game(), pursuer="straight")  # one env step: one dt
    env.reset(options={"state": [3.0, 8.0, 0.0, 1.0, 1.0, 0.0]})
    env.step(0.2)
    assert env.state[2] == pytest.approx(0.1 * 1.0 * 0.2 / 0.5)
    env.step(5.0)  # beyond the limit: turns at pi/3
    assert env.state[2] == pytest.approx(0.04 + 0.1 * (math.pi / 3) / 0.5)
    # each step moves the evader v dt along its previous heading
    before = env.state.copy()
    env.step(0.0)
    assert math.hypot(*(env.state[:2] - before[:2])) == pytest.approx(0.1)


def test_pure_pursuit_turns_toward_the_evader():
    env = PursuitEvasionEnv()
    env.reset(options={"state": [5.0, 9.0, 0.0, 2.0, 2.0, 0.0]})
    env.step(0.0)
    assert env.state[5] > 0.0  # the evader is up and to the right: the pursuer turns left


@pytest.mark.parametrize("seed", range(5))
def test_rewards_telescope_to_the_change_of_each_distance(seed):
    env = PursuitEvasionEnv()
    _, first = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    total = np.zeros(3)
    while True:
        _, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1))
        total += reward
        if terminated or truncated:
            break
    assert total[0] == pytest.approx(info["d_EP"] - first["d_EP"])
    assert total[1] == pytest.approx(first["d_ET"] - info["d_ET"])
    assert total[2] == pytest.approx(info["d_EO"] - first["d_EO"])


@pytest.mark.parametrize(
    ("state", "steering", "config", "outcome", "truncated"),
    [
        ([7.0, 5.0, 0.0, 0.5, 0.5, 0.0], 0.0, {}, "target", False),
        ([2.0, 8.0, 0.0, 1.0, 8.0, 0.0], 0.0, {}, "captured", False),
        ([2.5, 5.0, 0.0, 0.0, 9.5, -1.5], 0.0, {}, "collision", False),
        ([1.0, 9.0, math.pi / 2, 4.0, 2.0, 0.0], 0.0, {}, "out_of_bounds", False),
        ([1.0, 8.0, 0.0, 4.0, 0.5, 0.0], 0.0, {"max_steps": 5}, "timeout", True),
    ],
)
def test_every_outcome_is_reachable(state, steering, config, outcome, truncated):
    # the paper's game: leaving the arena ends the episode
    env = PursuitEvasionEnv(paper_game(**config), pursuer="straight")
    env.reset(options={"state": state})
    _, info, terminated, was_truncated = run_to_end(env, steering)
    assert info["outcome"] == outcome
    assert was_truncated == truncated and terminated == (not truncated)


def test_terminal_bonus_is_added_on_its_outcome():
    config = TrainConfig(bonus_target=(0.0, 5.0, 0.0))
    env = PursuitEvasionEnv(config, pursuer="straight")
    env.reset(options={"state": [7.0, 5.0, 0.0, 0.5, 0.5, 0.0]})
    total, info, *_ = run_to_end(env)
    assert info["outcome"] == "target"
    assert total[1] == pytest.approx((3.0 - info["d_ET"]) + 5.0)  # d_ET starts at 3 m


# the target is at (10, 5), the obstacle at (5, 5); evader (x, y, heading), pursuer (x, y, h)
BEARINGS = TrainConfig(inputs="bearings_obstacle")


@pytest.mark.parametrize(
    "state, beta_t, beta_p, beta_o",
    [
        # heading along x: the target and the obstacle straight ahead, the pursuer left
        ((1.0, 5.0, 0.0, 1.0, 8.0, 0.0), 0.0, math.pi / 2, 0.0),
        # heading down (-y): the target to the left; the pursuer, above, behind
        ((1.0, 5.0, -math.pi / 2, 1.0, 8.0, 0.0), math.pi / 2, math.pi, math.pi / 2),
        # heading back (-x): the target behind, +pi not -pi; the pursuer below to the left
        ((1.0, 5.0, math.pi, 0.0, 4.0, 0.0), math.pi, math.pi / 4, math.pi),
        # heading up, turned twice around: the target to the right, at 45 degrees
        ((5.0, 0.0, math.pi / 2 + 4 * math.pi, 5.0, 3.0, 0.0), -math.pi / 4, 0.0, 0.0),
        # above the obstacle, heading along x: it is to the right; the target ahead right
        ((5.0, 8.0, 0.0, 2.0, 8.0, 0.0), -math.atan2(3.0, 5.0), math.pi, -math.pi / 2),
    ],
)
def test_bearings_are_relative_to_the_heading_and_positive_to_the_left(
    state, beta_t, beta_p, beta_o
):
    obs, info = PursuitEvasionEnv(BEARINGS).reset(options={"state": list(state)})
    assert obs.shape == (6,)
    np.testing.assert_allclose(obs[:3], [info["d_ET"], info["d_EP"], info["d_EO"]])
    np.testing.assert_allclose(obs[3:], [beta_t, beta_p, beta_o], rtol=0, atol=1e-12)
    assert np.all((obs[3:] > -math.pi) & (obs[3:] <= math.pi))
    # "bearings" is the same without the obstacle's
    same, _ = PursuitEvasionEnv(BEARINGS.replace(inputs="bearings")).reset(
        options={"state": list(state)}
    )
    np.testing.assert_array_equal(same, obs[:5])


def test_a_game_state_from_evader_and_pursuer_faces_the_pursuer_toward_the_evader():
    state = game_state((1.0, 5.0, 0.0), (4.0, 1.0))
    np.testing.assert_array_equal(state[:5], [1.0, 5.0, 0.0, 4.0, 1.0])
    assert state[5] == pytest.approx(math.atan2(4.0, -3.0))
    assert game_state((1.0, 5.0, 0.0), (4.0, 1.0, 0.5))[5] == 0.5  # a heading given is kept
    with pytest.raises(ValueError, match="finite"):
        game_state((1.0, float("nan"), 0.0), (2.0, 2.0))


# --- the pursuer's strategies, decided by the compiled kernel from hand-built states ---


def steering(pursuer, state, **config):
    return steer_pursuer(
        np.array(state, dtype=float), TrainConfig(pursuer=pursuer, **config).game_params()
    )


# a strip 30 m long, the target at its far end: an evader driving along +x from the left
# meets no wall, target or obstacle before any of these chases ends
STRIP = {
    "arena_width": 30.0,
    "target_x": 30.0,
    "obstacle_x": 20.0,
    "obstacle_y": 9.0,
    "obstacle_radius": 0.5,
}
# the evader at (2, 1) driving along +x; the pursuer at (4, 6) facing it
CROSSING = [2.0, 1.0, 0.0, 4.0, 6.0, math.atan2(-5.0, -2.0)]


def chase(pursuer, state, **config):
    """`(outcome, steps)` of an evader that never steers against `pursuer`."""
    game = TrainConfig(pursuer=pursuer, **config).game_params()
    state, after = np.array(state, dtype=float), np.empty(6)
    for steps in range(1, game.max_steps + 1):
        step_players(state, 0.0, steer_pursuer(state, game), game, after)
        state, after = after, state
        outcome = outcome_of(state, steps, game)
        if outcome:
            return OUTCOMES[outcome], steps
    raise AssertionError("the episode did not end")


def test_the_codes_of_the_first_two_pursuers_stay():
    assert PURSUERS["pure_pursuit"] == 0 and PURSUERS["straight"] == 1
    assert TrainConfig(pursuer="lead").pursuer == "lead"
    assert TrainConfig(pursuer="proportional_navigation").game_params().pursuer == 3


@pytest.mark.parametrize("up", [1.0, -1.0])
def test_lead_aims_ahead_of_an_evader_crossing_the_line_of_sight(up):
    # the evader 4 m ahead on the line of sight, crossing it (up: +y, or -y); the pursuer
    # faces it, so pure pursuit holds its heading while lead turns toward the evader's motion
    state = [5.0, 5.0, up * math.pi / 2, 1.0, 5.0, 0.0]
    assert steering("pure_pursuit", state) == 0.0
    assert np.sign(steering("lead", state)) == up
    env = PursuitEvasionEnv(paper_game(), pursuer="lead")
    env.reset(options={"state": state})
    env.step(0.0)
    ex, ey, _, px, py, ph = env.state
    line_of_sight = math.atan2(ey - py, ex - px)
    assert up * wrap_angle(ph - line_of_sight) > 0.0  # turned past it, on the evader's side


def test_lead_aims_at_the_intercept_point_when_within_one_step_of_it():
    # a slow evader, a small turn: the heading lands on the intercept point's direction;
    # the intercept is where both meet: |r + v_E t| = v_P t
    config = {"evader_speed": 0.5}
    state = [5.0, 5.0, math.pi / 2, 1.0, 5.0, 0.0]
    t = 4.0 / math.sqrt(1.1**2 - 0.5**2)
    aim = math.atan2(0.5 * t, 4.0)
    psi = steering("lead", [*state[:5], aim - 0.01], **config)
    assert psi == pytest.approx(0.01 * 0.5 / (1.1 * 0.1))


def test_lead_captures_a_straight_moving_evader_sooner_than_pure_pursuit():
    pure = chase("pure_pursuit", CROSSING, **STRIP)
    lead = chase("lead", CROSSING, **STRIP)
    assert pure[0] == lead[0] == "captured"
    assert lead[1] < pure[1]


def test_lead_without_an_intercept_aims_at_the_evader_moved_by_the_time_to_go():
    # a slower pursuer behind an evader driving away can never meet it: t = d_EP / v_P
    config = {"pursuer_speed": 0.5}
    state = [5.0, 5.0, 0.0, 1.0, 1.0, 0.0]
    t = math.hypot(4.0, 4.0) / 0.5
    aim = math.atan2(4.0, 4.0 + t)
    assert steering("lead", [*state[:5], aim], **config) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("evader_heading", [math.pi, 0.0])
def test_proportional_navigation_holds_course_when_the_line_of_sight_does_not_rotate(
    evader_heading,
):
    # head-on, and a tail chase along the line of sight: the line of sight keeps its angle
    state = [5.0, 5.0, evader_heading, 1.0, 5.0, 0.0]
    assert steering("proportional_navigation", state) == pytest.approx(0.0, abs=1e-12)


def test_proportional_navigation_holds_the_lead_collision_course():
    # on the heading lead aims (the intercept point) the relative velocity is along the
    # line of sight: a collision course, so proportional navigation does not steer
    state = [5.0, 5.0, math.pi / 2, 1.0, 5.0, 0.0]
    t = 4.0 / math.sqrt(1.1**2 - 1.0)
    on_course = [*state[:5], math.atan2(t, 4.0)]
    assert steering("proportional_navigation", on_course) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("up", [1.0, -1.0])
def test_proportional_navigation_turns_the_way_the_line_of_sight_rotates(up):
    # the evader crossing the line of sight (up: counter-clockwise, down: clockwise)
    state = [5.0, 5.0, up * math.pi / 2, 1.0, 5.0, 0.0]
    psi = steering("proportional_navigation", state)
    # line-of-sight rate (r_x v_y - r_y v_x) / |r|^2 = 4 (up * 1) / 16; psi = 3 rate L / v_P
    assert psi == pytest.approx(up * 3.0 * 0.25 * 0.5 / 1.1)


@pytest.mark.parametrize(
    "state",
    [
        CROSSING,
        [2.0, 2.0, 0.0, 2.0, 8.0, -math.pi / 2],
        [1.0, 5.0, 0.0, 5.0, 1.0, math.pi / 2],
        [1.0, 1.0, 0.0, 8.0, 8.0, -3 * math.pi / 4],
    ],
)
def test_lead_and_proportional_navigation_capture_what_pure_pursuit_captures(state):
    assert chase("pure_pursuit", state, **STRIP)[0] == "captured"
    assert chase("lead", state, **STRIP)[0] == "captured"
    assert chase("proportional_navigation", state, **STRIP)[0] == "captured"


coordinate = st.floats(-20.0, 20.0)
heading = st.floats(-10.0, 10.0)
speed = st.floats(0.05, 10.0)


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(sorted(PURSUERS)),
    st.tuples(coordinate, coordinate, heading, coordinate, coordinate, heading),
    speed,
    speed,
)
def test_every_pursuer_steers_within_the_limit(pursuer, state, evader_speed, pursuer_speed):
    config = TrainConfig(pursuer=pursuer, evader_speed=evader_speed, pursuer_speed=pursuer_speed)
    psi = steer_pursuer(np.array(state), config.game_params())
    assert math.isfinite(psi) and abs(psi) <= config.max_steering
