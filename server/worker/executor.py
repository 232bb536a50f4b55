"""Executors: what runs the workers. `LocalExecutor` keeps N worker processes alive on this
machine (a worker that dies is started again); a distributed executor comes with Ray.

Each executor offers `start()`, `alive()` and `stop()`; `mofql serve` and `mofql worker`
use the one the settings name."""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
from typing import Any, Protocol

from server.settings import Settings

log = logging.getLogger("server.worker")


class Executor(Protocol):
    def start(self) -> None: ...

    def alive(self) -> int: ...

    def stop(self, timeout: float = 30.0) -> None: ...


def worker_main(settings_values: dict[str, Any]) -> None:
    """The body of a worker process: SIGTERM or SIGINT ends it after the current episode,
    with its job handed back (checkpointed) for another worker."""
    from server.worker.runner import JobRunner

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    threading.Thread(target=_stop_when_orphaned, args=(stop,), daemon=True).start()
    JobRunner(Settings(**settings_values), stop).serve_forever()


def _stop_when_orphaned(stop: threading.Event) -> None:
    """A worker whose parent died (killed without a chance to stop it) stops too."""
    parent = os.getppid()
    while not stop.wait(1.0):
        if os.getppid() != parent:
            stop.set()


class LocalExecutor:
    """`count` worker processes on this machine, restarted when one dies."""

    def __init__(self, settings: Settings, count: int, restart_delay: float = 1.0) -> None:
        self.settings, self.count, self.restart_delay = settings, count, restart_delay
        self._context = multiprocessing.get_context("spawn")
        self._processes: list[multiprocessing.process.BaseProcess] = []
        self._stopping = threading.Event()
        self._supervisor = threading.Thread(target=self._supervise, daemon=True)

    def _spawn(self) -> multiprocessing.process.BaseProcess:
        process = self._context.Process(
            target=worker_main, args=(self.settings.model_dump(),), name="mofql-worker"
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
                        "worker pid %s exited (%s); starting another", process.pid, process.exitcode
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
