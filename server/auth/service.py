"""Tokens: making, revoking and checking them, and the switch that turns auth on and off.

A token is random, shown once, and stored as its SHA-256 (it carries 256 bits, so a fast
hash is enough). Auth is on while the database's switch says so (every `create_token` sets
it; only `set_auth(db, False)` clears it) or while `MOFQL_TOKEN_REQUIRED` is set. The API
checks a request against an in-memory copy of every token and of the switch, reloaded at
most every `token_cache_seconds`: a revoked token is refused within that time, an expired
one at once (its expiry is compared with the clock on each request).

Ownership: a job, a sweep and an idempotency key belong to the token that made them. A
full-scope token sees and manages its own only (`TokenIdentity.owns`; anything else is a 404,
as if it did not exist); an admin token sees and manages all; a read-only token reads all
and writes nothing; while auth is off every request sees all."""

from __future__ import annotations

import hashlib
import re
import secrets
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy.orm import Session

from server.auth import repository
from server.db import Database
from server.models import ApiToken, utcnow
from server.problems import Problem

PREFIX = "mofql_"


@dataclass(frozen=True)
class TokenIdentity:
    """Who a /v1 request is: the token that authenticated it (`pk`, `name`, its scope), or
    nobody (`pk` and `name` None) while auth is off."""

    pk: int | None
    name: str | None
    read_only: bool
    admin: bool = False

    @property
    def sees_all(self) -> bool:
        """Every job and sweep is this request's: auth is off, or the token is an admin
        (reads and manages all) or read-only (reads all; `is_write` keeps it from the rest)."""
        return self.pk is None or self.admin or self.read_only

    def owns(self, owner: int | None) -> bool:
        """The rule of ownership: may this request see and act on a job or sweep made by
        the token `owner` (`jobs.token_pk`, `sweeps.token_pk`; None: made while auth was
        off, or before tokens were recorded, or by a token since deleted)? Only the admin
        and read-only scopes, and auth off, see those. `server.auth.repository.owned` is
        the same rule as a SQL condition."""
        return self.sees_all or (owner is not None and owner == self.pk)


ANONYMOUS = TokenIdentity(pk=None, name=None, read_only=False)

_READS = frozenset({"GET", "HEAD", "OPTIONS"})


def is_write(method: str, path: str, prefix: str = "/v1") -> bool:
    """The rule of the read-only scope. GET, HEAD and OPTIONS read, and so does a POST under
    `/v1/policies/` (act and rollout compute an answer from a stored policy and store
    nothing); every other request writes: `POST /v1/jobs`, `POST /v1/sweeps`, a cancel, and
    any PUT, PATCH or DELETE."""
    if method in _READS:
        return False
    return not (method == "POST" and path.startswith(prefix + "/policies/"))


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def create_token(
    db: Database,
    name: str,
    *,
    read_only: bool = False,
    admin: bool = False,
    expires_in: timedelta | None = None,
) -> tuple[str, ApiToken]:
    """A new token (in clear, to show once) and its row; creating one turns auth on. Its
    scope is full (its own jobs and sweeps), `read_only` or `admin`, not both."""
    if read_only and admin:
        raise ValueError("a token is read-only or admin, not both")
    token = PREFIX + secrets.token_urlsafe(32)
    expires_at = None if expires_in is None else utcnow() + expires_in

    def work(session: Session) -> ApiToken:
        row = repository.add(session, name, hash_token(token), read_only, admin, expires_at)
        repository.set_auth_required(session, True)
        return row

    return token, db.transaction(work)


class TokenNotFound(LookupError):
    """No token, or more than one, answers to the name or id given; the message says which."""


def revoke_token(db: Database, name_or_id: str) -> tuple[ApiToken, datetime | None]:
    """Mark a token revoked (its row stays): the token of that id (a number, as `mofql token
    list` shows it), else the one unrevoked token of that name. Returns the token and, if
    it was revoked already (then it is left as it was), when."""

    def work(session: Session) -> tuple[ApiToken, datetime | None]:
        is_id = re.fullmatch("[0-9]{1,18}", name_or_id) is not None
        by_id = repository.get(session, int(name_or_id)) if is_id else None
        candidates = [by_id] if by_id is not None else repository.named(session, name_or_id)
        if not candidates:
            raise TokenNotFound(
                f"no token with the id or name {name_or_id!r} (see `mofql token list`)"
            )
        unrevoked = [token for token in candidates if token.revoked_at is None]
        if len(unrevoked) > 1:
            ids = ", ".join(str(token.pk) for token in unrevoked)
            raise TokenNotFound(
                f"{len(unrevoked)} tokens are named {name_or_id!r} (ids {ids}): "
                "revoke one by its id"
            )
        if not unrevoked:
            return candidates[-1], candidates[-1].revoked_at
        unrevoked[0].revoked_at = utcnow()
        return unrevoked[0], None

    return db.transaction(work)


def set_auth(db: Database, required: bool) -> None:
    db.transaction(lambda session: repository.set_auth_required(session, required))


def auth_required(db: Database) -> bool:
    with db.read() as session:
        return repository.auth_required(session)


def _unauthorized(detail: str, invalid_token: bool = False) -> Problem:
    challenge = 'Bearer realm="mofql"' + (', error="invalid_token"' if invalid_token else "")
    return Problem(
        401,
        "Unauthorized",
        detail,
        "urn:mofql:unauthorized",
        headers={"WWW-Authenticate": challenge},
    )


def forbidden(identity: TokenIdentity, method: str, path: str) -> Problem:
    return Problem(
        403,
        "Forbidden",
        f"the token {identity.name!r} has the read-only scope: {method} {path} is a write "
        "(a read-only token may make GET requests and the policy queries act and rollout)",
        "urn:mofql:forbidden",
    )


@dataclass(frozen=True)
class _Known:
    identity: TokenIdentity
    expires_at: float | None  # seconds since the epoch
    revoked: bool


@dataclass(frozen=True)
class Tokens:
    """What the API knows of auth at one moment: whether it is on, and every token."""

    required: bool
    by_hash: dict[str, _Known]

    def identify(self, authorization: str | None, now: float) -> TokenIdentity:
        """Who `authorization` (the header, or None) is at `now` (epoch seconds); raise a
        401 problem when auth is on and it carries no valid token."""
        if not self.required:
            return ANONYMOUS
        if not authorization:
            raise _unauthorized("this route needs a bearer token")
        scheme, _, token = authorization.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise _unauthorized("the Authorization header must be 'Bearer <token>'")
        # a dict lookup by the hash tells nothing by its timing: a caller picks the token,
        # not its SHA-256, and learns nothing of the stored hashes from how long it takes
        known = self.by_hash.get(hash_token(token.strip()))
        if known is None:
            raise _unauthorized("the bearer token is not valid", invalid_token=True)
        if known.revoked:
            raise _unauthorized("the bearer token was revoked", invalid_token=True)
        if known.expires_at is not None and now >= known.expires_at:
            moment = datetime.fromtimestamp(known.expires_at, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
            raise _unauthorized(f"the bearer token expired at {moment}", invalid_token=True)
        return known.identity


def _load(db: Database, required: bool) -> Tokens:
    with db.read() as session:
        on = required or repository.auth_required(session)
        rows = repository.all_tokens(session)
    return Tokens(
        required=on,
        by_hash={
            row.token_hash: _Known(
                TokenIdentity(row.pk, row.name, row.read_only, row.admin),
                None if row.expires_at is None else row.expires_at.replace(tzinfo=UTC).timestamp(),
                row.revoked_at is not None,
            )
            for row in rows
        },
    )


class TokenCache:
    """The API's copy of `Tokens`, trusted for `ttl` seconds; `required` is
    `MOFQL_TOKEN_REQUIRED`, which keeps auth on whatever the database's switch says."""

    def __init__(self, db: Database, ttl: float, required: bool) -> None:
        self.db, self.ttl, self.required = db, ttl, required
        self._tokens = Tokens(required=True, by_hash={})
        self._loaded = -float("inf")
        self._lock = threading.Lock()

    def cached(self) -> Tokens | None:
        """The copy while it is still trusted, else None (no database read)."""
        return self._tokens if time.monotonic() - self._loaded <= self.ttl else None

    def current(self) -> Tokens:
        """The copy, reloaded from the database first when it is stale."""
        if time.monotonic() - self._loaded > self.ttl:
            with self._lock:
                if time.monotonic() - self._loaded > self.ttl:
                    self._tokens = _load(self.db, self.required)
                    self._loaded = time.monotonic()
        return self._tokens
