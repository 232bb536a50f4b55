"""Migrations, the schema check, the database under contention, on SQLite and on
PostgreSQL (the `database_url` tests run once on each); damaged and foreign files, backups."""

from __future__ import annotations

import random
import sqlite3
import threading
import time
from datetime import timedelta
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, select, text
from sqlalchemy.exc import IntegrityError

from server.auth import auth_required, create_token, hash_token, revoke_token
from server.db import Base, Database, downgrade, head_revision, upgrade
from server.jobs import repository
from server.models import Job, utcnow
from server.settings import Settings
from server.worker import repository as workers
from tests.service import TINY, Service, submit, wait_for


def test_migrations_upgrade_downgrade_upgrade_and_match_the_models(database_url):
    db = Database(Settings(database_url=database_url))

    def at_head_as_the_models_say() -> None:
        db.check_schema()
        with db.engine.connect() as connection:
            assert compare_metadata(MigrationContext.configure(connection), Base.metadata) == []

    try:
        upgrade(database_url)
        at_head_as_the_models_say()
        downgrade(database_url, "base")
        assert set(inspect(db.engine).get_table_names()) == {"alembic_version"}
        upgrade(database_url)
        at_head_as_the_models_say()
        if db.engine.dialect.name == "sqlite":
            with db.engine.connect() as connection:
                assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
    finally:
        db.dispose()


def test_serve_and_worker_refuse_a_schema_not_at_head(tmp_path, database_url):
    service = Service(tmp_path, database_url=database_url)
    for verb in (["serve", "--no-upgrade", "--port", "0"], ["worker"]):
        refused = service.command(*verb, check=False)
        assert refused.returncode == 2
        # a SQLite file is not created by them: only a migration makes it
        missing = "there is no database file" if service.database else "has no mofql schema"
        assert missing in refused.stderr
        assert "run `mofql db upgrade` first" in refused.stderr
        assert service.database is None or not service.database.exists()
    upgraded = service.command("db", "upgrade")
    assert f"revision {head_revision()}" in upgraded.stdout


def test_concurrent_claims_never_give_one_job_to_two_workers(database_url):
    """Six threads racing over forty jobs (on PostgreSQL: `FOR UPDATE SKIP LOCKED`)."""
    upgrade(database_url)
    settings = Settings(database_url=database_url)
    db = Database(settings)
    config = {**TINY, "episodes": 1}
    ids = db.transaction(lambda s: [repository.add_job(s, config, None).pk for _ in range(40)])
    won: dict[int, list[str]] = {pk: [] for pk in ids}
    lock = threading.Lock()
    start = threading.Barrier(6)  # all connected before the first claim, so that they race

    def worker(name: str) -> None:
        mine = Database(settings)
        start.wait()
        while True:
            job = mine.transaction(lambda s: workers.claim(s, name, 60))
            if job is None:
                break
            with lock:
                won[job.pk].append(name)
            time.sleep(0.002)  # a worker trains between claims: the others get their turn
        mine.dispose()

    threads = [threading.Thread(target=worker, args=(f"w{i}",)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    db.dispose()
    assert all(len(names) == 1 for names in won.values()), won
    assert len({n for names in won.values() for n in names}) > 1  # they really raced


def test_a_claim_that_waited_for_the_file_starts_the_job_after_it_was_created(tmp_path):
    """On a loaded machine a worker's claim can wait for the SQLite file while the API
    writes a new job: the job it then takes started after it was created, not at the
    moment the claim began."""
    url = f"sqlite:///{tmp_path / 'mofql.db'}"
    upgrade(url)
    api, worker = Database(Settings(database_url=url)), Database(Settings(database_url=url))
    claimed: list[Job | None] = []

    def claim() -> None:
        claimed.append(worker.transaction(lambda s: workers.claim(s, "w1", 60)))

    try:
        with api.session() as session:
            session.execute(text("SELECT 1"))  # the API's transaction holds the file
            waiting = threading.Thread(target=claim)
            waiting.start()
            time.sleep(0.5)  # the claim has begun, and waits
            repository.add_job(session, TINY, "submitted meanwhile")
        waiting.join(30)
        (job,) = claimed
        assert job is not None and job.name == "submitted meanwhile"
        assert job.started_at >= job.created_at
    finally:
        api.dispose()
        worker.dispose()


def test_a_job_created_by_a_clock_ahead_of_the_workers_starts_no_earlier(database_url):
    """The API's clock 5 s ahead of the worker's (two machines): the job starts at its
    creation, and its lease runs by the worker's clock."""
    upgrade(database_url)
    db = Database(Settings(database_url=database_url))
    ahead = utcnow() + timedelta(seconds=5)

    def add(session) -> int:
        job = repository.add_job(session, TINY, None)
        job.created_at = ahead
        return job.pk

    try:
        pk = db.transaction(add)
        before = utcnow()
        job = db.transaction(lambda s: workers.claim(s, "w1", 60))
        assert job is not None and job.pk == pk
        assert job.started_at == job.created_at == ahead
        assert job.lease_expires_at < before + timedelta(seconds=61)
    finally:
        db.dispose()


def test_a_claim_on_postgresql_passes_over_a_job_another_claim_holds(postgres_url):
    upgrade(postgres_url)
    settings = Settings(database_url=postgres_url)
    db, other = Database(settings), Database(settings)
    try:
        first, second = db.transaction(
            lambda s: [repository.add_job(s, TINY, None).pk for _ in range(2)]
        )
        with db.session() as holder:  # an open claim of the oldest job, as another worker's
            holder.execute(select(Job).where(Job.pk == first).with_for_update())
            with other.session() as session:
                # were `first` waited for, this would fail after 2 s instead of hanging
                session.execute(text("SET LOCAL lock_timeout = '2s'"))
                job = workers.claim(session, "w1", 60)
                assert job is not None and job.pk == second and job.lease_owner == "w1"
        job = other.transaction(lambda s: workers.claim(s, "w2", 60))  # released now
        assert job is not None and job.pk == first and job.status == "running"
        assert other.transaction(lambda s: workers.claim(s, "w3", 60)) is None
    finally:
        db.dispose()
        other.dispose()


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


def damaged_or_foreign(kind: str, path: Path) -> None:
    """Write at `path` a SQLite file mofql must not touch."""
    if kind == "random bytes":
        path.write_bytes(random.Random(7).randbytes(64 * 1024))
    elif kind == "a truncated mofql database":
        upgrade(f"sqlite:///{path}")
        whole = path.read_bytes()
        path.write_bytes(whole[: len(whole) // 2])
    else:
        other = sqlite3.connect(path)
        if kind == "another application's migrated database":
            other.execute("CREATE TABLE alembic_version (version_num VARCHAR(32) PRIMARY KEY)")
            other.execute("INSERT INTO alembic_version VALUES ('3f2a9c1b7d4e')")
        other.execute("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)")
        other.execute("INSERT INTO customers (name) VALUES ('Ada')")
        other.commit()
        other.close()


@pytest.mark.parametrize(
    "kind, expected",
    [
        ("random bytes", "is damaged or not a SQLite database (file is not a database)"),
        ("a truncated mofql database", "is damaged or not a SQLite database (database disk"),
        ("another application's database", "holds tables that are not mofql's (customers)"),
        ("another application's migrated database", "is at revision 3f2a9c1b7d4e, which is"),
    ],
)
def test_a_damaged_or_foreign_database_file_is_refused_in_one_line_and_left_as_it_was(
    tmp_path, kind, expected
):
    path = tmp_path / "mofql.db"
    damaged_or_foreign(kind, path)
    before = path.read_bytes()
    service = Service(tmp_path)
    for verb in (["serve", "--port", "0"], ["db", "upgrade"], ["db", "current"]):
        refused = service.command(*verb, check=False)
        assert refused.returncode == 2, verb
        [line] = refused.stderr.strip().splitlines()
        assert line.startswith(f"mofql: error: the database file {path} {expected}"), verb
        assert "MOFQL_DATABASE_URL" in line  # what to do about it
    assert path.read_bytes() == before  # not migrated into, not even turned to WAL mode
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("mofql.db")) == [
        "mofql.db"
    ]


def test_a_backup_of_a_running_service_holds_its_jobs(tmp_path):
    live = Service(tmp_path / "live", workers=1)
    live.directory.mkdir()
    live.start()
    try:
        with live.client() as client:
            done = wait_for(client, submit(client, name="done")["id"])
            assert done["status"] == "succeeded"
            policy = client.get(f"/v1/policies/{done['id']}/download").content
            queued = [submit(client, name=f"later {i}")["id"] for i in range(3)]
        assert live.database.with_name("mofql.db-wal").exists()  # in WAL mode, and running

        backup = tmp_path / "backup.db"
        copied = live.command("db", "backup", str(backup))  # while the worker trains
        assert copied.stdout.startswith(f"backed up {live.database} to {backup}")
        again = live.command("db", "backup", str(backup), check=False)
        assert again.returncode == 2
        assert again.stderr.strip().splitlines() == [
            f"mofql: error: {backup} exists: give another path, or --force to replace it"
        ]
        live.command("db", "backup", str(backup), "--force")
    finally:
        live.stop()

    restored = Service(tmp_path, workers=1, database_url=f"sqlite:///{backup}")
    restored.start()
    try:
        with restored.client() as client:
            ids = {job["id"] for job in client.get("/v1/jobs").json()["items"]}
            assert ids == {done["id"], *queued}
            assert client.get(f"/v1/jobs/{done['id']}").json()["status"] == "succeeded"
            assert client.get(f"/v1/policies/{done['id']}/download").content == policy
            for job_id in queued:  # handed on as they were, and they run here
                assert wait_for(client, job_id)["status"] == "succeeded"
    finally:
        restored.stop()


def test_db_backup_on_postgresql_names_the_pg_dump_command(tmp_path):
    url = "postgresql+psycopg://mofql:secret@db-host:5432/mofql"
    refused = Service(tmp_path, database_url=url).command("db", "backup", "mofql.dump", check=False)
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        "mofql: error: db backup copies SQLite files; back up PostgreSQL with "
        "pg_dump --format=custom --file=mofql.dump postgresql://mofql@db-host:5432/mofql"
    ]


def test_auth_stays_on_through_the_upgrade_and_the_downgrade_gives_no_token_more(database_url):
    """0003 on a database with tokens keeps auth on; its downgrade disables the tokens 0002
    cannot mark (revoked, expiring, read-only) rather than hand them every right."""
    upgrade(database_url, "0002")
    db = Database(Settings(database_url=database_url))
    try:
        with db.engine.begin() as connection:  # a token of the 0002 schema
            connection.execute(
                text(
                    "INSERT INTO api_tokens (name, token_hash, created_at) "
                    "VALUES ('old', :hash, CURRENT_TIMESTAMP)"
                ),
                {"hash": hash_token("mofql_old")},
            )
        upgrade(database_url)
        assert auth_required(db)
        full, _ = create_token(db, "full")
        expiring, _ = create_token(db, "expiring", expires_in=timedelta(days=1))
        reader, _ = create_token(db, "reader", read_only=True)
        revoked, _ = create_token(db, "revoked")
        revoke_token(db, "revoked")

        downgrade(database_url, "0002")
        with db.engine.connect() as connection:
            hashes = set(connection.execute(text("SELECT token_hash FROM api_tokens")).scalars())
        assert len(hashes) == 5  # every row stays, so the 0002 code keeps auth on
        assert {hash_token(t) for t in ("mofql_old", full)} <= hashes
        assert not {hash_token(t) for t in (expiring, reader, revoked)} & hashes
    finally:
        db.dispose()


def test_0007_gives_sweeps_and_keys_their_token_and_its_downgrade_shares_no_key(database_url):
    """0007 on a database of 0006: a sweep gets its cells' token when they all have the same
    one, a key the token of the job it answered. Its downgrade (keys global again) deletes
    every key that more than one token used, so the older code hands no token another's
    job, and keeps the rest."""
    upgrade(database_url, "0006")
    db = Database(Settings(database_url=database_url))

    def insert(connection, query: str, **values) -> int:
        return connection.execute(text(query + " RETURNING pk"), values).scalar_one()

    try:
        with db.engine.begin() as connection:
            alice, bob = (
                insert(
                    connection,
                    "INSERT INTO api_tokens (name, token_hash, created_at) "
                    "VALUES (:name, :hash, CURRENT_TIMESTAMP)",
                    name=name,
                    hash=hash_token(f"mofql_{name}"),
                )
                for name in ("alice", "bob")
            )
            sweeps = {}
            for name, cells in {"alice's": [alice, alice], "mixed": [alice, bob, None]}.items():
                sweeps[name] = insert(
                    connection,
                    "INSERT INTO sweeps (id, name, base, grid, created_at) "
                    "VALUES (:id, :id, '{}', '{}', CURRENT_TIMESTAMP)",
                    id=name,
                )
                for i, token_pk in enumerate(cells):
                    connection.execute(
                        text(
                            "INSERT INTO jobs (id, status, config, total_episodes, "
                            "episodes_done, total_steps, wall_time, attempts, cancel_requested, "
                            "sweep_pk, token_pk, created_at, updated_at) VALUES (:id, 'queued', "
                            "'{}', 1, 0, 0, 0, 0, false, :sweep, :token, CURRENT_TIMESTAMP, "
                            "CURRENT_TIMESTAMP)"
                        ),
                        {"id": f"job_{name}_{i}", "sweep": sweeps[name], "token": token_pk},
                    )
            connection.execute(
                text(
                    "INSERT INTO idempotency_keys (key, request_hash, status_code, response, "
                    "created_at) VALUES ('k', 'h', 201, :answer, CURRENT_TIMESTAMP)"
                ),
                {"answer": '{"id": "job_mixed_1"}'},
            )

        upgrade(database_url)
        db.check_schema()
        with db.engine.connect() as connection:
            owners = dict(connection.execute(text("SELECT id, token_pk FROM sweeps")).all())
            assert owners == {"alice's": alice, "mixed": None}
            keys = connection.execute(text("SELECT key, token_pk FROM idempotency_keys")).all()
            assert [tuple(row) for row in keys] == [("k", bob)]
            admin = connection.execute(text("SELECT DISTINCT admin FROM api_tokens")).scalars()
            assert list(admin) == [False]
        with db.session() as session:  # the same key of another token, and one of alice's only
            for token_pk, key in ((alice, "k"), (None, "k"), (alice, "alice only")):
                repository.remember_answer(session, key, token_pk, "h", 201, {"id": "job_x"})
        with pytest.raises(IntegrityError), db.session() as session:
            repository.remember_answer(session, "k", None, "h", 201, {"id": "job_x"})

        downgrade(database_url, "0006")
        with db.engine.connect() as connection:
            kept = connection.execute(text("SELECT key FROM idempotency_keys")).scalars()
            assert list(kept) == ["alice only"]
            assert "admin" not in {c["name"] for c in inspect(connection).get_columns("api_tokens")}
            assert "token_pk" not in {c["name"] for c in inspect(connection).get_columns("sweeps")}
        upgrade(database_url)
        db.check_schema()
    finally:
        db.dispose()
