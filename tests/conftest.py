from __future__ import annotations

import pytest

from mofql.config import TrainConfig
from mofql.train import run


@pytest.fixture(scope="session")
def small_config() -> TrainConfig:
    """A short run on the real game: few episodes, H = 4."""
    return TrainConfig(episodes=15, n_rays=4, seed=3, eval_starts=4)


@pytest.fixture(scope="session")
def small_result(small_config):
    return run(small_config)
