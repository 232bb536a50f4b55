"""Retention: with `MOFQL_RETENTION_DAYS` set, the API process deletes the finished jobs
(succeeded, failed, cancelled) that finished longer ago than that, as `DELETE
/v1/jobs/{id}` would, and a sweep once its last job has gone.

It runs in the API process rather than in a worker so that the policies it deletes also
leave the API's in-memory cache at once (`forget`), and so that it runs whatever executes
the jobs (local workers, Ray, or workers on other machines). Several API processes on one
database each delete the same rows; a row is deleted once."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from datetime import timedelta

from server.db import Database
from server.jobs import service
from server.settings import Settings

log = logging.getLogger("server.retention")
PERIOD_SECONDS = 60.0  # how often it looks, at most (half the retention, if shorter)


class Retention:
    """A thread that deletes the expired jobs, one a transaction, at start-up and then
    every min(60 s, retention / 2); nothing when `settings.retention_days` is unset. It
    stops between two jobs."""

    def __init__(self, db: Database, settings: Settings, forget: Callable[[str], None]) -> None:
        self.db, self.forget = db, forget
        days = settings.retention_days
        self.older_than = None if days is None else timedelta(days=days)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._keep, daemon=True, name="retention")

    def _keep(self) -> None:
        assert self.older_than is not None
        period = min(PERIOD_SECONDS, self.older_than.total_seconds() / 2)
        deleted = 0
        while not self._done.is_set():
            try:
                job_id = service.delete_expired(self.db, self.older_than)
            except Exception:  # a database hiccup: the next round tries again
                log.warning("could not delete the expired jobs", exc_info=True)
                job_id = None
            if job_id is not None:
                self.forget(job_id)
                deleted += 1
                continue
            if deleted:
                log.info("deleted %d jobs finished more than %s ago", deleted, self.older_than)
                deleted = 0
            self._done.wait(period)

    def start(self) -> None:
        if self.older_than is not None:
            self._thread.start()

    def stop(self) -> None:
        self._done.set()
        if self._thread.is_alive():
            self._thread.join()
