"""The mofql training service: a FastAPI app over SQLAlchemy, with worker processes.

`create_app(settings)` builds the API; `server.worker` runs training jobs; the schema is
owned by the Alembic migrations in `server/migrations/`.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from server.app import create_app
    from server.settings import Settings

__all__ = ["Settings", "create_app"]

# imported at first use: the `mofql` command reads server.cli for its verbs' names and help,
# and that must not load FastAPI and SQLAlchemy
_HOMES = {"create_app": "server.app", "Settings": "server.settings"}


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'server' has no attribute {name!r}")
    return getattr(import_module(_HOMES[name]), name)
