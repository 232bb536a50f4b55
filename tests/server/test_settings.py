"""Every service setting is an environment variable documented in the README."""

from __future__ import annotations

from pathlib import Path

import pytest

from server.settings import Settings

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
