"""Executors: what runs the jobs, behind one interface (`start()`, `alive()`, `stop()`).

- `LocalExecutor` (the default, `MOFQL_EXECUTOR=local`) keeps N worker processes alive on
  this machine; each claims jobs and trains them itself.
- `RayExecutor` (`MOFQL_EXECUTOR=ray`) keeps one dispatcher process alive, which claims
  jobs and runs each as a task on a Ray cluster (`server.worker.ray_dispatch`).

Either way a process that dies is started again, and the database row stays the truth:
a job whose process or task died is found by its expired lease and resumed."""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

from server.lifeline import signal_on_parent_death
from server.settings import Settings

log = logging.getLogger("server.worker")


class Executor(Protocol):
    def start(self) -> None: ...

    def alive(self) -> int: ...

    def stop(self, timeout: float = 30.0) -> None: ...


def _stop_event(parent: int) -> threading.Event:
    """Set by SIGTERM or SIGINT, or when the parent process `parent` (its pid, given by the
    parent itself, so that a parent that died before this process read its own parent is
    still noticed) has died. On Linux the parent's death kills this process at once
    (SIGKILL: a graceful stop can wait on an import or a locked database for longer than
    an operator would; a job it was training resumes from its last checkpoint once its
    lease expires, as after any crash of a worker); elsewhere, and for a parent that died
    before this process asked for that, a thread checks every second and stops it after
    its current episode."""
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    signal_on_parent_death(signal.SIGKILL)
    if os.getppid() != parent:  # died before the signal was asked for
        stop.set()
    threading.Thread(target=_stop_when_orphaned, args=(stop, parent), daemon=True).start()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    return stop


def worker_main(settings_values: dict[str, Any], parent: int) -> None:
    """The body of a worker process: a signal ends it after the current episode, with its
    job handed back (checkpointed) for another worker; so does its parent's death."""
    stop = _stop_event(parent)  # before the heavy imports, so a dead parent ends it now
    if stop.is_set():
        return
    from server.worker.runner import JobRunner

    JobRunner(Settings(**settings_values), stop).serve_forever()


def dispatcher_main(settings_values: dict[str, Any], parent: int) -> None:
    """The body of the Ray dispatcher process."""
    stop = _stop_event(parent)
    if stop.is_set():
        return
    from server.worker.ray_dispatch import Dispatcher

    Dispatcher(Settings(**settings_values)).serve_forever(stop)


def _stop_when_orphaned(stop: threading.Event, parent: int) -> None:
    """A process whose parent died (killed without a chance to stop it) stops too."""
    while not stop.wait(1.0):
        if os.getppid() != parent:
            stop.set()


class ProcessExecutor:
    """`count` processes running `target`, restarted when one dies."""

    target: Callable[[dict[str, Any], int], None] = staticmethod(worker_main)
    name = "mofql-worker"

    def __init__(self, settings: Settings, count: int, restart_delay: float = 1.0) -> None:
        self.settings, self.count, self.restart_delay = settings, count, restart_delay
        self._context = multiprocessing.get_context("spawn")
        self._processes: list[multiprocessing.process.BaseProcess] = []
        self._stopping = threading.Event()
        self._supervisor = threading.Thread(target=self._supervise, daemon=True)

    def _spawn(self) -> multiprocessing.process.BaseProcess:
        process = self._context.Process(
            target=type(self).target,
            args=(self.settings.model_dump(), os.getpid()),
            name=self.name,
        )
        process.start()
        return process

    def start(self) -> None:
        self._processes = [self._spawn() for _ in range(self.count)]
        self._supervisor.start()

    def _supervise(self) -> None:
        while not self._stopping.wait(self.restart_delay):
            for i, process in enumerate(self._processes):
                if not process.is_alive() and not self._stopping.is_set():
                    log.warning(
                        "%s pid %s exited (%s); starting another",
                        self.name,
                        process.pid,
                        process.exitcode,
                    )
                    self._processes[i] = self._spawn()

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self._processes if p.pid is not None]

    def alive(self) -> int:
        return sum(p.is_alive() for p in self._processes)

    def stop(self, timeout: float = 30.0) -> None:
        self._stopping.set()
        for process in self._processes:
            if process.is_alive():
                process.terminate()
        deadline = time.monotonic() + timeout
        for process in self._processes:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join()


class LocalExecutor(ProcessExecutor):
    """N worker processes on this machine."""


class RayExecutor(ProcessExecutor):
    """One dispatcher process that runs the jobs as Ray tasks (however many workers)."""

    target = staticmethod(dispatcher_main)
    name = "mofql-dispatcher"

    def __init__(self, settings: Settings, count: int = 1, restart_delay: float = 1.0) -> None:
        super().__init__(settings, 1, restart_delay)


def make_executor(settings: Settings, workers: int) -> ProcessExecutor:
    """The executor `MOFQL_EXECUTOR` names; `workers` is the local executor's processes."""
    if settings.executor == "ray":
        return RayExecutor(settings)
    return LocalExecutor(settings, workers)
