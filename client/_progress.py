"""The progress of a wait: done of total with a short status (for a job, episodes and the
latest global hypervolume; for a sweep, finished jobs). On a terminal it is a bar (tqdm);
on anything else (a log file, a pipe, CI) one line at the first answer, then one every
`LINE_SECONDS` and one at the end, so that a long wait is seen to move without filling a
log.

The rate and the time left count from the first answer, not from zero: a wait that joins a
job at episode 5961 does not take those episodes as done in its first second. Until a
second answer has come, a second or more later, they are unknown (`?`)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import IO

from tqdm import tqdm

from client._models import TERMINAL, Job, Sweep

LINE_SECONDS = 15.0  # between two progress lines off a terminal
LINE = (  # one progress line (tqdm's format)
    "{desc}: {n_fmt}/{total_fmt} {unit} [{elapsed} elapsed, {remaining} left, {rate_fmt}{postfix}]"
)


class Progress:
    def __init__(
        self,
        enabled: bool,
        file: IO[str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.enabled, self.file, self.clock = enabled, file, clock
        self.bar: tqdm | None = None
        self.first: tuple[float, int] | None = None  # the first answer's (time, done)
        self.last_line: float | None = None  # when the last line was printed

    def _show(self, label: str, unit: str, done: int, total: int, status: str, end: bool) -> None:
        if not self.enabled:
            return
        out = sys.stderr if self.file is None else self.file
        if out.isatty():
            if self.bar is None:
                # a rate is measured over a second at least: the service writes a running
                # job's progress a few times a second, in steps of several episodes
                self.bar = tqdm(
                    total=total,
                    initial=done,
                    unit=unit,
                    desc=label,
                    postfix=status,
                    file=out,
                    mininterval=1.0,
                )
            self.bar.set_postfix_str(status, refresh=False)
            self.bar.update(done - self.bar.n)
            return
        now = self.clock()
        if self.first is None:
            self.first = (now, done)
        if end or self.last_line is None or now - self.last_line >= LINE_SECONDS:
            self.last_line = now
            began, initial = self.first
            line = tqdm.format_meter(
                done,
                total,
                now - began,
                prefix=label,
                unit=unit,
                initial=initial,
                postfix=status,
                bar_format=LINE,
            )
            print(line, file=out, flush=True)

    def job(self, job: Job) -> None:
        hv = job.progress.global_hypervolume
        status = job.status + ("" if hv is None else f" HV {hv:.4f}")
        done, total = job.progress.episode, job.progress.total
        self._show(job.name or job.id, "ep", done, total, status, job.done)

    def sweep(self, sweep: Sweep) -> None:
        finished = sum(n for s, n in sweep.counts.items() if s in TERMINAL)
        status = f"{sweep.counts.get('running', 0)} running"
        self._show(sweep.name or sweep.id, "job", finished, len(sweep.cells), status, sweep.done)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
