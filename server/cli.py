"""The service's verbs of the `mofql` command: serve, worker, db, token.

`mofql serve` applies the migrations, starts the workers, then the API (uvicorn) in this
process; Ctrl-C or SIGTERM stops the API, then the workers (each hands its job back,
checkpointed). Settings come from `MOFQL_*` variables; flags override them."""

from __future__ import annotations

import argparse
import copy
import logging
import re
import signal
import socket
import sys
import threading
from datetime import datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mofql.cli import UsageError

if TYPE_CHECKING:
    from server.db import Database
    from server.models import ApiToken
    from server.settings import Settings


def _settings(args: argparse.Namespace, **flags: Any) -> Settings:
    # here, not at the top: building the `mofql` parser reads this module
    from pydantic import ValidationError

    from server.settings import Settings

    overrides = {k: v for k, v in flags.items() if v is not None}
    if getattr(args, "database_url", None):
        overrides["database_url"] = args.database_url
    try:
        return Settings(**overrides)
    except ValidationError as error:
        problems = "; ".join(
            f"MOFQL_{'_'.join(map(str, e['loc'])).upper()}: {e['msg']} (got {e['input']!r})"
            for e in error.errors()
        )
        raise UsageError(f"invalid setting {problems}") from None


def _check_threads(settings: Settings) -> None:
    from mofql.train import check_threads

    try:
        check_threads(settings.worker_threads)
    except ValueError as error:
        raise UsageError(f"invalid setting MOFQL_WORKER_THREADS: {error}") from None


def _check_usable(settings: Settings) -> None:
    """Refuse a damaged database or another application's, before anything migrates it."""
    from server.db import DatabaseUnusable, check_usable

    try:
        check_usable(settings.database_url)
    except DatabaseUnusable as error:
        raise UsageError(str(error)) from None


def _check_schema(settings: Settings) -> None:
    from server.db import Database, SchemaNotAtHead

    _check_usable(settings)
    db = Database(settings)
    try:
        db.check_schema()
    except SchemaNotAtHead as error:
        raise UsageError(str(error)) from None
    finally:
        db.dispose()


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.app import create_app
    from server.connections import QuietRepeats, connection_limits, protocol_class
    from server.db import upgrade
    from server.worker.executor import make_executor

    settings = _settings(args, host=args.host, port=args.port, workers=args.workers)
    _check_threads(settings)
    try:
        limits = connection_limits(settings)
    except ValueError as error:
        raise UsageError(f"invalid setting MOFQL_MAX_CONNECTIONS: {error}") from None
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    for handler in logging.getLogger().handlers:
        handler.addFilter(QuietRepeats())
    if not args.no_upgrade:
        _check_usable(settings)
        upgrade(settings.database_url)
    _check_schema(settings)
    logging.getLogger("alembic").setLevel(logging.WARNING)
    _check_port(settings.host, settings.port)  # before any worker starts
    _prepare_tracking(settings)
    executor = make_executor(settings, settings.workers)
    # uvicorn re-raises the signal that stopped it once it has shut down; with a handler of
    # ours in place that re-raise is harmless, and the workers are stopped below
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: None)
    executor.start()
    try:
        uvicorn.run(
            create_app(settings),
            host=settings.host,
            port=settings.port,
            log_level="info",
            access_log=not args.no_access_log,
            # open requests (an event stream never ends by itself) get 3 s, then the
            # figures 1 s (`Figures.close`): a SIGTERM ends the service within 10 s
            timeout_graceful_shutdown=3,
            # the header and body deadlines and the connection cap (server/connections.py)
            http=protocol_class(limits),
            backlog=limits.backlog,
            log_config=_quiet_log_config(),
            # uvicorn's own default believes the headers of any local client
            proxy_headers=bool(settings.forwarded_allow_ips),
            forwarded_allow_ips=settings.forwarded_allow_ips or None,
        )
    finally:
        executor.stop()
    return 0


def _quiet_log_config() -> dict[str, Any]:
    """uvicorn's logging, its error log held to one of identical records per 10 s
    (`QuietRepeats`); the access log is whole."""
    from uvicorn.config import LOGGING_CONFIG

    config = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["quiet"] = {"()": "server.connections.QuietRepeats"}
    config["handlers"]["default"]["filters"] = ["quiet"]
    return config


def _prepare_tracking(settings: Settings) -> None:
    """The tracking stores of MOFQL_TRACKING made once, before the workers that write to
    them start (docs/tracking.md)."""
    if settings.tracking.strip():
        from mofql.tracking import parse_targets, prepare

        prepare(parse_targets(settings.tracking), settings.tracking_experiment)


def _check_port(host: str, port: int) -> None:
    """A port in use is one line saying how to choose another. uvicorn then binds the port
    itself: with a socket of ours handed to it, every request took 45 ms instead of 2
    (measured; small answers waiting on delayed ACKs, it seems)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as error:
            raise UsageError(
                f"cannot listen on {host}:{port}: {error.strerror or error} (another mofql "
                "serve there?); choose another port with --port or MOFQL_PORT"
            ) from None


def _worker(args: argparse.Namespace) -> int:
    from server.worker.executor import make_executor

    settings = _settings(args, workers=args.workers)
    _check_threads(settings)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    _check_schema(settings)
    if settings.workers < 1:
        raise UsageError("--workers must be at least 1")
    _prepare_tracking(settings)
    executor = make_executor(settings, settings.workers)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    executor.start()
    stop.wait()
    executor.stop()
    return 0


def _db(args: argparse.Namespace) -> int:
    from server.db import Database, current_revision, downgrade, head_revision, upgrade

    settings = _settings(args)
    _check_usable(settings)
    if args.db_command == "upgrade":
        upgrade(settings.database_url, args.revision)
    elif args.db_command == "downgrade":
        downgrade(settings.database_url, args.revision)
    db = Database(settings)
    try:
        current = current_revision(db.engine)
    finally:
        db.dispose()
    print(f"database at revision {current or 'none'} (head {head_revision()})")
    return 0


def _db_backup(args: argparse.Namespace) -> int:
    import shlex

    from sqlalchemy import URL, make_url

    from server.db import backup, sqlite_file

    settings = _settings(args)
    source = sqlite_file(settings.database_url)
    if source is None:
        url = make_url(settings.database_url)
        if url.get_backend_name() != "postgresql":
            raise UsageError(f"db backup copies SQLite files, not {url.get_backend_name()}")
        # pg_dump's own form of the URL, without the password (PGPASSWORD or ~/.pgpass)
        libpq = URL.create(
            "postgresql", url.username, None, url.host, url.port, url.database, url.query
        ).render_as_string()
        command = f"pg_dump --format=custom --file={shlex.quote(args.path)} {shlex.quote(libpq)}"
        raise UsageError(f"db backup copies SQLite files; back up PostgreSQL with {command}")
    target = Path(args.path).resolve()
    if not source.is_file():
        raise UsageError(f"no database file {source} to back up")
    _check_usable(settings)
    if target in (source, *(source.with_name(source.name + end) for end in ("-wal", "-shm"))):
        raise UsageError(f"{target} is the database itself: back it up to another file")
    if target.is_dir():
        raise UsageError(f"{target} is a directory: give the backup's file name")
    if not target.parent.is_dir():
        raise UsageError(f"no directory {target.parent} to write the backup into")
    if target.exists() and not args.force:
        raise UsageError(f"{target} exists: give another path, or --force to replace it")
    backup(source, target)
    print(f"backed up {source} to {target} ({target.stat().st_size} bytes)")
    return 0


def _token(args: argparse.Namespace) -> int:
    from server.db import Database

    settings = _settings(args)
    _check_schema(settings)
    db = Database(settings)
    try:
        return args.token_handler(args, db, settings)
    finally:
        db.dispose()


def _moment(moment: datetime) -> str:
    return f"{moment:%Y-%m-%d %H:%M:%S}"


def _token_create(args: argparse.Namespace, db: Database, settings: Settings) -> int:
    from server.auth import create_token

    token, row = create_token(
        db, args.name, read_only=args.read_only, admin=args.admin, expires_in=args.expires_in
    )
    print(token)
    scope = _scope(row)
    expiry = "never expires" if row.expires_at is None else f"expires {_moment(row.expires_at)} UTC"
    print(f"(shown once: store it now; id {row.pk}, {scope} scope, {expiry})", file=sys.stderr)
    return 0


def _scope(token: ApiToken) -> str:
    return "admin" if token.admin else "read-only" if token.read_only else "full"


def _token_list(args: argparse.Namespace, db: Database, settings: Settings) -> int:
    from server.auth import repository
    from server.models import utcnow

    now = utcnow()
    with db.read() as session:
        tokens, required = repository.all_tokens(session), repository.auth_required(session)
    print("id\tname\tcreated\tscope\texpires\tstate")
    for token in tokens:
        if token.revoked_at is not None:
            state = f"revoked {_moment(token.revoked_at)}"
        elif token.expires_at is not None and token.expires_at <= now:
            state = "expired"
        else:
            state = "valid"
        expires = "never" if token.expires_at is None else _moment(token.expires_at)
        scope = _scope(token)
        print(f"{token.pk}\t{token.name}\t{_moment(token.created_at)}\t{scope}\t{expires}\t{state}")
    print(f"(times in UTC; {_auth_state(required, settings)})", file=sys.stderr)
    return 0


def _token_revoke(args: argparse.Namespace, db: Database, settings: Settings) -> int:
    from server.auth import TokenNotFound, revoke_token

    try:
        token, revoked_before = revoke_token(db, args.token)
    except TokenNotFound as error:
        raise UsageError(str(error)) from None
    if revoked_before is not None:
        print(f"token {token.pk} ({token.name}) was revoked already, at {_moment(revoked_before)}")
    else:
        print(
            f"revoked token {token.pk} ({token.name}): the API refuses it within "
            f"MOFQL_TOKEN_CACHE_SECONDS ({settings.token_cache_seconds:g} s)"
        )
    return 0


def _token_auth(args: argparse.Namespace, db: Database, settings: Settings) -> int:
    from server.auth import auth_required, set_auth

    if args.state is not None:
        set_auth(db, args.state == "on")
    print(_auth_state(auth_required(db), settings))
    return 0


def _auth_state(required: bool, settings: Settings) -> str:
    if required:
        return "auth is on: every /v1 request needs a valid token"
    if settings.token_required:
        return "auth is off in the database, but MOFQL_TOKEN_REQUIRED keeps it on where it is set"
    return "auth is off: /v1 answers anyone who reaches the API"


_UNITS = {
    "d": timedelta(days=1),
    "h": timedelta(hours=1),
    "m": timedelta(minutes=1),
    "s": timedelta(seconds=1),
}


def _duration(text: str) -> timedelta:
    """`--expires-in`: a whole number and a unit, d (days), h, m (minutes) or s: 30d, 12h."""
    match = re.fullmatch(r"([1-9][0-9]{0,5})([dhms])", text)
    if match is None:
        raise argparse.ArgumentTypeError(
            f"takes a duration such as 30d, 12h or 15m (a whole number, then d, h, m or s), "
            f"got {text!r}"
        )
    return int(match[1]) * _UNITS[match[2]]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the service's verbs to the `mofql` command line."""
    database = argparse.ArgumentParser(add_help=False)
    database.add_argument(
        "--database-url", help="default: MOFQL_DATABASE_URL or sqlite:///mofql.db"
    )

    serve = sub.add_parser("serve", parents=[database], help="run the API and its workers")
    serve.add_argument("--host", help="default: MOFQL_HOST or 127.0.0.1")
    serve.add_argument("--port", type=int, help="default: MOFQL_PORT or 8000")
    serve.add_argument(
        "--workers", type=int, help="training processes (default: MOFQL_WORKERS or 2)"
    )
    serve.add_argument(
        "--no-upgrade",
        action="store_true",
        help="do not apply migrations first (refuse a schema not at head)",
    )
    serve.add_argument(
        "--no-access-log",
        action="store_true",
        help="do not log each request (startup, errors and workers still log)",
    )
    serve.set_defaults(handler=_serve)

    worker = sub.add_parser("worker", parents=[database], help="run training workers only")
    worker.add_argument("--workers", type=int, help="processes (default: MOFQL_WORKERS or 2)")
    worker.set_defaults(handler=_worker)

    db = sub.add_parser("db", help="the database schema (Alembic migrations)")
    db_sub = db.add_subparsers(dest="db_command", required=True)
    upgrade = db_sub.add_parser("upgrade", parents=[database], help="apply migrations")
    upgrade.add_argument("revision", nargs="?", default="head")
    downgrade = db_sub.add_parser("downgrade", parents=[database], help="revert migrations")
    downgrade.add_argument("revision", help="e.g. -1 or base")
    db_sub.add_parser("current", parents=[database], help="show the schema revision")
    db.set_defaults(handler=_db)
    backup = db_sub.add_parser(
        "backup", parents=[database], help="copy the SQLite database, also while it is served"
    )
    backup.add_argument("path", help="the new file")
    backup.add_argument("--force", action="store_true", help="replace PATH if it exists")
    backup.set_defaults(handler=_db_backup)

    token = sub.add_parser("token", help="API bearer tokens")
    token_sub = token.add_subparsers(dest="token_command", required=True)
    create = token_sub.add_parser(
        "create", parents=[database], help="make a token, print it; turns auth on"
    )
    create.add_argument("--name", default="default", help="a label for the token")
    scope = create.add_mutually_exclusive_group()
    scope.add_argument(
        "--read-only",
        action="store_true",
        help="reads every job and sweep: GET requests and policy queries (act, rollout) "
        "only; writes answer 403",
    )
    scope.add_argument(
        "--admin",
        action="store_true",
        help="sees and manages every token's jobs and sweeps (without it, a token sees only "
        "its own)",
    )
    create.add_argument(
        "--expires-in",
        type=_duration,
        metavar="DURATION",
        help="the token expires after this long: 30d, 12h, 15m, 30s (default: never)",
    )
    create.set_defaults(token_handler=_token_create)
    listing = token_sub.add_parser(
        "list", parents=[database], help="list tokens (not their secrets)"
    )
    listing.set_defaults(token_handler=_token_list)
    revoke = token_sub.add_parser(
        "revoke", parents=[database], help="refuse a token from now on (its row stays)"
    )
    revoke.add_argument("token", metavar="NAME_OR_ID", help="its id (see token list) or name")
    revoke.set_defaults(token_handler=_token_revoke)
    auth = token_sub.add_parser(
        "auth", parents=[database], help="show, or turn on or off, the token requirement"
    )
    auth.add_argument("state", nargs="?", choices=("on", "off"), help="default: show it")
    auth.set_defaults(token_handler=_token_auth)
    token.set_defaults(handler=_token)
