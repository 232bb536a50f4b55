from __future__ import annotations

import numpy as np
import pytest

from mofql.agent import _run_episode, agent_params, centre_out_order, grid_params, initial_tables
from mofql.config import TrainConfig
from mofql.starts import training_episode
from tests.reference import ReferenceAgent


@pytest.mark.parametrize(
    "config",
    [
        TrainConfig(n_rays=3, alpha=0.3, seed=1),
        TrainConfig(n_rays=5, alpha=0.2, tau=5.0, gamma=0.7, seed=2),
        TrainConfig(n_rays=12, alpha=0.3, seed=4),  # up to 144 candidates: the sweeps
    ],
    ids=["H3", "H5", "H12"],
)
def test_compiled_episodes_reproduce_the_plain_numpy_reference(config):
    tables = initial_tables(config)
    agent, grid, game = agent_params(config), grid_params(config), config.game_params()
    reference = ReferenceAgent(config)
    for episode in range(3):
        start, uniforms = training_episode(config, episode, grid.max_fired)
        steps, _, _ = _run_episode(tables, agent, game, grid, start, uniforms)
        assert steps == reference.episode(start, uniforms)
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
