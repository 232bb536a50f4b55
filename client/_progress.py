"""The progress bar of a wait: done of total with a short status (for a job, episodes and
the latest global hypervolume; for a sweep, finished jobs). It does not appear when the
output is not a terminal (tqdm's `disable=None`)."""

from __future__ import annotations

from typing import IO

from tqdm import tqdm

from client._models import TERMINAL, Job, Sweep


class Progress:
    def __init__(self, enabled: bool, file: IO[str] | None = None) -> None:
        self.enabled, self.file = enabled, file
        self.bar: tqdm | None = None

    def _show(self, label: str, unit: str, done: int, total: int, status: str) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            self.bar = tqdm(
                total=total, unit=unit, desc=label, disable=None, file=self.file, leave=True
            )
        self.bar.set_postfix_str(status, refresh=False)
        self.bar.update(done - self.bar.n)

    def job(self, job: Job) -> None:
        hv = job.progress.global_hypervolume
        status = job.status + ("" if hv is None else f" HV {hv:.4f}")
        self._show(job.name or job.id, "ep", job.progress.episode, job.progress.total, status)

    def sweep(self, sweep: Sweep) -> None:
        finished = sum(n for s, n in sweep.counts.items() if s in TERMINAL)
        status = f"{sweep.counts.get('running', 0)} running"
        self._show(sweep.name or sweep.id, "job", finished, len(sweep.cells), status)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
