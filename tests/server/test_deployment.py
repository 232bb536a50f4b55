"""docker-compose.yml: the three services, one shared volume, commands the CLI accepts."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from mofql.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())


DEFAULT = {"migrate", "api", "worker"}
SCALE = {"postgres", "ray-head", "ray-worker", "migrate-pg", "api-pg", "dispatcher"}


def test_migrate_api_and_worker_share_the_database_volume():
    services = COMPOSE["services"]
    assert set(services) == DEFAULT | SCALE
    for name in DEFAULT:
        service = services[name]
        assert "profiles" not in service, name  # the embedded default starts by itself
        assert "data:/data" in service["volumes"], name
        assert service["environment"]["MOFQL_DATABASE_URL"] == "sqlite:////data/mofql.db"
    for name in ("api", "worker"):
        condition = services[name]["depends_on"]["migrate"]["condition"]
        assert condition == "service_completed_successfully"
    assert "data" in COMPOSE["volumes"]


def test_the_scale_profile_runs_the_service_on_postgres_and_ray():
    services = COMPOSE["services"]
    for name in SCALE:
        assert services[name]["profiles"] == ["scale"], name
    for name in ("migrate-pg", "api-pg", "dispatcher"):
        url = services[name]["environment"]["MOFQL_DATABASE_URL"]
        assert url.startswith("postgresql+psycopg://") and "@postgres:" in url
    dispatcher = services["dispatcher"]["environment"]
    assert dispatcher["MOFQL_EXECUTOR"] == "ray"
    assert dispatcher["MOFQL_RAY_ADDRESS"].startswith("ray-head:")
    assert services["migrate-pg"]["depends_on"]["postgres"]["condition"] == "service_healthy"
    assert services["ray-worker"]["command"][:2] == ["ray", "start"]


@pytest.mark.parametrize("name", ["migrate", "api", "worker", "migrate-pg", "api-pg", "dispatcher"])
def test_each_service_command_is_a_valid_mofql_command(name):
    command = COMPOSE["services"][name]["command"]
    assert command[0] == "mofql"
    args = build_parser().parse_args(command[1:])  # raises on a verb or flag that is gone
    assert callable(args.handler)


def test_the_compose_tool_accepts_the_file():
    tool = (
        ["docker", "compose"]
        if shutil.which("docker")
        and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0
        else ["docker-compose"]
        if shutil.which("docker-compose")
        else None
    )
    if tool is None:
        pytest.skip("neither `docker compose` nor `docker-compose` is installed")
    checked = subprocess.run(
        [*tool, "-f", str(ROOT / "docker-compose.yml"), "--profile", "scale", "config", "--quiet"],
        capture_output=True,
        text=True,
    )
    assert checked.returncode == 0, checked.stderr
