from __future__ import annotations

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
from mofql.game import OUT_OF_BOUNDS
from mofql.starts import TrainingGames, episode_preference, training_episode
from tests.configs import paper_game
from tests.reference import ReferenceAgent

REFERENCE_CONFIGS = [
    paper_game(n_rays=3, alpha=0.3, seed=1),
    paper_game(n_rays=5, alpha=0.2, tau=5.0, gamma=0.7, seed=2),
    paper_game(n_rays=12, alpha=0.3, seed=4),  # up to 144 candidates: the sweeps
    # a decision every 3 physics steps: summed rewards, uniforms per decision
    paper_game(n_rays=5, alpha=0.3, seed=1, decision_interval=3),
    # walls: this seed's first episode leaves the arena when the edge ends the game
    paper_game(n_rays=4, alpha=0.3, seed=4, arena_edge="wall"),
    # every preference measure, in the pruning, the fronts per ray and the targets
    paper_game(n_rays=3, alpha=0.3, seed=1, preference_measure="linear"),
    paper_game(n_rays=12, alpha=0.3, seed=4, preference_measure="linear"),
    paper_game(n_rays=5, tau=5.0, gamma=0.7, seed=2, preference_measure="chebyshev"),
    paper_game(n_rays=12, alpha=0.3, seed=4, preference_measure="chebyshev"),
    paper_game(n_rays=3, alpha=0.3, seed=1, preference_measure="box"),
    paper_game(n_rays=12, alpha=0.3, seed=4, preference_measure="box"),
    # every exploration
    paper_game(n_rays=5, alpha=0.3, seed=2, tau=5.0, exploration="minmax"),
    paper_game(n_rays=5, alpha=0.3, seed=2, exploration="greedy"),
    paper_game(n_rays=5, alpha=0.3, seed=3, exploration="epsilon", epsilon=0.3),
    paper_game(n_rays=4, alpha=0.3, seed=3, exploration="epsilon", preference_measure="linear"),
    # the bearings of the target and the pursuer in place of the heading: 5 inputs
    paper_game(n_rays=4, alpha=0.3, seed=1, inputs="bearings"),
    # the project's defaults: a decision every 5 physics steps, walls, the bearings, the
    # linear measure, minmax exploration, the seven scenarios' mixture
    TrainConfig(n_rays=3, alpha=0.3, seed=0),
    # visit-count step sizes alone: alpha / (1 + n(l, a))^kappa; seed 0, as its first
    # episode leaves the arena when the edge ends the game (seed 1's collides)
    TrainConfig(n_rays=3, alpha=0.5, seed=0, alpha_decay=0.7, train_scenarios=()),
    # a mixture of scenarios: each episode its pursuer, its speed and its starts
    TrainConfig(
        n_rays=3,
        alpha=0.3,
        seed=4,
        train_scenarios=("straight", "slow_pursuer", "close_starts"),
    ),
    # the axis preferences among the training rays alone: the vertices, then the spread
    TrainConfig(n_rays=5, alpha=0.3, seed=0, ray_layout="vertices", train_scenarios=()),
]
REFERENCE_IDS = [
    "H3",
    "H5",
    "H12",
    "k3",
    "wall",
    "linear-H3",
    "linear-H12",
    "chebyshev-H5",
    "chebyshev-H12",
    "box-H3",
    "box-H12",
    "minmax",
    "greedy",
    "epsilon",
    "epsilon-linear",
    "bearings",
    "defaults",
    "alpha-decay",
    "scenarios",
    "vertices",
]
# the cases of the unit tier (`make test-fast`); the others, from 5 s to 34 s each against
# the plain numpy reference, are in the slow tier
QUICK_IDS = frozenset({"H3", "k3", "linear-H3", "box-H3", "epsilon-linear"})


@pytest.mark.parametrize(
    "config",
    [
        pytest.param(config, id=name, marks=() if name in QUICK_IDS else pytest.mark.slow)
        for config, name in zip(REFERENCE_CONFIGS, REFERENCE_IDS, strict=True)
    ],
)
def test_compiled_episodes_reproduce_the_plain_numpy_reference(config):
    tables = initial_tables(config)
    agent, grid = agent_params(config), grid_params(config)
    reference = ReferenceAgent(config)
    games, played = TrainingGames(config), set()
    for episode in range(3):
        game, start, uniforms = games.episode(episode, grid.max_fired)
        preference = episode_preference(config, episode)
        steps, _, _ = run_episode(
            tables, agent, episode_work(agent), game, grid, start, uniforms, preference
        )
        scenario = games.scenarios[games.scenario_of(episode)] if games.scenarios else None
        played.add(scenario)
        assert steps == reference.episode(
            start, uniforms, preference, scenario.apply(config) if scenario else None
        )
    if config.train_scenarios:
        assert len(played) >= 2  # the episodes draw different scenarios
    if config.alpha_decay:  # the step sizes really fell
        assert tables.visits.max() > 1  # a pair updated again, at a smaller step
    touched = 0
    for (rule, action), q in reference.q.items():
        count = tables.counts[rule, action]
        assert count == len(q)
        np.testing.assert_allclose(tables.points[rule, action, :count], q, rtol=0, atol=1e-12)
        touched += int(count > 1 or np.any(q != 0))
    assert touched > 10  # the episodes really updated Q-sets
    for rule in {r for r, _ in reference.q}:
        front, actions = reference.front(rule)
        n = tables.front_counts[rule]
        np.testing.assert_allclose(tables.front_points[rule, :n], front, atol=1e-12)
        np.testing.assert_array_equal(tables.front_actions[rule, :n], actions)
    if config.arena_edge == "wall" and not config.train_scenarios:  # seeds chosen for it
        # the walls were really met: the same first episode with an ending edge leaves
        end = config.replace(arena_edge="end")
        start, uniforms = training_episode(end, 0, grid.max_fired)
        _, outcome, _ = run_episode(
            initial_tables(end),
            agent,
            episode_work(agent),
            end.game_params(),
            grid,
            start,
            uniforms,
            np.ones(3),
        )
        assert outcome == OUT_OF_BOUNDS


def test_q_sets_never_exceed_h_points_and_stay_non_dominated(small_result, small_config):
    from mofql.pareto import non_dominated

    tables = small_result.policy.tables
    assert tables.counts.max() <= small_config.n_rays
    assert tables.counts.min() >= 1
    assert (tables.counts > 1).any()
    for rule, action in zip(*np.nonzero(tables.counts > 1), strict=True):
        q = tables.points[rule, action, : tables.counts[rule, action]]
        assert len(non_dominated(q)) == len(q)


def test_ties_go_to_the_straighter_action():
    np.testing.assert_array_equal(centre_out_order(7), [3, 2, 4, 1, 5, 0, 6])
    np.testing.assert_array_equal(centre_out_order(4), [1, 2, 0, 3])
