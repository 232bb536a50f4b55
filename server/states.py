"""The job state machine, in one place: `queued -> running -> succeeded | failed | cancelled`.

A running job may also go back to queued (its worker stopped, or a try failed, and it will
resume from its checkpoint). The finished states are final, except that a user may resume a
cancelled or failed job (`POST /v1/jobs/{id}/resume`): it goes back to queued and continues
from its last checkpoint. Every status change in the repository is a conditional update
whose allowed sources come from `SOURCES`; the one other write of `status` is a claim,
which takes a queued job (queued -> running) or re-leases a running one whose worker's
lease expired (running stays running).
"""

from __future__ import annotations

from enum import StrEnum


class JobStatus(StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


TRANSITIONS: dict[JobStatus, frozenset[JobStatus]] = {
    JobStatus.queued: frozenset({JobStatus.running, JobStatus.cancelled, JobStatus.failed}),
    JobStatus.running: frozenset(
        {JobStatus.queued, JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled}
    ),
    JobStatus.succeeded: frozenset(),
    JobStatus.failed: frozenset({JobStatus.queued}),  # resumed
    JobStatus.cancelled: frozenset({JobStatus.queued}),  # resumed
}

# the states a job ends in: no worker holds it, and only a user's resume moves it on
TERMINAL = frozenset({JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled})
# the finished states a job may be resumed from
RESUMABLE = frozenset(s for s in TERMINAL if JobStatus.queued in TRANSITIONS[s])

# the states a job may be in to move to each state
SOURCES: dict[JobStatus, tuple[str, ...]] = {
    target: tuple(sorted(s.value for s, targets in TRANSITIONS.items() if target in targets))
    for target in JobStatus
}
