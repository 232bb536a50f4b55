"""The scenario settings `decision_interval` (the evader decides every k physics steps) and
`arena_edge` ("end": leaving the arena ends the episode; "wall": the evader is held in it),
in every place that plays the game: the env, training, greedy rollouts, the baseline. Each
test names the setting it varies on the paper's game (a decision every physics step, leaving
the arena ends the episode: `tests.configs.paper_game`), whatever the project's defaults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mofql.agent import (
    agent_params,
    centre_out_order,
    episode_work,
    grid_params,
    initial_tables,
    run_episode,
)
from mofql.config import TrainConfig
from mofql.env import PursuitEvasionEnv
from mofql.evaluation import held_out_starts
from mofql.game import CAPTURED, OUT_OF_BOUNDS, OUTCOMES, distances, step_players
from mofql.quality.scalarised import ScalarisedParams, ScalarisedTables, scalarised_episode
from mofql.rollouts import play_batch
from mofql.train import run
from tests.configs import paper_game

# Head-on along y = 8 with a lateral offset of 0.45 m and a straight pursuer: the gap
# closes by 0.21 m per physics step, so d_EP is 0.546 m after step 3, 0.461 m (captured)
# after step 4 and 0.550 m after step 6. With a decision every 3 steps the capture falls
# between decisions (steps 3 and 6), where a check at decisions alone would miss it.
PASSING = np.array([3.0, 8.0, 0.0, 3.94, 8.45, math.pi])
PASSING_CAPTURE_STEP = 4


def _rollout_in_env(env, steering_of, rng_seed=None):
    """States, rewards and the last info of one episode of `env`, steering by
    `steering_of(observation, rng)` at every env step."""
    rng = np.random.default_rng(rng_seed)
    observation = env._observe()
    states, rewards = [env.state.copy()], []
    while True:
        observation, reward, terminated, truncated, info = env.step(steering_of(observation, rng))
        states.append(env.state.copy())
        rewards.append(reward)
        if terminated or truncated:
            return np.array(states), np.array(rewards), info


# --- decision_interval ---------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("k", [2, 5])
def test_one_env_step_is_k_physics_steps_of_the_k1_env_with_the_action_held(seed, k):
    coarse = PursuitEvasionEnv(paper_game(decision_interval=k))
    fine = PursuitEvasionEnv(paper_game())
    coarse.reset(seed=seed)
    fine.reset(seed=seed)
    rng = np.random.default_rng(seed)
    while True:
        steering = rng.uniform(-1.0, 1.0)
        _, reward, terminated, truncated, info = coarse.step(steering)
        total, done = None, 0
        while done < k:
            _, r, fine_terminated, fine_truncated, fine_info = fine.step(steering)
            total = r if total is None else total + r
            done += 1
            if fine_terminated or fine_truncated:
                break
        np.testing.assert_array_equal(reward, total)
        np.testing.assert_array_equal(coarse.state, fine.state)
        assert info["physics_steps"] == done and info["steps"] == fine_info["steps"]
        assert (terminated, truncated) == (fine_terminated, fine_truncated)
        assert info["outcome"] == fine_info["outcome"]
        assert coarse.reward_space.contains(reward)
        if terminated or truncated:
            break
        assert done == k  # only the last step of an episode stops early


def test_an_env_decision_stops_at_a_capture_between_decisions():
    env = PursuitEvasionEnv(paper_game(decision_interval=3), pursuer="straight")
    env.reset(options={"state": PASSING})
    _, _, terminated, _, info = env.step(0.0)
    assert not terminated and info["physics_steps"] == 3 and info["d_EP"] > 0.5
    _, _, terminated, _, info = env.step(0.0)
    assert terminated and info["outcome"] == "captured"
    assert info["physics_steps"] == 1 and info["steps"] == PASSING_CAPTURE_STEP


def test_the_passing_state_is_captured_only_between_decisions():
    """The construction above: captured at physics step 4 and free again by step 6."""
    game = paper_game(pursuer="straight").game_params()
    state, out = PASSING.copy(), np.empty(6)
    distance = []
    for _ in range(6):
        step_players(state, 0.0, 0.0, game, out)
        state = out.copy()
        distance.append(distances(state, game)[1])
    captured = [d <= game.capture_radius for d in distance]
    assert captured == [False, False, False, True, True, False]


def test_training_rollouts_and_the_baseline_see_a_capture_between_decisions():
    config = paper_game(decision_interval=3, pursuer="straight", exploration="greedy")
    game, grid = config.game_params(), grid_params(config)
    uniforms = np.zeros((config.max_steps, grid.max_fired))
    # MO-FQL training: the first decision's actions all tie, so it steers straight
    agent = agent_params(config)
    steps, outcome, _ = run_episode(
        initial_tables(config),
        agent,
        episode_work(agent),
        game,
        grid,
        PASSING,
        uniforms,
        np.ones(3) / np.sqrt(3),
    )
    assert (steps, outcome) == (PASSING_CAPTURE_STEP, CAPTURED)
    # the scalarised baseline, greedy from a zero table: straight as well
    params = ScalarisedParams(
        weights=np.array([1.0, 0.0, 0.0]),
        action_values=config.actions,
        action_order=centre_out_order(config.n_actions),
        alpha=config.alpha,
        alpha_decay=0.0,
        gamma=config.gamma,
        epsilon=0.0,
        decision_interval=3,
    )
    shape = (config.rule_grid().n_rules, config.n_actions)
    tables = ScalarisedTables(np.zeros(shape), np.zeros(shape))
    steps, outcome, _ = scalarised_episode(tables, params, game, grid, PASSING, uniforms, 400)
    assert (steps, outcome) == (PASSING_CAPTURE_STEP, CAPTURED)
    # greedy evaluation episodes of a rule table that always steers straight
    straight = np.full((1, config.rule_grid().n_rules), config.n_actions // 2)
    episodes = play_batch(config, PASSING[None], 0.9, straight)
    assert (episodes.steps[0, 0], episodes.outcomes[0, 0]) == (PASSING_CAPTURE_STEP, CAPTURED)


# --- arena_edge = "wall" -------------------------------------------------------------


def test_a_wall_clamps_the_position_and_keeps_the_heading():
    env = PursuitEvasionEnv(paper_game(arena_edge="wall"), pursuer="straight")
    env.reset(options={"state": [0.05, 8.0, math.pi - 0.3, 9.0, 1.0, 0.0]})
    env.step(0.0)
    assert env.state[0] == 0.0 and env.state[2] == math.pi - 0.3
    before = env.state.copy()
    _, _, terminated, _, info = env.step(0.0)
    assert not terminated and info["outcome"] is None
    # pressed against the wall it slides along it at v sin(heading)
    assert env.state[0] == 0.0
    assert env.state[1] - before[1] == pytest.approx(0.1 * math.sin(math.pi - 0.3))
    env.step(0.4)  # and turns as steered
    assert env.state[2] == pytest.approx(math.pi - 0.3 + 0.1 * 0.4 / 0.5)


@pytest.mark.parametrize("k", [1, 3])
def test_a_walled_game_never_ends_out_of_bounds_and_keeps_the_evader_inside(k):
    def wander(_observation, rng):
        return rng.uniform(-math.pi / 3, math.pi / 3)

    walled = PursuitEvasionEnv(paper_game(arena_edge="wall", decision_interval=k))
    ending = PursuitEvasionEnv(paper_game(decision_interval=k))
    left, touched = 0, 0
    for seed in range(120):
        walled.reset(seed=seed)
        states, _, info = _rollout_in_env(walled, wander, seed)
        assert info["outcome"] != "out_of_bounds"
        assert np.all((states[:, 0] >= 0.0) & (states[:, 0] <= 10.0))
        assert np.all((states[:, 1] >= 0.0) & (states[:, 1] <= 10.0))
        on_wall = (states[:, 0] == 0.0) | (states[:, 0] == 10.0)
        touched += bool(np.any(on_wall | (states[:, 1] == 0.0) | (states[:, 1] == 10.0)))
        ending.reset(seed=seed)
        left += _rollout_in_env(ending, wander, seed)[2]["outcome"] == "out_of_bounds"
    assert left >= 20 and touched >= left  # the same wandering leaves an ending arena


def test_walled_greedy_episodes_never_end_out_of_bounds():
    config = paper_game(arena_edge="wall")
    starts = held_out_starts(config, 100)
    n_rules = config.rule_grid().n_rules
    tables = np.random.default_rng(0).integers(0, config.n_actions, (8, n_rules))
    walled = play_batch(config, starts, 0.99, tables)
    ending = play_batch(config.replace(arena_edge="end"), starts, 0.99, tables)
    assert not np.any(walled.outcomes == OUT_OF_BOUNDS)
    assert np.mean(ending.outcomes == OUT_OF_BOUNDS) > 0.1


# --- both, in learned policies --------------------------------------------------------


@pytest.fixture(scope="module", params=["k3", "wall", "defaults"])
def trained(request):
    settings = dict(episodes=15, n_rays=4, seed=3, eval_starts=4)
    if request.param == "defaults":  # both: a decision every 5 physics steps, and walls
        return run(TrainConfig(**settings)).policy
    changes = {"k3": {"decision_interval": 3}, "wall": {"arena_edge": "wall"}}[request.param]
    return run(paper_game(**settings, **changes)).policy


PREFERENCES = [(math.pi / 2, math.pi / 2), (0.0, 0.0), (0.7, 0.3), (math.pi / 2, 0.0)]


def test_policy_rollout_play_batch_and_the_env_agree(trained):
    config = trained.config
    starts = held_out_starts(config, 10)
    tables = np.array([trained.rule_actions(t, p) for t, p in PREFERENCES])
    episodes = play_batch(config, starts, 0.9, tables)
    env = PursuitEvasionEnv(config)
    on_wall = 0
    for k, (theta, phi) in enumerate(PREFERENCES):
        for s, start in enumerate(starts):
            rollout = trained.rollout(start, theta, phi)
            assert episodes.steps[k, s] == rollout.steps == len(rollout.trajectory) - 1
            assert OUTCOMES[episodes.outcomes[k, s]] == rollout.outcome
            np.testing.assert_allclose(episodes.returns[k, s], rollout.episode_return, atol=1e-12)
            if config.arena_edge == "wall":
                assert rollout.outcome != "out_of_bounds"
                inside = (rollout.trajectory[:, :2] >= 0) & (rollout.trajectory[:, :2] <= 10)
                assert np.all(inside)
                on_wall += bool(np.any(rollout.trajectory[:, :2] % 10 == 0))
            # the env, one step per decision, steering by the policy at each
            env.reset(options={"state": start})
            _, rewards, info = _rollout_in_env(
                env, lambda x, _, t=theta, p=phi: trained.act(x, t, p)
            )
            assert (info["steps"], info["outcome"]) == (rollout.steps, rollout.outcome)
            np.testing.assert_allclose(rewards.sum(axis=0), rollout.episode_return, atol=1e-9)
    assert config.arena_edge == "end" or on_wall > 0  # the walls were met
