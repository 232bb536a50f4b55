"""Every service setting is an environment variable documented in the README."""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import pytest

from server.settings import Settings
from tests.service import Service

README = (Path(__file__).resolve().parents[2] / "README.md").read_text()


@pytest.mark.parametrize("name", sorted(Settings.model_fields))
def test_each_setting_is_documented_in_the_readme(name):
    assert f"MOFQL_{name.upper()}" in README


def test_settings_come_from_the_environment(monkeypatch):
    monkeypatch.setenv("MOFQL_WORKERS", "5")
    monkeypatch.setenv("MOFQL_DATABASE_URL", "sqlite:////tmp/elsewhere.db")
    settings = Settings()
    assert settings.workers == 5 and settings.database_url.endswith("elsewhere.db")
    monkeypatch.setenv("MOFQL_WORKERS", "many")
    with pytest.raises(ValueError, match="workers"):
        Settings()


def _logged_client(service, forwarded_for: str) -> str:
    """The client address the access log gives for a request claiming `forwarded_for`."""
    marker = f"/healthz?probe={forwarded_for}"
    httpx.get(f"{service.url}{marker}", headers={"X-Forwarded-For": forwarded_for}, timeout=10)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        for line in service.log.read_text().splitlines():
            if marker in line:
                return line.split(" - ")[0].rsplit(" ", 1)[-1].rsplit(":", 1)[0]
        time.sleep(0.1)
    raise AssertionError(f"no access line for {marker}")


def test_forwarded_headers_are_believed_only_from_the_configured_proxies(tmp_path):
    """A local client claiming another address by X-Forwarded-For is logged as itself, unless
    MOFQL_FORWARDED_ALLOW_IPS names it a proxy."""
    for allowed, logged in (("", "127.0.0.1"), ("127.0.0.1", "203.0.113.7")):
        directory = tmp_path / (allowed or "none")
        directory.mkdir()
        service = Service(directory, workers=1, MOFQL_FORWARDED_ALLOW_IPS=allowed)
        service.start()
        try:
            assert _logged_client(service, "203.0.113.7") == logged
        finally:
            service.stop()
