"""Where episodes start and each training episode's randomness (mofql/starts.py)."""

from __future__ import annotations

import math

import numpy as np

from mofql.config import TrainConfig
from mofql.starts import episode_preference, training_episode
from tests.configs import paper_game


def test_episode_preferences_are_spread_over_the_octant_and_repeatable():
    config = TrainConfig(seed=3)
    directions = np.array([episode_preference(config, e) for e in range(2000)])
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0)
    assert (directions >= 0).all()
    # each objective leads in about a third of the episodes
    leads = np.bincount(directions.argmax(axis=1), minlength=3) / len(directions)
    assert np.all(np.abs(leads - 1 / 3) < 0.05)
    np.testing.assert_array_equal(directions[7], episode_preference(config, 7))
    assert not np.array_equal(directions[7], episode_preference(config.replace(seed=4), 7))


def test_uniform_rows_cover_every_decision():
    """At most max_steps decisions, one row each: enough rows for any interval."""
    config = paper_game(decision_interval=7, max_steps=30)
    _, uniforms = training_episode(config, 0, 16)
    assert uniforms.shape[0] >= math.ceil(config.max_steps / config.decision_interval)
