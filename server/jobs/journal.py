"""The service log's line for each event of a job: submitted, claimed, succeeded, failed,
cancelled (and queued again, when an attempt ends without finishing it), at INFO, one line
each, written once the change is committed.

A name is the user's text, so it is written as a Python string literal (`'first\\x1b[2J'`):
no name can end a line early or reach the terminal the log is read on as a control
sequence; an error is written the same way."""

from __future__ import annotations

import logging

log = logging.getLogger("server.jobs")


def job_event(job_id: str, event: str, name: str | None, error: str | None = None) -> None:
    """`job <id> <event>, name '<name>'`, and the error when there is one (`event` is the
    service's own text)."""
    said = "" if error is None else f", error {error!r}"
    log.info("job %s %s, name %r%s", job_id, event, name, said)


def sweep_event(sweep_id: str, event: str, name: str | None, jobs: int) -> None:
    """`sweep <id> <event>, name '<name>', <jobs> jobs`: one line for all of its jobs."""
    log.info("sweep %s %s, name %r, %d jobs", sweep_id, event, name, jobs)
