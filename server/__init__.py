"""The mofql training service: a FastAPI app over SQLAlchemy, with worker processes.

`create_app(settings)` builds the API; `server.worker` runs training jobs; the schema is
owned by the Alembic migrations in `migrations/`.
"""

from server.app import create_app
from server.settings import Settings

__all__ = ["Settings", "create_app"]
