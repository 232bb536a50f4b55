"""The game (mofql/game.py; docs/algorithm.md, "The game"): the kinematics (eq. 1), the
rewards (eq. 2), the outcomes, the bearings of the inputs (eq. 3) and game states, played
through the Gymnasium environment, which steps the game's kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mofql.config import TrainConfig
from mofql.env import PursuitEvasionEnv
from mofql.game import game_state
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
