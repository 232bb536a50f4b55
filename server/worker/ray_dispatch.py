"""The Ray dispatcher: one long-lived process that claims jobs from the database and runs
each as a Ray task (never the API's request handlers).

A task is `JobRunner.run_claimed`: the same training code as a local worker, holding the
job by the lease the dispatcher took for it (a worker id of its own), renewing it, writing
metrics and checkpoints, and reading the cancel flag, so a cancel reaches the running task
within an episode. While a task is in flight the dispatcher renews that lease too (a task
may wait for a Ray worker to start).

The database row stays the truth: a task whose worker or node died stops renewing its
lease; the dispatcher, told by Ray that the task failed, expires that
lease at once (otherwise it expires by itself) and the job is claimed again and resumed
from its last checkpoint. Ray's own task retries are off: resumption is the database's.

`ray` is the optional `ray` extra; nothing else in the service imports it."""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import socket
import threading
import time
from typing import Any

from server import storage
from server.db import Database
from server.settings import Settings
from server.worker import repository as workers
from server.worker.runner import JobRunner, new_worker_id

log = logging.getLogger("server.worker")


def run_task(settings_values: dict[str, Any], job_pk: int, worker_id: str) -> None:
    """The body of one Ray task: train the claimed job `job_pk` as `worker_id`."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    JobRunner(Settings(**settings_values), worker_id=worker_id).run_claimed(job_pk)


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise RuntimeError("MOFQL_EXECUTOR=ray needs Ray: pip install 'mofql[ray]'") from None
    return ray


class Dispatcher:
    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.id = new_worker_id("dispatcher-")
        self.db = Database(settings)
        self.gate = storage.Gate(settings)  # shut while the storage cannot take a job

    def serve_forever(self, stop: threading.Event) -> None:
        ray = _ray()
        self.db.check_schema()
        ray.init(
            address=self.settings.ray_address,
            include_dashboard=False,
            namespace="mofql",
            log_to_driver=False,
        )
        threads = self.settings.worker_threads
        task = ray.remote(max_retries=0, num_cpus=threads)(run_task)
        capacity = self.settings.ray_max_inflight or max(
            1, int(ray.cluster_resources().get("CPU", 1)) // threads
        )
        self.db.transaction(
            lambda s: workers.register(s, self.id, socket.gethostname(), os.getpid())
        )
        log.info("dispatcher %s ready: up to %d Ray tasks at once", self.id, capacity)
        running: dict[Any, tuple[int, str]] = {}  # task ref -> (job pk, lease owner)
        last_beat = 0.0
        try:
            while not stop.is_set():
                try:
                    if time.monotonic() - last_beat > min(1.0, self.settings.lease_seconds / 3):
                        self.db.transaction(lambda s: self._beat(s, running))
                        last_beat = time.monotonic()
                    self._collect(ray, running)
                    while len(running) < capacity and not stop.is_set():
                        if self.gate.closed() is not None:
                            break
                        owner = f"{self.id}-task-{os.urandom(4).hex()}"
                        job = self.db.transaction(
                            functools.partial(
                                workers.claim,
                                worker_id=owner,
                                lease_seconds=self.settings.lease_seconds,
                            )
                        )
                        if job is None:
                            break
                        running[task.remote(self.settings.model_dump(), job.pk, owner)] = (
                            job.pk,
                            owner,
                        )
                        log.info("job %s runs as a Ray task (%s)", job.id, owner)
                except Exception as error:  # a claim or a beat the storage refused
                    if (reason := storage.fault(error)) is None:
                        raise
                    self.gate.pause(reason)
                stop.wait(self.settings.poll_seconds)
        finally:
            with contextlib.suppress(Exception):  # the storage may be what stops it
                self.db.transaction(lambda s: workers.stopped(s, self.id))
            self.db.dispose()
            ray.shutdown()

    def _beat(self, session: Any, running: dict[Any, tuple[int, str]]) -> None:
        """The dispatcher's heartbeat, and the leases of its tasks' jobs: a task may wait
        for a Ray worker (and its imports) longer than a lease, and holds the job from
        the moment it is submitted. A task that dies is reported by Ray (`_collect`)."""
        workers.heartbeat(session, self.id, None)
        for job_pk, owner in running.values():
            workers.renew_lease(session, job_pk, owner, self.settings.lease_seconds)

    def _collect(self, ray: Any, running: dict[Any, tuple[int, str]]) -> None:
        """Forget finished tasks; a task that failed has its job's lease expired now."""
        if not running:
            return
        done, _ = ray.wait(list(running), num_returns=len(running), timeout=0)
        for ref in done:
            job_pk, owner = running.pop(ref)
            try:
                ray.get(ref)
            except Exception as error:  # the task's worker or node died, or it raised
                log.warning(
                    "Ray task of job %d ended badly (%s); it will resume",
                    job_pk,
                    type(error).__name__,
                )
                self.db.transaction(
                    functools.partial(workers.expire_lease, job_pk=job_pk, owner=owner)
                )
