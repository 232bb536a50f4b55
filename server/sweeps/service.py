"""Sweeps: one job per cell of a grid over config fields."""

from __future__ import annotations

import dataclasses
import itertools
from collections import Counter
from collections.abc import Callable
from typing import Any

from pydantic import ValidationError
from sqlalchemy.orm import Session

from mofql.config import TrainConfig, closest_field
from mofql.plots import value_label
from server.auth import TokenIdentity
from server.auth.repository import owned
from server.db import Database
from server.jobs import repository as jobs
from server.jobs.journal import sweep_event
from server.jobs.schemas import Quality, TrainConfigBody
from server.jobs.service import (
    cancel_unfinished,
    check_quota,
    make_config,
)
from server.models import Job, Sweep, aware
from server.pagination import decode_cursor, encode_cursor, split_page
from server.problems import conflict, field_error, invalid, not_found
from server.settings import Settings
from server.states import TERMINAL, JobStatus
from server.sweeps import repository
from server.sweeps.schemas import SweepCell, SweepCreate, SweepList, SweepRead

FIELDS = {f.name for f in dataclasses.fields(TrainConfig)}
NAME_LENGTH = 200  # the longest name of a job (`JobCreate.name`, the jobs table's column)


def _not_a_field(name: str) -> str:
    close = closest_field(name)
    return "not a training config field" + (f": did you mean {close}?" if close else "")


def _cells(body: SweepCreate, settings: Settings) -> list[tuple[dict, dict]]:
    """(cell values, full config) of every cell, each checked like a job's config."""
    unknown = sorted(set(body.grid) - FIELDS)
    if unknown:
        raise invalid([field_error(["grid", k], _not_a_field(k), "extra") for k in unknown])
    n_cells = 1
    for choices in body.grid.values():
        n_cells *= len(choices)
    if n_cells > settings.max_sweep_cells:
        raise invalid(
            [
                field_error(
                    ["grid"],
                    f"{n_cells} cells; at most {settings.max_sweep_cells} are allowed",
                    "limit",
                )
            ]
        )
    base = body.base.model_dump(exclude_unset=True)
    names = list(body.grid)
    cells = []
    seconds = 0.0
    for combination in itertools.product(*(enumerate(body.grid[k]) for k in names)):
        values = {k: v for k, (_, v) in zip(names, combination, strict=True)}
        where = "grid[" + ", ".join(f"{k}={v!r}" for k, v in values.items()) + "]"
        try:
            checked = TrainConfigBody.model_validate({**base, **values})
        except ValidationError as error:
            raise invalid(
                [
                    field_error(["grid", *e["loc"]], f"{e['msg']} (in the cell {where})", e["type"])
                    for e in error.errors()
                ]
            ) from None
        given = checked.model_dump(exclude_unset=True)
        config, cost = make_config(given, body.preset, settings, where)
        seconds += cost.seconds
        cells.append((values, config.to_dict()))
    if seconds > settings.max_sweep_seconds:
        message = (
            f"the {len(cells)} cells could need {seconds / 3600:.1f} hours of one core in all "
            f"(mofql.cost); this server allows {settings.max_sweep_seconds / 3600:.1f} hours "
            "per sweep: fewer cells, episodes or max_steps"
        )
        raise invalid([field_error(["grid"], message, "cost")])
    return cells


def cell_name(sweep_name: str | None, values: dict[str, Any]) -> str:
    """The name of a cell's job: the sweep's and the cell's values, "study · n_rays=5,
    tau=1" (the values alone for a sweep without a name), cut to `NAME_LENGTH`."""
    swept = ", ".join(f"{field}={value_label(value)}" for field, value in values.items())
    name = f"{sweep_name} · {swept}" if sweep_name else swept
    return name if len(name) <= NAME_LENGTH else name[: NAME_LENGTH - 1] + "…"


def create(
    db: Database, settings: Settings, body: SweepCreate, token_pk: int | None = None
) -> SweepRead:
    cells = _cells(body, settings)

    def work(session: Session) -> SweepRead:
        check_quota(session, settings, token_pk, len(cells))
        sweep = repository.add(
            session, body.name, body.base.model_dump(exclude_unset=True), body.grid, token_pk
        )
        for values, config in cells:
            jobs.add_job(session, config, cell_name(body.name, values), sweep.pk, values, token_pk)
        return _read(session, sweep)

    sweep = db.transaction(work)
    sweep_event(sweep.id, "submitted", sweep.name, len(sweep.cells))
    return sweep


def _read(session: Session, sweep: Sweep) -> SweepRead:
    rows = repository.cells(session, sweep.pk)
    counts = Counter(job.status for job in rows)
    return SweepRead(
        id=sweep.id,
        name=sweep.name,
        created_at=aware(sweep.created_at),
        fields=list(sweep.grid),
        counts={s.value: counts.get(s.value, 0) for s in JobStatus},
        done=all(JobStatus(job.status) in TERMINAL for job in rows),
        cells=[
            SweepCell(
                values=job.sweep_cell or {},
                job_id=job.id,
                status=job.status,
                episodes_done=job.episodes_done,
                final_global_hypervolume=(
                    job.latest_global_hypervolume if job.status == JobStatus.succeeded else None
                ),
                wall_time=job.wall_time,
                quality=None if job.quality is None else Quality.model_validate(job.quality),
            )
            for job in rows
        ],
    )


def _sweep_or_404(session: Session, sweep_id: str, token: TokenIdentity) -> Sweep:
    """The sweep, if `token` may see it (`TokenIdentity.owns`); else the 404 of a sweep that
    does not exist. Every route that names a sweep finds it here."""
    sweep = repository.get(session, sweep_id, owned(token, Sweep.token_pk))
    if sweep is None:
        raise not_found("sweep", sweep_id)
    return sweep


def get(db: Database, sweep_id: str, token: TokenIdentity) -> SweepRead:
    with db.read() as session:
        return _read(session, _sweep_or_404(session, sweep_id, token))


def _unfinished(session: Session, sweep: Sweep) -> list[Job]:
    return [job for job in repository.cells(session, sweep.pk) if job.status not in TERMINAL]


def cancel(db: Database, sweep_id: str, token: TokenIdentity) -> SweepRead:
    """Cancel every unfinished cell in one transaction, as `POST /v1/jobs/{id}/cancel`
    cancels one (queued: at once; running: after its current episode); 409 when every
    cell has finished."""

    def work(session: Session) -> tuple[SweepRead, int]:
        sweep = _sweep_or_404(session, sweep_id, token)
        unfinished = _unfinished(session, sweep)
        if not unfinished:
            raise conflict(f"every cell of sweep {sweep_id} has finished: nothing to cancel")
        for job in unfinished:
            cancel_unfinished(session, job)
        session.expire_all()  # read the cells as the updates left them
        return _read(session, sweep), len(unfinished)

    sweep, cancelled = db.transaction(work)
    # its queued jobs are cancelled at once; each running one's worker says when it stopped
    sweep_event(sweep.id, "cancelled (its unfinished jobs)", sweep.name, cancelled)
    return sweep


def delete(
    db: Database, sweep_id: str, token: TokenIdentity, forget: Callable[[str], None]
) -> None:
    """Delete a sweep and its jobs with all they own, calling `forget` with each deleted
    job's id; a sweep with a queued or running cell is a 409 (cancel it first). Each job
    goes in a transaction of its own: deleting a large job's rows takes up to a second on
    SQLite, whose write lock the workers need meanwhile. The sweep goes with its last job."""

    def finished_cells(session: Session) -> list[int]:
        sweep = _sweep_or_404(session, sweep_id, token)
        unfinished = _unfinished(session, sweep)
        if unfinished:
            raise conflict(
                f"sweep {sweep_id} has {len(unfinished)} cell(s) queued or running: cancel it "
                f"first (POST /v1/sweeps/{sweep_id}/cancel) and delete it once they have stopped"
            )
        cells = [job.pk for job in repository.cells(session, sweep.pk)]
        if not cells:
            jobs.delete_empty_sweeps(session, {sweep.pk})
        return cells

    for job_pk in db.transaction(finished_cells):

        def delete_cell(session: Session, pk: int = job_pk) -> list[str]:
            return jobs.delete_finished(session, Job.pk == pk)

        for job_id in db.transaction(delete_cell):
            forget(job_id)
    with db.read() as session:
        if repository.get(session, sweep_id, owned(token, Sweep.token_pk)) is not None:
            # a cell was resumed meanwhile: the delete (conditional on each job's status)
            # left it, and the sweep with it
            raise conflict(
                f"a cell of sweep {sweep_id} was resumed while the sweep was being deleted: "
                "it and the sweep are kept (the other cells are deleted)"
            )


def list_sweeps(db: Database, cursor: str | None, limit: int, token: TokenIdentity) -> SweepList:
    """The sweeps `token` may see, newest first."""
    before = decode_cursor(cursor)
    with db.read() as session:
        rows = repository.page(session, before, limit + 1, owned(token, Sweep.token_pk))
        page, more = split_page(rows, limit)
        items = [_read(session, s) for s in page]
    return SweepList(items=items, next_cursor=encode_cursor(page[-1].pk) if more else None)


def figure_cells(
    db: Database, sweep_id: str, token: TokenIdentity
) -> tuple[list[str], list[dict[str, Any]], str]:
    """The arguments of `mofql.plots.sweep_figure`: the swept fields, each cell's values of
    them, final global hypervolume (None unless it succeeded), wall time and normalised
    expected utility (None unless its evaluation has one), and a title naming the sweep;
    409 before a cell has succeeded."""
    with db.read() as session:
        sweep = _sweep_or_404(session, sweep_id, token)
        cells = [
            {
                "values": job.sweep_cell or {},
                "hv": job.latest_global_hypervolume if job.status == JobStatus.succeeded else None,
                "wall": job.wall_time,
                "neu": (job.quality or {}).get("normalised_expected_utility"),
            }
            for job in repository.cells(session, sweep.pk)
        ]
        fields = list(sweep.grid)
        title = f"Sweep {sweep.name} ({sweep.id})" if sweep.name else f"Sweep {sweep.id}"
    if all(cell["hv"] is None for cell in cells):
        raise conflict(f"sweep {sweep_id} has no succeeded cell yet")
    return fields, cells, title
