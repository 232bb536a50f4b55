"""One worker: claim a job, train it with `mofql.train.run`, write everything back.

The database row is the truth about a job. A worker holds a job by its lease, which every
write renews; a worker that dies stops renewing, and once the lease has expired another
worker claims the job and resumes it from its last checkpoint. Metrics written after that
checkpoint are dropped when the job resumes and written again by the resumed run, which is
deterministic (per-episode seeding in the core), so no metric is lost or written twice.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import threading
import time
import traceback
import uuid
from collections.abc import Iterator
from typing import Any

import sqlalchemy.exc

from mofql.config import TrainConfig
from mofql.quality.stored import evaluate_policy
from mofql.tracking import TrackedRun, Tracking, parse_targets
from mofql.train import Checkpoint, EpisodeMetrics, Reporter, Reporters, run
from server import storage
from server.db import Database
from server.jobs import repository as jobs
from server.jobs.journal import job_event
from server.jobs.service import job_curve
from server.models import EpisodeMetric, Job
from server.policies import repository as policies
from server.settings import Settings
from server.states import JobStatus
from server.worker import repository as workers

log = logging.getLogger("server.worker")
FLUSH_SECONDS = 0.2  # how often a running job writes its metrics (it reads its cancel flag
# after every episode, so a cancelled job stops within one episode)
CATCH_UP_PAGE = 1000  # episodes read at a time for a tracking target that lacks them


def metric_row(metrics: EpisodeMetrics) -> dict[str, Any]:
    ep, et, eo = metrics.episode_return
    return {
        "episode": metrics.episode,
        "steps": metrics.steps,
        "global_hypervolume": metrics.global_hypervolume,
        "outcome": metrics.outcome,
        "return_ep": ep,
        "return_et": et,
        "return_eo": eo,
        "probe": metrics.probe,
    }


def stored_episode(row: EpisodeMetric) -> EpisodeMetrics:
    """An episode's metrics as the database keeps them (`metric_row`'s inverse)."""
    episode_return = (row.return_ep, row.return_et, row.return_eo)
    return EpisodeMetrics(
        row.episode, row.steps, row.global_hypervolume, row.outcome, episode_return, row.probe
    )


def stored_message(error: BaseException) -> str:
    """What a job's row says of the error that ended its attempt: its type and message, of
    a database error the driver's own (the statement and its parameters stay in the log)."""
    if isinstance(error, sqlalchemy.exc.StatementError) and error.orig is not None:
        return f"database error: {type(error.orig).__name__}: {error.orig}"
    return f"{type(error).__name__}: {error}"


def warm_up(threads: int = 1) -> None:
    """Run every compiled kernel a job runs once, on a tiny job, so that a worker's first job
    does not wait for them: a few episodes of the defaults with probes and evaluation starts,
    the policy saved, its front and its harness evaluation (as `JobRunner._train` does).
    About a second with numba's on-disk cache, one to four minutes after an install
    (depending on the machine and its load)."""
    config = TrainConfig(episodes=2, max_steps=5, probe_every=1, probe_starts=1, eval_starts=1)
    policy = run(config, threads=threads).policy
    policy.to_bytes()
    policy.front_at()
    evaluate_policy(policy, starts=1)


class DatabaseReporter(Reporter):
    """Writes a running job's metrics and progress, renews its lease, saves checkpoints and
    reads its cancel flag; asks the run to stop on cancel or on worker shutdown."""

    def __init__(
        self, db: Database, settings: Settings, job: Job, worker_id: str, stop: threading.Event
    ) -> None:
        self.checkpoint_every = settings.checkpoint_every
        self.db, self.settings, self.job_pk, self.worker_id = db, settings, job.pk, worker_id
        self.stop = stop
        self.pending: list[dict[str, Any]] = []
        self.pending_steps = 0
        self.cancel = False
        self.last_flush = time.perf_counter()

    def write(self, session) -> None:
        """Write what is pending in `session`'s transaction; call `written` after commit."""
        self.cancel = workers.record_episodes(
            session,
            self.job_pk,
            self.worker_id,
            self.settings.lease_seconds,
            self.pending,
            self.pending_steps,
            time.perf_counter() - self.last_flush,
        )
        workers.heartbeat(session, self.worker_id, self.job_pk)

    def written(self) -> None:
        self.pending, self.pending_steps, self.last_flush = [], 0, time.perf_counter()

    def commit(self, more=None) -> None:
        """Write what is pending, and `more(session)` in the same transaction."""

        def work(session) -> None:
            self.write(session)
            if more is not None:
                more(session)

        self.db.transaction(work)
        self.written()

    def episode(self, metrics: EpisodeMetrics) -> None:
        self.pending.append(metric_row(metrics))
        self.pending_steps += metrics.steps
        if time.perf_counter() - self.last_flush >= FLUSH_SECONDS:
            self.commit()

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        data = checkpoint.to_bytes()
        self.commit(
            lambda s: workers.save_checkpoint(s, self.job_pk, checkpoint.episodes_done, data)
        )

    def should_stop(self) -> bool:
        if self.pending and not self.cancel:  # not written (and read) after this episode
            with self.db.read() as session:  # one row, and no lock on SQLite
                self.cancel = workers.cancel_requested(session, self.job_pk)
        return self.cancel or self.stop.is_set()


class LeaseKeeper:
    """Renews a job's lease from a thread every third of the lease time, so the lease holds
    however long one episode (or the first one's compilation) takes: the episode kernel
    releases the GIL. Stops when the worker loses the lease or the job ends."""

    def __init__(self, db: Database, settings: Settings, job_pk: int, worker_id: str) -> None:
        self.db, self.settings, self.job_pk, self.worker_id = db, settings, job_pk, worker_id
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._keep, daemon=True, name="lease-keeper")

    def _keep(self) -> None:
        period = self.settings.lease_seconds / 3
        while not self._done.wait(period):
            try:
                held = self.db.transaction(
                    lambda s: workers.renew_lease(
                        s, self.job_pk, self.worker_id, self.settings.lease_seconds
                    )
                )
            except Exception:  # a database hiccup: the next renewal (or write) tries again
                log.warning("could not renew the lease of job %d", self.job_pk, exc_info=True)
                continue
            if not held:
                return

    def __enter__(self) -> LeaseKeeper:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._done.set()
        self._thread.join()


def new_worker_id(kind: str = "") -> str:
    """A worker id unique across machines and time: host, pid, a random part."""
    return f"{kind}{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


class JobRunner:
    """The loop of one worker process."""

    def __init__(
        self,
        settings: Settings,
        stop: threading.Event | None = None,
        worker_id: str | None = None,
    ) -> None:
        self.settings = settings
        self.stop = stop or threading.Event()
        self.worker_id = worker_id or new_worker_id()
        self.db = Database(settings)
        self.gate = storage.Gate(settings)  # shut while the storage cannot take a job

    def run_claimed(self, job_pk: int) -> None:
        """Run one job already claimed for this runner's worker id (how a task of a
        distributed executor runs): the same code path as a claim of its own."""
        self.db.transaction(
            lambda s: workers.register(s, self.worker_id, socket.gethostname(), os.getpid())
        )
        try:
            job = self.db.transaction(lambda s: jobs.get_job_by_pk(s, job_pk))
            if job is not None and job.lease_owner == self.worker_id:
                self._run_held(job)
        finally:
            self.db.transaction(lambda s: workers.stopped(s, self.worker_id))
            self.db.dispose()

    def serve_forever(self) -> None:
        self.db.check_schema()
        self.db.transaction(
            lambda s: workers.register(
                s, self.worker_id, socket.gethostname(), os.getpid(), ready=False
            )
        )
        log.info(
            "worker %s warming up (loading, or after an install compiling, the kernels)",
            self.worker_id,
        )
        try:
            began = time.perf_counter()
            with self._beating():
                warm_up(self.settings.worker_threads)
            self.db.transaction(lambda s: workers.ready(s, self.worker_id))
            log.info(
                "worker %s ready (warmed up in %.1f s)", self.worker_id, time.perf_counter() - began
            )
            last_beat = time.monotonic()
            while not self.stop.is_set():
                try:
                    if self.gate.closed() is None and self.run_one():
                        continue
                    if time.monotonic() - last_beat > 1.0:
                        self.db.transaction(lambda s: workers.heartbeat(s, self.worker_id, None))
                        last_beat = time.monotonic()
                except Exception as error:  # a claim or a heartbeat the storage refused
                    if (reason := storage.fault(error)) is None:
                        raise
                    self.gate.pause(reason)
                self.stop.wait(self.settings.poll_seconds)
        finally:
            with contextlib.suppress(Exception):  # the storage may be what stops it
                self.db.transaction(lambda s: workers.stopped(s, self.worker_id))
            self.db.dispose()

    @contextlib.contextmanager
    def _beating(self) -> Iterator[None]:
        """Heartbeats from a thread meanwhile (a cold compilation takes minutes)."""
        done = threading.Event()

        def beat() -> None:
            while not done.wait(1.0):
                try:
                    self.db.transaction(lambda s: workers.heartbeat(s, self.worker_id, None))
                except Exception:  # a database hiccup: the next beat tries again
                    log.warning("could not write the heartbeat of %s", self.worker_id)

        thread = threading.Thread(target=beat, daemon=True, name="warm-up-heartbeat")
        thread.start()
        try:
            yield
        finally:
            done.set()
            thread.join()

    def run_one(self) -> bool:
        """Claim and run one job; False when there was none."""
        job = self.db.transaction(
            lambda s: workers.claim(s, self.worker_id, self.settings.lease_seconds)
        )
        if job is None:
            return False
        self._run_held(job)
        return True

    def _run_held(self, job: Job) -> None:
        job_event(job.id, f"claimed by worker {self.worker_id} (attempt {job.attempts})", job.name)
        try:
            self._run(job)
        except workers.LeaseLost:
            log.warning("worker %s lost the lease of job %s", self.worker_id, job.id)

    def _finish(self, job: Job, target: JobStatus, error: str | None = None) -> None:
        """End the job in `target`: cancelled, failed, or queued again after a failed try."""
        self.db.transaction(lambda s: workers.finish(s, job.pk, self.worker_id, target, error))
        event = "failed this attempt, queued again" if target == JobStatus.queued else target
        job_event(job.id, event, job.name, error)

    def _run(self, job: Job) -> None:
        if job.cancel_requested:  # cancelled while its last worker was dead
            self._finish(job, JobStatus.cancelled)
            return
        tries = job.attempts - job.resumed_after_attempts  # this one included
        if tries > self.settings.max_attempts:
            last = job.error or "its worker stopped without a trace"
            self._finish(job, JobStatus.failed, f"gave up after {tries - 1} attempts: {last}")
            return
        try:
            with LeaseKeeper(self.db, self.settings, job.pk, self.worker_id):
                self._train(job)
        except workers.LeaseLost:
            raise
        except Exception as error:
            if (reason := storage.fault(error)) is not None:
                self.gate.pause(reason)
                self._hand_back(job, reason)
                return
            log.error("job %s failed: %s", job.id, traceback.format_exc())
            message = stored_message(error)
            final = tries >= self.settings.max_attempts
            self._finish(job, JobStatus.failed if final else JobStatus.queued, message)
        else:
            self.gate.clear()

    def _hand_back(self, job: Job, reason: str) -> None:
        """Queue the job again without counting this attempt, as soon as the storage takes
        the write (retried every few seconds: only this worker's lease holds it meanwhile;
        should the lease expire first, the worker that claims it counts an attempt)."""
        log.warning("job %s handed back, this attempt not counted: %s", job.id, reason)
        message = f"paused: {reason}"
        delay = 0.5
        while True:
            try:
                self.db.transaction(
                    lambda s: workers.finish(
                        s, job.pk, self.worker_id, JobStatus.queued, message, counted=False
                    )
                )
                return
            except workers.LeaseLost:
                return
            except Exception as error:
                if storage.fault(error) is None:
                    raise
            if self.stop.wait(delay):
                return  # shutting down: the lease expires and the job is claimed again
            delay = min(2 * delay, 5.0)

    def _train(self, job: Job) -> None:
        config = TrainConfig.from_stored(job.config)
        stored = self.db.transaction(lambda s: jobs.latest_checkpoint(s, job.pk))
        resume = None if stored is None else Checkpoint.from_bytes(stored.data)
        first = 0 if resume is None else resume.episodes_done
        self.db.transaction(lambda s: workers.begin_attempt(s, job, self.worker_id, first))
        reporter = DatabaseReporter(self.db, self.settings, job, self.worker_id, self.stop)
        tracking = self._tracking(job, config)  # None: MOFQL_TRACKING is unset
        try:
            if tracking is not None:
                self._catch_up(job, tracking, first)
            self._train_reported(job, config, resume, reporter, tracking)
        except workers.LeaseLost:
            if tracking is not None:
                tracking.end(None)  # the job, and its run, are another worker's now
            raise
        except BaseException:
            if tracking is not None:
                tracking.end("FAILED")  # until an attempt that resumes the job opens it again
            raise

    def _tracking(self, job: Job, config: TrainConfig) -> Tracking | None:
        """The job's tracking on `MOFQL_TRACKING`'s targets (docs/tracking.md): a run named
        by the job, tagged with its id, which an attempt that resumes the job continues."""
        targets = parse_targets(self.settings.tracking)
        if not targets:
            return None
        run = TrackedRun(job.name or job.id, self.settings.tracking_experiment, job.id)
        return Tracking(targets, config, run)

    def _catch_up(self, job: Job, tracking: Tracking, first: int) -> None:
        """Give the tracking the episodes before the checkpoint that a target lacks (an
        earlier attempt died before its last writes reached it, or its store was down), from
        the database, which holds them all; the run from the checkpoint on replays the rest."""
        start = tracking.logged
        while start < first:
            with self.db.read() as session:
                rows = jobs.metrics(session, job.pk, start, min(CATCH_UP_PAGE, first - start))
            if not rows:
                return
            for row in rows:
                tracking.episode(stored_episode(row))
            start = rows[-1].episode + 1

    def _train_reported(
        self,
        job: Job,
        config: TrainConfig,
        resume: Checkpoint | None,
        reporter: DatabaseReporter,
        tracking: Tracking | None,
    ) -> None:
        both = reporter if tracking is None else Reporters(reporter, tracking)
        result = run(config, both, resume, threads=self.settings.worker_threads)
        if result.stopped:
            # cancelled (kept, to be resumed or downloaded), or this worker is shutting down
            # (handed back): either way checkpointed where it stopped, in the transaction
            # that writes its last metrics, so a resume redoes no episode
            target = JobStatus.cancelled if reporter.cancel else JobStatus.queued
            done = Checkpoint(
                config,
                result.episodes_done,
                (0 if resume is None else resume.total_steps) + result.steps,
                result.policy.tables,
            )
            data = done.to_bytes()

            def stop(session) -> None:
                workers.save_checkpoint(session, job.pk, done.episodes_done, data)
                workers.finish(session, job.pk, self.worker_id, target)

            reporter.commit(stop)
            event = "cancelled" if reporter.cancel else "stopped with its worker, queued again"
            job_event(job.id, event, job.name)
            if tracking is not None:  # a job handed back stays open, to be resumed
                tracking.end("KILLED" if reporter.cancel else None)
        else:
            policy = result.policy
            data = policy.to_bytes()
            front = policy.front_at()  # at its default start state
            shape = (policy.n_rules, config.n_actions, config.n_rays)
            # measured before the transaction that records success, stored in it: a job is
            # never succeeded without its evaluation (the lease keeper holds the job meanwhile)
            evaluation = evaluate_policy(policy)
            if tracking is not None:
                # finished before the job is: a run whose job succeeded has its artifacts
                # (and a resumed attempt that finishes it again logs the same ones)
                reporter.commit()  # the last episodes, which the curve is drawn from
                tracking.finish(data, lambda: self._curve(job))

            def succeed(session) -> None:
                policies.store_policy(
                    session,
                    job.pk,
                    data,
                    (policy.tables.points, policy.tables.counts),
                    front,
                    shape,
                )
                jobs.store_evaluation(session, job.pk, evaluation)
                workers.finish(session, job.pk, self.worker_id, JobStatus.succeeded)

            reporter.commit(succeed)
            job_event(job.id, "succeeded", job.name)

    def _curve(self, job: Job) -> tuple:
        """The arguments of `mofql.plots.curve_figure` that draw the job's curve.png, from
        all its episodes (those of earlier attempts too)."""
        points = self.settings.curve_points
        with self.db.read() as session:
            return job_curve(session, job, points).figure_arguments()
