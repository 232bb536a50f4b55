"""The service's verbs of the command line: one readable line on bad settings."""

from __future__ import annotations

import socket

import pytest

from server.db import head_revision
from tests.service import Service


@pytest.mark.parametrize(
    "verb, env, expected",
    [
        (["serve"], {"MOFQL_WORKERS": "many"}, "invalid setting MOFQL_WORKERS: Input should be"),
        (["serve", "--port", "99999"], {}, "invalid setting MOFQL_PORT"),
        (
            ["worker"],
            {"MOFQL_WORKER_THREADS": "200"},
            "invalid setting MOFQL_WORKER_THREADS: threads must be an integer from 1 to",
        ),
        (["worker", "--workers", "x"], {}, "argument --workers: invalid int value"),
        (
            ["serve"],
            {"MOFQL_TRACKING": "mlflow:sqlite:///runs.db,wandb:project"},
            "invalid setting MOFQL_TRACKING: Value error, tracking target 'wandb:project' is not",
        ),
        (["db"], {}, "the following arguments are required"),
        (
            ["db", "backup"],
            {},
            "mofql db backup: error: the following arguments are required: path",
        ),
        (
            ["token", "create", "--expires-in", "30"],
            {},
            "argument --expires-in: takes a duration such as 30d, 12h or 15m",
        ),
    ],
)
def test_bad_settings_are_one_line_and_exit_2(tmp_path, verb, env, expected):
    service = Service(tmp_path, **env)
    done = service.command(*verb, check=False)
    assert done.returncode == 2
    assert expected in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr


def test_db_upgrade_downgrade_current(tmp_path):
    service = Service(tmp_path)
    assert f"revision {head_revision()}" in service.command("db", "upgrade").stdout
    assert "revision 0001" in service.command("db", "downgrade", "0001").stdout
    assert "revision none" in service.command("db", "downgrade", "base").stdout
    assert "revision none" in service.command("db", "current").stdout


def test_serve_on_a_port_in_use_says_how_to_choose_another(tmp_path):
    service = Service(tmp_path, workers=1)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", service.port))
        taken.listen()
        done = service.command("serve", "--port", str(service.port), check=False)
    assert done.returncode == 2
    assert f"cannot listen on 127.0.0.1:{service.port}" in done.stderr
    assert done.stderr.strip().splitlines()[-1].endswith("--port or MOFQL_PORT")
    assert "Traceback" not in done.stderr
    # no worker was started for a service that cannot serve
    assert service.sql("SELECT COUNT(*) FROM workers")[0][0] == 0
