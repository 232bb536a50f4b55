from __future__ import annotations

from collections.abc import Iterator

import pytest

from mofql.config import TrainConfig
from mofql.train import run
from tests.service import Service


@pytest.fixture(scope="session")
def small_config() -> TrainConfig:
    """A short run on the real game: few episodes, H = 4."""
    return TrainConfig(episodes=15, n_rays=4, seed=3, eval_starts=4)


@pytest.fixture(scope="session")
def small_result(small_config):
    return run(small_config)


@pytest.fixture(scope="session")
def service(tmp_path_factory) -> Iterator[Service]:
    """One real `mofql serve` (2 workers, its own SQLite file) for the whole session."""
    running = Service(tmp_path_factory.mktemp("service"))
    running.start()
    yield running
    running.stop()
