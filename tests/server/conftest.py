"""Fixtures of the service tests; the service itself is `tests/conftest.py`'s."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest

from tests.service import Service, submit, wait_for


@pytest.fixture
def client(service: Service) -> Iterator[httpx.Client]:
    with service.client() as c:
        yield c


@pytest.fixture(scope="session")
def finished_job(service: Service) -> dict:
    """A succeeded tiny job shared by the read-only tests."""
    with service.client() as c:
        return wait_for(c, submit(c, name="shared")["id"])
