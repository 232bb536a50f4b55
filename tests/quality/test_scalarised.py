"""Scalarised fuzzy Q-learning, the single-objective baseline: the compiled learner against a
plain-Python one written from its definition, the step budget, and that it learns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mofql.agent import centre_out_order
from mofql.config import TrainConfig
from mofql.env import PursuitEvasionEnv
from mofql.fuzzy import fire
from mofql.pareto import ray_direction
from mofql.quality.scalarised import ScalarisedPolicy, preference_weights, train_scalarised
from mofql.starts import TrainingGames, evaluation_starts, training_episode
from tests.configs import paper_game

TARGET_ONLY = (math.pi / 2, math.pi / 2)
EVADE_ONLY = (math.pi / 2, 0.0)


def reference_training(config: TrainConfig, theta, phi, total_steps, epsilon):
    """Scalarised FQL one Python statement per line of its definition: returns the q-table
    and each episode's `(physics steps, outcome)`, outcome "cut" where the budget ended it.
    An env step is one decision (`decision_interval` physics steps, fewer at an outcome or
    where the budget ends: the env is told to hold the steering only that long)."""
    grid = config.rule_grid()
    actions = config.actions
    n = config.n_actions
    order = centre_out_order(n)
    direction = ray_direction(theta, phi)
    w = direction / direction.sum()
    q = np.zeros((grid.n_rules, n))
    visits = np.zeros((grid.n_rules, n))  # summed firing strengths, for alpha_decay
    games = TrainingGames(config)
    episodes = []
    steps = 0
    while steps < total_steps:
        _, start, uniforms = games.episode(len(episodes), grid.max_fired)
        played = config
        if games.scenarios:
            played = games.scenarios[games.scenario_of(len(episodes))].apply(config)
        env = PursuitEvasionEnv(played)
        x, _ = env.reset(options={"state": start})
        rules, strengths = fire(grid, x)
        t = 0
        while True:
            chosen = []
            for c, rule in enumerate(rules):
                u = uniforms[t, c]
                if u < epsilon:
                    chosen.append(min(int(u / epsilon * n), n - 1))
                else:
                    # max keeps the first maximum: ties to the straighter action
                    chosen.append(max(order, key=lambda a, rule=rule: q[rule, a]))
            pairs = list(zip(rules, chosen, strengths, strict=True))
            psi = sum(s * actions[a] for _, a, s in pairs)
            Q = sum(s * q[rule, a] for rule, a, s in pairs)
            env.decision_interval = min(config.decision_interval, total_steps - steps)
            x, reward, terminated, truncated, info = env.step(psi)
            t += 1
            steps += info["physics_steps"]
            r_w = sum(w[i] * reward[i] for i in range(3))
            if terminated:
                V = 0.0
            else:
                next_rules, next_strengths = fire(grid, x)
                V = sum(
                    s * q[rule].max() for rule, s in zip(next_rules, next_strengths, strict=True)
                )
            delta = r_w + config.gamma * V - Q
            for rule, a, s in pairs:
                step = config.alpha * s / (1.0 + visits[rule, a]) ** config.alpha_decay
                visits[rule, a] += s
                q[rule, a] += step * delta
            if terminated or truncated or steps == total_steps:
                outcome = info["outcome"] or "cut"
                episodes.append((info["steps"], outcome))
                break
            rules, strengths = next_rules, next_strengths
    return q, episodes


@pytest.mark.parametrize(
    "config",
    [
        # terminal bonuses on every objective, so the weights and the terminal cut matter
        paper_game(
            seed=5,
            bonus_target=(0.0, 5.0, 0.0),
            bonus_captured=(-5.0, 0.0, 0.0),
            bonus_collision=(0.0, 0.0, -5.0),
            bonus_out_of_bounds=(-1.0, -1.0, -1.0),
        ),
        # a short time limit: timeouts, which bootstrap
        paper_game(seed=6, max_steps=40, gamma=0.7, alpha=0.3),
        # a decision every 3 physics steps, the budget cutting into one
        paper_game(seed=8, max_steps=40, decision_interval=3, alpha=0.3),
        # the bearings of the target, the pursuer and the obstacle: 6 inputs, 64 fired rules
        paper_game(seed=6, max_steps=40, alpha=0.3, inputs="bearings_obstacle"),
        # the project's defaults: a decision every 5 physics steps, walls, 5 inputs
        TrainConfig(seed=6, max_steps=40, alpha=0.3),
        # falling step sizes and a mixture of scenarios, as MO-FQL's training has them
        TrainConfig(
            seed=6,
            max_steps=40,
            alpha=0.5,
            alpha_decay=0.6,
            train_scenarios=["straight", "slow_pursuer", "close_starts"],
        ),
    ],
    ids=["bonuses", "timeouts", "k3", "bearings_obstacle", "defaults", "decay-scenarios"],
)
def test_compiled_learner_reproduces_the_plain_python_reference(config):
    theta, phi, epsilon, budget = 1.0, 0.7, 0.3, 703
    policy = train_scalarised(config, theta, phi, total_steps=budget, epsilon=epsilon)
    q, episodes = reference_training(config, theta, phi, budget, epsilon)
    np.testing.assert_array_equal(policy.q, q)
    assert policy.steps == budget == sum(steps for steps, _ in episodes)
    assert policy.episodes == len(episodes)
    # the run really went through terminal outcomes, bootstrapped ends and the cut
    outcomes = [outcome for _, outcome in episodes]
    assert outcomes[-1] == "cut"
    assert {"captured", "collision", "target", "out_of_bounds"} & set(outcomes)
    if config.max_steps == 40:
        assert "timeout" in outcomes
    assert np.count_nonzero(q) > 100


@pytest.mark.parametrize("epsilon", [0.0, 1.0])
def test_the_first_update_by_hand(epsilon):
    """From q = 0 the first step has Q(x, a) = 0 and V(x') = 0, so every fired rule's entry
    becomes alpha Phi_l r_w: at the centre action when greedy (all actions tie), at
    min(int(7 u), 6) when exploring. The paper's game: the one physics step of the budget is
    one env step."""
    config = paper_game(seed=2)
    theta, phi = 1.2, 0.4
    policy = train_scalarised(config, theta, phi, total_steps=1, epsilon=epsilon)
    grid = config.rule_grid()
    start, uniforms = training_episode(config, 0, grid.max_fired)
    env = PursuitEvasionEnv(config)
    x, _ = env.reset(options={"state": start})
    rules, strengths = fire(grid, x)
    chosen = [3 if epsilon == 0.0 else min(int(7 * u), 6) for u in uniforms[0, : len(rules)]]
    psi = sum(s * config.actions[a] for s, a in zip(strengths, chosen, strict=True))
    _, reward, _, _, _ = env.step(psi)
    w = ray_direction(theta, phi) / ray_direction(theta, phi).sum()
    expected = np.zeros_like(policy.q)
    for rule, a, s in zip(rules, chosen, strengths, strict=True):
        expected[rule, a] = (
            config.alpha * s * (w[0] * reward[0] + w[1] * reward[1] + w[2] * reward[2])
        )
    np.testing.assert_array_equal(policy.q, expected)
    assert np.count_nonzero(policy.q) == len(rules) > 1
    assert (policy.steps, policy.episodes) == (1, 1)


def test_training_is_deterministic():
    config = TrainConfig(seed=4)
    first = train_scalarised(config, 0.9, 0.3, total_steps=20_000)
    second = train_scalarised(config, 0.9, 0.3, total_steps=20_000)
    np.testing.assert_array_equal(first.q, second.q)
    assert (first.steps, first.episodes) == (second.steps, second.episodes)
    np.testing.assert_array_equal(first.weights, second.weights)


def test_the_step_budget_is_met_exactly():
    config = TrainConfig(episodes=3, seed=1)
    whole = train_scalarised(config, 0.8, 0.8)
    assert whole.episodes == 3
    # every episode is longer than 5 steps (the nearest outcome is over 1 m away), so this
    # budget cuts into the third episode
    cut = train_scalarised(config, 0.8, 0.8, total_steps=whole.steps - 5)
    assert (cut.steps, cut.episodes) == (whole.steps - 5, 3)
    assert not np.array_equal(cut.q, whole.q)
    # a budget that ends where the episodes end is the episode-count run
    same = train_scalarised(config.replace(episodes=1), 0.8, 0.8, total_steps=whole.steps)
    np.testing.assert_array_equal(same.q, whole.q)
    assert same.episodes == 3
    for budget in (1, 777, 5_001):
        policy = train_scalarised(config, 0.8, 0.8, total_steps=budget)
        assert policy.steps == budget


def target_rate(policy: ScalarisedPolicy, starts) -> float:
    env = PursuitEvasionEnv(policy.config)
    reached = 0
    for start in starts:
        observation, _ = env.reset(options={"state": start})
        while True:
            observation, _, terminated, truncated, info = env.step(policy.steering(observation))
            if terminated or truncated:
                break
        reached += info["outcome"] == "target"
    return reached / len(starts)


@pytest.mark.slow
def test_it_learns_its_own_objective():
    """Target-only weights reach the target more often than evade-only ones (3000 episodes
    per seed, greedy rollouts from 100 held-out starts, three seeds pooled)."""
    starts = evaluation_starts(TrainConfig().replace(eval_starts=100, eval_seed=777))
    rates = {"target": [], "evade": []}
    for seed in (0, 1, 2):
        config = TrainConfig(episodes=3000, seed=seed)
        for name, (theta, phi) in (("target", TARGET_ONLY), ("evade", EVADE_ONLY)):
            policy = train_scalarised(config, theta, phi)
            rates[name].append(target_rate(policy, starts))
    target, evade = np.mean(rates["target"]), np.mean(rates["evade"])
    assert target >= 2 * evade, rates
    assert target - evade >= 0.05, rates


def test_weights_are_the_simplex_point_of_the_ray():
    np.testing.assert_allclose(preference_weights(*TARGET_ONLY), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(preference_weights(*EVADE_ONLY), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(preference_weights(0.0, 0.3), [0, 0, 1], atol=1e-15)
    w = preference_weights(math.atan(math.sqrt(2)), math.pi / 4)
    np.testing.assert_allclose(w, [1 / 3, 1 / 3, 1 / 3])
    policy = train_scalarised(TrainConfig(), 1.1, 0.2, total_steps=10)
    np.testing.assert_allclose(policy.weights.sum(), 1.0)
    assert policy.weights.shape == (3,) and (policy.weights > 0).all()


def test_greedy_actions_tie_to_the_straighter_one():
    config = TrainConfig()
    q = np.zeros((config.rule_grid().n_rules, config.n_actions))
    q[1, [2, 4]] = 1.0  # left and right of centre tie: left
    q[2, [0, 6]] = 1.0
    q[3, 5] = 1e-9
    q[4] = -1.0
    q[4, [1, 5]] = -0.5
    policy = ScalarisedPolicy(config, preference_weights(1.0, 1.0), q, 0, 0, 0.0)
    actions = policy.rule_actions()
    assert actions.dtype == np.int64 and actions.shape == (q.shape[0],)
    np.testing.assert_array_equal(actions[:6], [3, 2, 0, 5, 1, 3])
    assert (actions[6:] == 3).all()


def test_steering_blends_the_greedy_actions_by_firing_strength():
    config = paper_game()  # the observations below: the paper's inputs [d_ET, d_EP, d_EO, b_E]
    policy = train_scalarised(config, 1.0, 1.0, total_steps=30_000)
    grid = config.rule_grid()
    greedy = policy.rule_actions()
    blends = set()
    for observation in ([3.0, 4.0, 2.5, 0.1], [6.3, 2.2, 1.7, -0.4], [1.0, 8.0, 4.0, 0.7]):
        rules, strengths = fire(grid, observation)
        expected = float(np.sum(strengths * config.actions[greedy[rules]]))
        assert policy.steering(np.array(observation)) == pytest.approx(expected, abs=1e-15)
        blends.add(round(expected, 9))
    assert len(blends) > 1  # the rules learned different actions


@pytest.mark.parametrize(
    "arguments",
    [
        {"theta": -0.1},
        {"theta": math.pi / 2 + 2e-3},  # beyond the tolerance of a bound
        {"phi": 2.0},
        {"phi": float("nan")},
        {"theta": True},
        {"total_steps": 0},
        {"total_steps": -5},
        {"total_steps": 1.5},
        {"total_steps": True},
        {"epsilon": -0.01},
        {"epsilon": 1.01},
        {"epsilon": float("nan")},
        {"config": {"episodes": 3}},
    ],
)
def test_bad_arguments_are_refused(arguments):
    values = {"config": TrainConfig(), "theta": 1.0, "phi": 1.0, **arguments}
    config, theta, phi = values.pop("config"), values.pop("theta"), values.pop("phi")
    with pytest.raises(ValueError):
        train_scalarised(config, theta, phi, **values)
