from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from mofql.config import TrainConfig
from mofql.train import run
from tests.configs import paper_game
from tests.service import POSTGRES_URL_VARIABLE, Service, fresh_postgres_database

# the databases the service runs on; a test taking `database_url` or `backend_service` runs
# once on each
BACKENDS = ("sqlite", "postgresql")


@pytest.fixture(scope="session")
def small_config() -> TrainConfig:
    """A short run of the project's defaults on the real game: few episodes, H = 4."""
    return TrainConfig(episodes=15, n_rays=4, seed=3, eval_starts=4)


@pytest.fixture(scope="session")
def small_result(small_config):
    return run(small_config)


@pytest.fixture(scope="session")
def small_paper_config() -> TrainConfig:
    """`small_config` on the paper's game (`tests.configs.paper_game`): the 4 inputs
    [d_ET, d_EP, d_EO, b_E], a decision every physics step, leaving the arena ends the
    episode, the ray measure, Boltzmann exploration."""
    return paper_game(episodes=15, n_rays=4, seed=3, eval_starts=4)


@pytest.fixture(scope="session")
def small_paper_result(small_paper_config):
    return run(small_paper_config)


@pytest.fixture(scope="session")
def service(tmp_path_factory) -> Iterator[Service]:
    """One real `mofql serve` (2 workers, its own SQLite file) for the whole session."""
    running = Service(tmp_path_factory.mktemp("service"))
    running.start()
    yield running
    running.stop()


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A new, empty PostgreSQL database for this test alone, dropped after it, on the server
    named by MOFQL_TEST_POSTGRES_URL. Without that variable the test is skipped; with it, a
    server that cannot be reached fails the test (CI sets it, so there nothing is skipped)."""
    admin_url = os.environ.get(POSTGRES_URL_VARIABLE)
    if not admin_url:
        pytest.skip(
            f"{POSTGRES_URL_VARIABLE} is not set: no PostgreSQL server to test against "
            "(see the README's Development section)"
        )
    with fresh_postgres_database(admin_url) as url:
        yield url


@pytest.fixture(params=BACKENDS)
def database_url(request, tmp_path) -> str:
    """A new, empty database of each backend: a SQLite file in `tmp_path`, then a fresh
    PostgreSQL database (`postgres_url`)."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'mofql.db'}"
    return request.getfixturevalue("postgres_url")


@pytest.fixture(params=BACKENDS)
def backend_service(request, tmp_path) -> Iterator[Service]:
    """A running service on each backend: on SQLite the session's `service`, on PostgreSQL
    one of its own (2 workers) on a fresh database."""
    if request.param == "sqlite":
        yield request.getfixturevalue("service")
        return
    running = Service(tmp_path, database_url=request.getfixturevalue("postgres_url"))
    try:
        running.start()
        yield running
    finally:
        running.stop()


# The tiers of the suite (pyproject.toml registers them; README, "Tests"): every test is in
# exactly one, by an explicit mark or else by what it starts.
TIERS = ("unit", "slow", "service", "postgres", "ray", "browser")
_SERVICE_FIXTURES = frozenset({"service", "backend_service", "limited", "http"})


def _tier(item: pytest.Item) -> str:
    marked = [mark.name for mark in item.iter_markers() if mark.name in TIERS]
    if len(set(marked)) > 1:
        raise pytest.UsageError(f"{item.nodeid} is marked with two tiers: {sorted(set(marked))}")
    if marked:
        return marked[0]
    module = item.module.__name__ if isinstance(item, pytest.Function) else ""
    if module.endswith("test_dashboard"):
        return "browser"
    if module.endswith("test_ray"):
        return "ray"
    params = getattr(getattr(item, "callspec", None), "params", {})
    names = set(getattr(item, "fixturenames", ()))
    if "postgres_url" in names or any(
        isinstance(value, str) and value == "postgresql" for value in params.values()
    ):
        return "postgres"
    if names & _SERVICE_FIXTURES or "Service" in vars(item.module):
        return "service"
    return "unit"


# With `-n N` (`make test`), the tests are spread over N processes (pytest-xdist's
# `loadgroup`): the kernels are compiled once before they start, the tests that share a
# module's fixture run in one process, and the slowest tiers are handed out first.
_FIRST = {"slow": 0, "postgres": 1, "ray": 1, "browser": 1, "service": 2, "unit": 3}


def _group(item: pytest.Item) -> str | None:
    """The tests that share a fixture of their module (a browser, a service, a built wheel)
    go together: its module and those fixtures (with their parameters)."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    names = sorted(
        name
        for name, definitions in info.name2fixturedefs.items()
        if definitions and definitions[-1].scope == "module"
    )
    if not names:
        return None
    params = getattr(getattr(item, "callspec", None), "params", {})
    shared = ",".join(f"{name}={params[name]}" if name in params else name for name in names)
    return f"{item.module.__name__}:{shared}"


def pytest_sessionstart(session: pytest.Session) -> None:
    """Before the processes of `-n N` start: compile every kernel a job runs (a second or
    two once numba's on-disk cache has them), so that they load it rather than each
    compiling the same kernels at once on a fresh checkout."""
    if getattr(session.config.option, "numprocesses", None) and not hasattr(
        session.config, "workerinput"
    ):
        from server.worker.runner import warm_up

        warm_up()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        tier = _tier(item)
        item.add_marker(tier)
        group = _group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
    if hasattr(config, "workerinput"):  # a process of `-n N`: the longest first
        items.sort(key=lambda item: _FIRST[_tier(item)])
