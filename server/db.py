"""The database: engine, sessions, and the check that the schema is at the migrations' head.

No engine exists at import time; `Database(settings)` makes one. SQLite files run in WAL
mode with a busy timeout, so a file locked for a moment makes a query wait, not fail. Any
other URL (PostgreSQL: `postgresql+psycopg://...`) gets a pooled engine that checks a
connection before using it; the same migrations and queries run on both.
"""

from __future__ import annotations

import functools
import os
import sqlite3
import tempfile
import time
import urllib.parse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

from alembic.config import Config as AlembicConfig
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import MetaData, create_engine, event, inspect, make_url
from sqlalchemy.engine import Engine
from sqlalchemy.exc import DatabaseError, OperationalError
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker
from sqlalchemy.pool import NullPool

from server.settings import Settings

# The Alembic scripts: package data of `server` (its folder migrations/), found through the
# package, so the same from a checkout and from an installed wheel.
MIGRATIONS = "server:migrations"

# Constraint names that PostgreSQL and SQLite batch migrations can both refer to.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class SchemaNotAtHead(RuntimeError):
    """The database's schema is not the one this code was written for."""


class DatabaseUnusable(RuntimeError):
    """The database cannot be read, or is not mofql's; the message says which and what to do."""


class DatabaseGone(RuntimeError):
    """The SQLite file the service opened was deleted or replaced while it ran: nothing is
    read from or written to whatever file now has its name."""


T = TypeVar("T")


def make_engine(settings: Settings) -> Engine:
    url = settings.database_url
    if url.startswith("sqlite"):
        path = sqlite_file(url)
        sqlite_url = make_url(url)
        if path is not None:  # opened read-write, never created: only a migration creates it
            sqlite_url = sqlite_url.set(
                database=f"file:{urllib.parse.quote(str(path))}",
                query={**sqlite_url.query, "mode": "rw", "uri": "true"},
            )
        engine = create_engine(
            sqlite_url,
            connect_args={"timeout": settings.busy_timeout_seconds, "check_same_thread": False},
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection, _record) -> None:
            # autocommit off in the driver; SQLAlchemy issues BEGIN itself (see "begin")
            dbapi_connection.isolation_level = None
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute(f"PRAGMA busy_timeout={int(settings.busy_timeout_seconds * 1000)}")
            cursor.close()

        @event.listens_for(engine, "begin")
        def _sqlite_begin(connection) -> None:
            # a writing transaction takes the write lock at its start, so two writers queue
            # (busy timeout) instead of one failing when it upgrades a read lock
            if connection.get_execution_options().get("mofql_read_only"):
                connection.exec_driver_sql("BEGIN")
            else:
                connection.exec_driver_sql("BEGIN IMMEDIATE")

        return engine
    return create_engine(url, pool_pre_ping=True)


def alembic_config(database_url: str) -> AlembicConfig:
    config = AlembicConfig()
    config.set_main_option("script_location", MIGRATIONS)
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    return config


@functools.cache
def head_revision() -> str | None:
    """The migrations' head (read once: the scripts do not change while running)."""
    return ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head()


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


@functools.cache
def known_revisions() -> frozenset[str]:
    script = ScriptDirectory.from_config(alembic_config("sqlite://"))
    return frozenset(revision.revision for revision in script.walk_revisions())


def sqlite_file(database_url: str) -> Path | None:
    """The file of a SQLite URL (absolute), None for another database or an in-memory one."""
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite" or url.database in (None, "", ":memory:"):
        return None
    return Path(url.database).resolve()


def describe(database_url: str) -> str:
    """A database for a message: a SQLite file by its path, another by its URL (no password)."""
    path = sqlite_file(database_url)
    if path is None:
        return f"the database {make_url(database_url).render_as_string(hide_password=True)}"
    return f"the database file {path}"


def check_usable(database_url: str) -> None:
    """Raise `DatabaseUnusable` unless the database can be read and is new or mofql's.

    mofql's: no tables (a new database, or one downgraded to base), or an `alembic_version`
    at one of mofql's revisions beside a `jobs` table. Anything else (tables but no
    `alembic_version`, an unknown revision: another application's database, or a newer
    mofql's) is refused, so that no migration runs into it. This reads only: a plain
    connection without the service's pragmas, which would turn a foreign file to WAL mode.
    """
    where = describe(database_url)
    path = sqlite_file(database_url)
    if path is not None and not path.exists():
        return  # a new database (a migration creates it)
    engine = create_engine(database_url, poolclass=NullPool)
    try:
        with engine.connect() as connection:
            tables = set(inspect(connection).get_table_names())
            # read straight, not through Alembic, whose context logs as it is made
            revisions = set(
                connection.exec_driver_sql("SELECT version_num FROM alembic_version").scalars()
                if "alembic_version" in tables
                else ()
            )
    except DatabaseError as error:
        reason = str(error.orig).strip().splitlines()[0] if error.orig else str(error)
        if isinstance(error, OperationalError):
            raise DatabaseUnusable(f"cannot open {where} ({reason})") from None
        if sqlite_file(database_url):
            raise DatabaseUnusable(
                f"{where} is damaged or not a SQLite database ({reason}): restore it from "
                "a backup (`mofql db backup` makes one) or set MOFQL_DATABASE_URL to a new file"
            ) from None
        raise DatabaseUnusable(f"cannot read {where} ({reason})") from None
    finally:
        engine.dispose()
    others = sorted(tables - {"alembic_version"})
    unknown = sorted(revisions - known_revisions())
    if unknown:
        raise DatabaseUnusable(
            f"{where} is at revision {', '.join(unknown)}, which is none of this mofql's "
            "migrations (a newer mofql's database, or another application's): run the mofql "
            "that migrated it, or set MOFQL_DATABASE_URL to a new database"
        )
    if others and (not revisions or "jobs" not in tables):
        shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
        raise DatabaseUnusable(
            f"{where} holds tables that are not mofql's ({shown}) and no mofql schema: mofql "
            "migrates only a new, empty database or its own; set MOFQL_DATABASE_URL to a new "
            "file or an empty database"
        )


def backup(source: Path, target: Path) -> None:
    """Copy the SQLite database `source` to `target` (replacing it) with SQLite's online
    backup API, in one step: the copy is the database as of one commit, the committed pages
    still in `source`'s WAL included, taken under a read transaction, which in WAL mode
    does not hold up the service's writers. The copy is made beside `target` and renamed
    onto it, so `target` is never half written."""
    handle, partial = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.")
    os.close(handle)
    try:
        os.chmod(partial, source.stat().st_mode & 0o777)  # readable by whom the database is
        reader = sqlite3.connect(source)
        try:
            writer = sqlite3.connect(partial)
            try:
                reader.backup(writer)
            finally:
                writer.close()
        finally:
            reader.close()
        os.replace(partial, target)
    finally:
        Path(partial).unlink(missing_ok=True)


def upgrade(database_url: str, revision: str = "head") -> None:
    from alembic import command

    command.upgrade(alembic_config(database_url), revision)


def downgrade(database_url: str, revision: str) -> None:
    from alembic import command

    command.downgrade(alembic_config(database_url), revision)


class Database:
    """An engine and its session factory. On a SQLite file, every connection taken from the
    pool first checks that the file is still the one the first connection opened (its device
    and inode): a file deleted or replaced under a running service raises `DatabaseGone`
    rather than splitting the writes between the old file and a new one."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.engine = make_engine(settings)
        self.file = sqlite_file(settings.database_url)
        self._identity: tuple[int, int] | None = None
        if self.file is not None:
            for moment in ("do_connect", "checkout"):  # a new connection, a pooled one
                event.listen(self.engine, moment, lambda *_: self.check_file())
        self.sessions = sessionmaker(self.engine, expire_on_commit=False)
        self.read_sessions = sessionmaker(
            self.engine.execution_options(mofql_read_only=True), expire_on_commit=False
        )

    @contextmanager
    def session(self) -> Iterator[Session]:
        """A session whose transaction commits at the end of the block (or rolls back)."""
        with self.sessions() as session, session.begin():
            yield session

    @contextmanager
    def read(self) -> Iterator[Session]:
        """A session for reading only: on SQLite it takes no write lock."""
        with self.read_sessions() as session, session.begin():
            yield session

    def transaction(self, work: Callable[[Session], T], attempts: int = 5) -> T:
        """Run `work` in one transaction, again if the database was locked past the timeout."""
        for attempt in range(attempts):
            try:
                with self.session() as session:
                    return work(session)
            except OperationalError as error:
                if "locked" not in str(error).lower() or attempt == attempts - 1:
                    raise
                time.sleep(0.05 * 2**attempt)
        raise AssertionError("unreachable")

    def check_file(self) -> None:
        """Raise `DatabaseGone` if the SQLite file was deleted or replaced since the first
        connection (an os.stat: microseconds)."""
        assert self.file is not None
        try:
            stat = os.stat(self.file)
        except FileNotFoundError:
            if self._identity is None:
                return  # not created yet: the connection fails to open it, saying so
            raise DatabaseGone(
                f"the database file {self.file} was deleted while the service ran: nothing "
                "is written until it is restored (from a backup: `mofql db backup` makes "
                "one) and the service restarted"
            ) from None
        identity = (stat.st_dev, stat.st_ino)
        if self._identity is None:
            self._identity = identity
        elif identity != self._identity:
            raise DatabaseGone(
                f"the database file {self.file} was replaced by another file while the "
                "service ran: nothing is written to either; restart the service to open the "
                "new one"
            )

    def check_schema(self) -> None:
        """Raise `SchemaNotAtHead`, naming the command that fixes it, unless at head."""
        if self.file is not None and not self.file.exists():
            raise SchemaNotAtHead(
                f"there is no database file {self.file}: run `mofql db upgrade` first (it "
                "creates it)"
            )
        current, head = current_revision(self.engine), head_revision()
        if current != head:
            state = "has no mofql schema" if current is None else f"is at revision {current}"
            raise SchemaNotAtHead(
                f"{describe(self.settings.database_url)} {state}, not at the migrations' head "
                f"{head}: run `mofql db upgrade` first"
            )

    def dispose(self) -> None:
        self.engine.dispose()
