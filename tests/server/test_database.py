"""Migrations, the schema check, and the database under contention."""

from __future__ import annotations

import sqlite3
import threading
import time

from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect

from server.db import Base, Database, downgrade, head_revision, upgrade
from server.jobs import repository
from server.settings import Settings
from tests.service import TINY, Service, submit, wait_for


def test_migrations_upgrade_downgrade_and_match_the_models(tmp_path):
    url = f"sqlite:///{tmp_path / 'm.db'}"
    upgrade(url)
    db = Database(Settings(database_url=url))
    try:
        db.check_schema()
        with db.engine.connect() as connection:
            assert compare_metadata(MigrationContext.configure(connection), Base.metadata) == []
        downgrade(url, "base")
        assert set(inspect(db.engine).get_table_names()) == {"alembic_version"}
        upgrade(url)
        assert "jobs" in inspect(db.engine).get_table_names()
        assert db.engine.connect().exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
    finally:
        db.dispose()


def test_serve_and_worker_refuse_a_schema_not_at_head(tmp_path):
    service = Service(tmp_path)
    for verb in (["serve", "--no-upgrade", "--port", "0"], ["worker"]):
        refused = service.command(*verb, check=False)
        assert refused.returncode == 2
        assert "no mofql schema" in refused.stderr
        assert "run `mofql db upgrade` first" in refused.stderr
    upgraded = service.command("db", "upgrade")
    assert f"revision {head_revision()}" in upgraded.stdout


def test_concurrent_claims_never_give_one_job_to_two_workers(tmp_path):
    url = f"sqlite:///{tmp_path / 'claims.db'}"
    upgrade(url)
    settings = Settings(database_url=url)
    db = Database(settings)
    config = {**TINY, "episodes": 1}
    ids = db.transaction(lambda s: [repository.add_job(s, config, None).pk for _ in range(40)])
    won: dict[int, list[str]] = {pk: [] for pk in ids}
    lock = threading.Lock()

    def worker(name: str) -> None:
        mine = Database(settings)
        while True:
            job = mine.transaction(lambda s: repository.claim(s, name, 60))
            if job is None:
                break
            with lock:
                won[job.pk].append(name)
        mine.dispose()

    threads = [threading.Thread(target=worker, args=(f"w{i}",)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    db.dispose()
    assert all(len(names) == 1 for names in won.values()), won
    assert len({n for names in won.values() for n in names}) > 1  # they really raced


def test_a_locked_database_file_makes_requests_wait_not_fail(service, client):
    locker = sqlite3.connect(service.database, isolation_level=None)
    locker.execute("BEGIN EXCLUSIVE")
    answers: list = []
    began = time.monotonic()
    thread = threading.Thread(target=lambda: answers.append(submit(client)))
    thread.start()
    time.sleep(1.5)
    locker.execute("COMMIT")
    locker.close()
    thread.join(30)
    assert answers and answers[0]["status"] == "queued"
    assert time.monotonic() - began >= 1.4
    assert wait_for(client, answers[0]["id"])["status"] == "succeeded"
