"""The client's tests run against the real service (`service`, from tests/conftest.py)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from client import Client
from tests.service import TINY, Service


@pytest.fixture
def mofql(service: Service) -> Iterator[Client]:
    with Client(service.url, max_retries=2, backoff_base=0.01) as client:
        yield client


@pytest.fixture(scope="session")
def trained(service: Service):
    """A succeeded tiny job, submitted and awaited through the client."""
    with Client(service.url) as client:
        job = client.jobs.submit(TINY, name="client-shared")
        return client.jobs.wait(job.id, timeout=120, progress=False)
