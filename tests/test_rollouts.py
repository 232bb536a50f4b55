"""The batched greedy episodes (`mofql.rollouts`) are the rollouts a user sees one by one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mofql.controllers import CONTROLLERS, controller_steering
from mofql.env import PursuitEvasionEnv
from mofql.evaluation import held_out_starts
from mofql.game import OUTCOMES
from mofql.rollouts import play_batch

PREFERENCES = [(math.pi / 2, math.pi / 2), (0.0, 0.0), (0.7, 0.3), (math.pi / 2, 0.0)]


def test_a_batch_plays_what_policy_rollout_plays(small_result):
    policy = small_result.policy
    starts = held_out_starts(policy.config, 12)
    tables = np.array([policy.rule_actions(t, p) for t, p in PREFERENCES])
    episodes = play_batch(policy.config, starts, 0.9, tables)
    for k, (theta, phi) in enumerate(PREFERENCES):
        for s, start in enumerate(starts):
            rollout = policy.rollout(start, theta, phi)
            assert episodes.steps[k, s] == rollout.steps
            assert OUTCOMES[episodes.outcomes[k, s]] == rollout.outcome
            np.testing.assert_allclose(episodes.returns[k, s], rollout.episode_return, atol=1e-12)
            assert episodes.least_obstacle_distance[k, s] == pytest.approx(
                rollout.min_obstacle_distance, abs=1e-12
            )


def test_the_discounted_return_discounts_each_reward_by_its_step(small_paper_result):
    # the paper's game: one env step is one physics step, the step the discount counts
    policy = small_paper_result.policy
    start = held_out_starts(policy.config, 1)[0]
    table = policy.rule_actions(0.7, 0.3)[None]
    discounted = play_batch(policy.config, start[None], 0.9, table).discounted_returns[0, 0]
    env = PursuitEvasionEnv(policy.config)
    x, _ = env.reset(options={"state": start})
    expected, weight, done = np.zeros(3), 1.0, False
    while not done:
        x, reward, terminated, truncated, _ = env.step(policy.act(x, 0.7, 0.3))
        expected += weight * reward
        weight *= 0.9
        done = terminated or truncated
    np.testing.assert_allclose(discounted, expected, atol=1e-9)


def test_a_controller_batch_plays_the_controller(small_paper_config):
    # the paper's game: the controller steers anew at every env step, one physics step
    config = small_paper_config
    starts = held_out_starts(config, 5)
    episodes = play_batch(config, starts, 1.0, controller=CONTROLLERS["go_to_target"])
    env = PursuitEvasionEnv(config)
    for s, start in enumerate(starts):
        _, info = env.reset(options={"state": start})
        steps, done = 0, False
        while not done:
            steering = controller_steering("go_to_target", info["state"], config)
            _, _, terminated, truncated, info = env.step(steering)
            steps += 1
            done = terminated or truncated
        assert episodes.steps[0, s] == steps
        assert OUTCOMES[episodes.outcomes[0, s]] == info["outcome"]


def test_a_controller_steers_every_physics_step_whatever_the_decision_interval(
    small_paper_config,
):
    """The controllers see the full state and learn nothing: a policy's decision interval
    is not theirs, so they play alike in a game whose config decides every fifth step."""
    one = small_paper_config.replace(arena_edge="wall")
    five = one.replace(decision_interval=5)
    starts = held_out_starts(one, 20)
    for name in CONTROLLERS:
        a = play_batch(one, starts, 0.99, controller=CONTROLLERS[name])
        b = play_batch(five, starts, 0.99, controller=CONTROLLERS[name])
        np.testing.assert_array_equal(a.outcomes, b.outcomes)
        np.testing.assert_array_equal(a.steps, b.steps)


def test_bad_batches_are_refused(small_config):
    starts = held_out_starts(small_config, 2)
    with pytest.raises(ValueError, match="rule tables"):
        play_batch(small_config, starts, 0.9)
    with pytest.raises(ValueError, match="rule_tables must be"):
        play_batch(small_config, starts, 0.9, np.zeros((2, 5), dtype=np.int64))
    n_rules = small_config.rule_grid().n_rules
    with pytest.raises(ValueError, match="rule actions must be in"):
        play_batch(small_config, starts, 0.9, np.full((1, n_rules), 99))
    with pytest.raises(ValueError, match="discount"):
        play_batch(small_config, starts, 1.5, np.zeros((1, n_rules), dtype=np.int64))
