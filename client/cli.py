"""The remote verbs of the `mofql` command, over the client library: submit (`--from JOB`:
that job's config with changes), list, status, wait, cancel, resume, delete, metrics, front,
download (`--checkpoint`: a running, cancelled or failed job's last checkpoint), figure,
sweep create/list/status/wait/cancel/delete; and `act` / `rollout` with `--job ID` instead of
`--policy FILE` ask the service.

Output is a readable table by default, JSON with `--json`. An error of the service is one
line naming the field that was wrong; the exit status is then 2."""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import unicodedata
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from client import Client, Conflict, MofqlError
from client import _models as m
from mofql.cli import (
    UsageError,
    add_config_arguments,
    config_values,
    parse_state,
    preference_of,
    print_action,
    print_rollout,
    resolve_policy,
)

Handler = Callable[[argparse.Namespace], int]


def _client(args: argparse.Namespace) -> Client:
    return Client(args.url, args.token)


def _print_json(value: Any) -> None:
    if isinstance(value, m._Model):
        value = value.model_dump(mode="json", by_alias=True)
    elif isinstance(value, list):
        value = [v.model_dump(mode="json", by_alias=True) for v in value]
    print(json.dumps(value))


def printable(text: str) -> str:
    """`text` with every control and format character escaped (`\\x1b`, `\\r`, `\\u202e`), so
    that a name a user gave cannot colour, move or retitle the terminal it is printed on."""
    return "".join(
        ch.encode("unicode_escape").decode("ascii")
        if unicodedata.category(ch).startswith("C")
        else ch
        for ch in text
    )


def table(rows: Sequence[Sequence[Any]], header: Sequence[str]) -> str:
    """Rows as aligned text columns, every cell `printable`."""
    cells = [
        [printable(str(h)) for h in header],
        *[["" if v is None else printable(str(v)) for v in r] for r in rows],
    ]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    lines = [
        "  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip() for row in cells
    ]
    return "\n".join(lines)


def _hv(value: float | None) -> str:
    return _fixed(value, 4)


def _fixed(value: float | None, digits: int) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def _job_line(job: m.Job) -> list[Any]:
    return [
        job.id,
        job.name or "",
        job.status,
        f"{job.progress.episode}/{job.progress.total}",
        _hv(job.progress.global_hypervolume),
        f"{job.wall_time:.1f}",
        f"{job.created_at:%Y-%m-%d %H:%M:%S}",
    ]


JOB_HEADER = ["id", "name", "status", "episodes", "hypervolume", "wall (s)", "created (UTC)"]


def _show_job(job: m.Job, as_json: bool) -> None:
    if as_json:
        _print_json(job)
        return
    print(table([_job_line(job)], JOB_HEADER))
    if job.quality is not None:  # the headline of a succeeded job's stored evaluation
        q = job.quality
        # the NEU against the planner, when the evaluation has it (none on an older job's)
        neu = (
            ""
            if q.normalised_expected_utility is None
            else f", NEU {q.normalised_expected_utility:.2f} of the planner"
        )
        print(
            f"target-only target rate {q.target_only_target_rate:.3f}, "
            f"obstacle-only collision rate {q.obstacle_only_collision_rate:.3f}, "
            f"evade-only capture rate {q.evade_only_capture_rate:.3f}, "
            f"held-out return hypervolume {q.return_hypervolume:.3f} m^3{neu}"
        )
    if job.error:
        print(f"error: {printable(job.error)}")


def _from_job(client: Client, job_id: str) -> dict[str, Any]:
    """The whole config job `job_id` was trained with (a setting newer than the job read as
    the job was trained, `TrainConfig.from_stored`)."""
    from mofql.config import TrainConfig

    config = client.jobs.get(job_id).config
    try:
        return TrainConfig.from_stored(config).to_dict()
    except ValueError as error:
        raise UsageError(f"the config of job {job_id} cannot be read here: {error}") from None


def _submit(args: argparse.Namespace) -> int:
    with _client(args) as client:
        # --from: the job's whole config, and the flags' settings over it
        base = {} if args.from_job is None else _from_job(client, args.from_job)
        config = {**base, **config_values(args)}
        job = _waited(client, client.jobs.submit(config, name=args.name, preset=args.preset), args)
    _show_job(job, args.json)
    return 0


def _waited(client: Client, job: m.Job, args: argparse.Namespace) -> m.Job:
    """`job`, or with --wait the job once it has finished (a progress bar unless --json)."""
    if not args.wait:
        return job
    return client.jobs.wait(job.id, timeout=args.timeout, progress=not args.json, file=sys.stderr)


def _list(args: argparse.Namespace) -> int:
    with _client(args) as client:
        jobs = list(itertools.islice(client.jobs.list(status=args.status), args.limit))
    if args.json:
        _print_json(jobs)
    else:
        print(table([_job_line(j) for j in jobs], JOB_HEADER))
    return 0


def _status(args: argparse.Namespace) -> int:
    with _client(args) as client:
        _show_job(client.jobs.get(args.job), args.json)
    return 0


def _wait(args: argparse.Namespace) -> int:
    with _client(args) as client:
        job = client.jobs.wait(
            args.job, timeout=args.timeout, progress=not args.json, file=sys.stderr
        )
    _show_job(job, args.json)
    return 0


def _cancel(args: argparse.Namespace) -> int:
    with _client(args) as client:
        job = client.jobs.cancel(args.job)
    _show_job(job, args.json)
    if not args.json and job.status == "running" and job.cancel_requested:
        print("cancel requested: the job stops after its current episode, checkpointed")
    return 0


def _resume(args: argparse.Namespace) -> int:
    with _client(args) as client:
        job = _waited(client, client.jobs.resume(args.job), args)
    _show_job(job, args.json)
    return 0


def _delete(args: argparse.Namespace) -> int:
    with _client(args) as client:
        client.jobs.delete(args.job)
    if args.json:
        _print_json({"id": args.job, "deleted": True})
    else:
        print(f"job {args.job} deleted")
    return 0


PROBE_SHOWN = 10  # the latest probes the summary of `mofql metrics` lists


def _metrics(args: argparse.Namespace) -> int:
    with _client(args) as client:
        if args.csv:
            sys.stdout.write(client.jobs.metrics_csv(args.job))
            return 0
        metrics = client.jobs.metrics(args.job)
    if args.json:
        _print_json(metrics)
        return 0
    if not metrics:
        print(f"job {args.job} has no finished episode yet")
        return 0
    outcomes: dict[str, int] = {}
    for metric in metrics:
        outcomes[metric.outcome] = outcomes.get(metric.outcome, 0) + 1
    print(
        f"job {args.job}: {len(metrics)} episodes, {sum(e.steps for e in metrics)} steps; "
        f"global hypervolume {_hv(metrics[-1].global_hypervolume)} after the last"
    )
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    probed = [e for e in metrics if e.probe is not None]
    if not probed:
        print("no probes (probe_every 0)")
        return 0
    shown = probed[-PROBE_SHOWN:]
    print(f"the last {len(shown)} of {len(probed)} probes:")
    columns = ("target_only.target", "obstacle_only.collision", "evade_only.captured")
    rows = [
        [
            e.episode,
            *(f"{(e.probe or {}).get(c, 0.0):.3f}" for c in columns),
            f"{(e.probe or {}).get('return_hypervolume', 0.0):.3f}",
        ]
        for e in shown
    ]
    print(table(rows, ["episode", *columns, "return_hypervolume"]))
    return 0


def _state_arg(values: list[float] | None) -> dict[str, Any] | None:
    if values is None:
        return None
    state = parse_state(values)
    pursuer = {"x": state[3], "y": state[4]}
    if len(values) == 6:
        pursuer["heading"] = state[5]
    return {"evader": {"x": state[0], "y": state[1], "heading": state[2]}, "pursuer": pursuer}


def _front(args: argparse.Namespace) -> int:
    with _client(args) as client:
        front = client.policies.front(args.job, _state_arg(args.state))
    if args.json:
        _print_json(front)
        return 0
    e, p = front.state.evader, front.state.pursuer
    print(
        f"at evader ({e.x:.3f}, {e.y:.3f}, {e.heading:.3f}), "
        f"pursuer ({p.x:.3f}, {p.y:.3f}, {p.heading:.3f})"
    )
    rows = [
        [
            r.ray,
            f"{r.theta:.4f}",
            f"{r.phi:.4f}",
            *(f"{q:.4f}" for q in r.q),
            "yes" if r.non_dominated else "",
        ]
        for r in front.rays
    ]
    print(table(rows, ["ray", "theta", "phi", "Q_EP", "Q_ET", "Q_EO", "non-dominated"]))
    return 0


def _download(args: argparse.Namespace) -> int:
    with _client(args) as client:
        if args.checkpoint:
            written = client.jobs.download_checkpoint(args.job, args.out)
            print(
                f"policy of {args.job} at its checkpoint after {written.episodes_done} "
                f"episodes written to {written.path}"
            )
            return 0
        try:
            path = client.policies.download(args.job, args.out)
        except Conflict as error:  # not succeeded (yet)
            hint = f"mofql download {args.job} --checkpoint writes the policy of its checkpoint"
            raise UsageError(printable(f"{error.message()} ({hint})")) from None
    print(f"policy of {args.job} written to {path}")
    return 0


def _compare_jobs(args: argparse.Namespace) -> int:
    """The fields in which the jobs' configs differ, and with --out their learning curves
    overlaid in one figure."""
    with _client(args) as client:
        jobs = [client.jobs.get(job_id) for job_id in args.jobs]
        metrics = [client.jobs.metrics(job.id) for job in jobs] if args.out else []
    labels = [f"{job.id}" + (f" ({job.name})" if job.name else "") for job in jobs]
    fields = sorted(set().union(*(job.config for job in jobs)))
    differ = {
        field: [job.config.get(field) for job in jobs]
        for field in fields
        if len({json.dumps(job.config.get(field), sort_keys=True) for job in jobs}) > 1
    }
    if args.out:
        from mofql import plots

        runs = [
            {
                "label": label,
                "hypervolumes": [e.global_hypervolume for e in episodes],
                "probes": [(e.episode, e.probe) for e in episodes if e.probe is not None],
            }
            for label, episodes in zip(labels, metrics, strict=True)
        ]
        Path(args.out).write_bytes(plots.png(plots.compare_figure(runs)))
    if args.json:
        print(json.dumps({"jobs": labels, "differences": differ, "figure": args.out}))
        return 0
    if differ:
        print(table([[field, *values] for field, values in differ.items()], ["field", *labels]))
    else:
        print(f"the {len(jobs)} jobs have the same config")
    if args.out:
        print(f"learning curves of {len(jobs)} jobs written to {args.out}")
    return 0


def _figure(args: argparse.Namespace) -> int:
    with _client(args) as client:
        path = client.figure(args.kind, args.id, args.out, _state_arg(args.state))
    print(f"{args.kind} figure of {args.id} written to {path}")
    return 0


def _remote_act(args: argparse.Namespace) -> int:
    theta, phi = preference_of(args)
    state = _state_arg(args.state)
    if (state is None) == (args.observation is None):
        raise UsageError("give either --state or --observation")
    with _client(args) as client:
        action = client.policies.act(args.job, state, theta, phi, observation=args.observation)
    if args.json:
        _print_json(action)
        return 0
    print_action(
        action.steering, [(r.rule, r.strength, r.action, r.action_steering) for r in action.rules]
    )
    return 0


def _remote_rollout(args: argparse.Namespace) -> int:
    theta, phi = preference_of(args)
    with _client(args) as client:
        rollout = client.policies.rollout(args.job, _state_arg(args.state), theta, phi)
        config = client.jobs.get(args.job).config if args.plot else None
    if args.plot:
        import numpy as np

        from mofql.config import TrainConfig
        from mofql.plots import save_trajectory

        trajectory = np.array(
            [
                [
                    s.evader.x,
                    s.evader.y,
                    s.evader.heading,
                    s.pursuer.x,
                    s.pursuer.y,
                    s.pursuer.heading,
                ]
                for s in rollout.trajectory
            ]
        )
        settings = TrainConfig.from_dict(config or {})
        save_trajectory(args.plot, settings, trajectory, rollout.outcome, theta, phi)
    if args.json:
        _print_json(rollout)
        return 0
    print_rollout(
        rollout.outcome, rollout.steps, rollout.episode_return, rollout.min_obstacle_distance
    )
    return 0


def _grid(items: list[str] | None) -> dict[str, list[Any]]:
    grid: dict[str, list[Any]] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise UsageError(f"--grid takes KEY=V1,V2,... or KEY=[JSON list], got {item!r}")
        try:
            values = (
                json.loads(text)
                if text.startswith("[")
                else [json.loads(v) for v in text.split(",")]
            )
        except json.JSONDecodeError as error:
            raise UsageError(f"--grid {key}: values must be JSON ({error})") from None
        grid[key] = values if isinstance(values, list) else [values]
    if not grid:
        raise UsageError("give at least one --grid KEY=V1,V2,...")
    return grid


def _show_sweep(sweep: m.Sweep, as_json: bool) -> None:
    if as_json:
        _print_json(sweep)
        return
    counts = ", ".join(f"{n} {s}" for s, n in sweep.counts.items() if n)
    named = f" {printable(sweep.name)}" if sweep.name else ""
    print(f"sweep {sweep.id}{named}: {counts}")
    rows = [
        [
            *(c.values.get(f) for f in sweep.fields),
            c.status,
            c.episodes_done,
            # the cell's evaluation, as the dashboard's sweep table: its NEU against the
            # planner and target only's target rate; blank until the cell has succeeded
            _fixed(c.quality.normalised_expected_utility if c.quality else None, 3),
            _fixed(c.quality.target_only_target_rate if c.quality else None, 3),
            _hv(c.final_global_hypervolume),
            f"{c.wall_time:.1f}",
            c.job_id,
        ]
        for c in sweep.cells
    ]
    header = [
        *sweep.fields,
        "status",
        "episodes",
        "NEU",
        "target only: target",
        "final HV",
        "wall (s)",
        "job",
    ]
    print(table(rows, header))


def _sweep_list(sweeps: list[m.Sweep], as_json: bool) -> None:
    if as_json:
        _print_json(sweeps)
        return
    rows = [
        [
            s.id,
            s.name or "",
            len(s.cells),
            ", ".join(f"{n} {status}" for status, n in s.counts.items() if n),
            "yes" if s.done else "",
            f"{s.created_at:%Y-%m-%d %H:%M:%S}",
        ]
        for s in sweeps
    ]
    print(table(rows, ["id", "name", "cells", "status", "done", "created (UTC)"]))


def _sweep(args: argparse.Namespace) -> int:
    with _client(args) as client:
        if args.sweep_command == "list":
            sweeps = list(itertools.islice(client.sweeps.list(), args.limit))
            _sweep_list(sweeps, args.json)
            return 0
        if args.sweep_command == "delete":
            client.sweeps.delete(args.sweep)
            if args.json:
                _print_json({"id": args.sweep, "deleted": True})
            else:
                print(f"sweep {args.sweep} and its jobs deleted")
            return 0
        if args.sweep_command == "create":
            sweep = client.sweeps.create(
                config_values(args), _grid(args.grid), name=args.name, preset=args.preset
            )
            if args.wait:
                sweep = client.sweeps.wait(
                    sweep.id, timeout=args.timeout, progress=not args.json, file=sys.stderr
                )
        elif args.sweep_command == "status":
            sweep = client.sweeps.get(args.sweep)
        elif args.sweep_command == "cancel":
            sweep = client.sweeps.cancel(args.sweep)
        else:
            sweep = client.sweeps.wait(
                args.sweep, timeout=args.timeout, progress=not args.json, file=sys.stderr
            )
    _show_sweep(sweep, args.json)
    return 0


def _one_line_errors(handler: Handler) -> Handler:
    """A client error becomes the command line's one readable line (exit status 2)."""

    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except MofqlError as error:
            raise UsageError(printable(str(error))) from None

    return run


def _job_or_policy(remote: Handler, local: Handler) -> Handler:
    """`act` and `rollout` ask the service with `--job ID`, a policy file with `--policy
    FILE`; both print the same JSON (the service's shape)."""

    def run(args: argparse.Namespace) -> int:
        resolve_policy(args)
        if args.job is not None:
            return _one_line_errors(remote)(args)
        return local(args)

    return run


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the remote verbs to the `mofql` command line."""
    remote = argparse.ArgumentParser(add_help=False)
    remote.add_argument(
        "--url",
        help="the service (default: MOFQL_URL, else http://MOFQL_HOST:MOFQL_PORT as mofql serve "
        "reads them, http://127.0.0.1:8000 without them)",
    )
    remote.add_argument("--token", help="bearer token (default: MOFQL_TOKEN)")
    remote.add_argument("--json", action="store_true", help="print JSON, for scripts")

    def verb(name: str, handler: Handler, help: str) -> argparse.ArgumentParser:
        parser: argparse.ArgumentParser = sub.add_parser(name, parents=[remote], help=help)
        parser.set_defaults(handler=_one_line_errors(handler))
        return parser

    submit = verb("submit", _submit, "submit a training job to the service")
    add_config_arguments(submit)
    submit.add_argument("--name")
    submit.add_argument(
        "--from",
        dest="from_job",
        metavar="JOB",
        help="start from that job's whole config (the other flags change it; --preset is moot)",
    )
    submit.add_argument("--wait", action="store_true", help="wait for it, with a progress bar")
    submit.add_argument("--timeout", type=float, help="seconds to wait at most")

    listing = verb("list", _list, "list the service's jobs, newest first")
    listing.add_argument("--status", choices=sorted(m.TERMINAL | {"queued", "running"}))
    listing.add_argument("--limit", type=int, default=20, help="at most this many (default 20)")

    for name, handler, text in (
        ("status", _status, "a job's status and progress"),
        ("cancel", _cancel, "cancel a job"),
        ("delete", _delete, "delete a finished job and all it owns"),
    ):
        verb(name, handler, text).add_argument("job")
    resume = verb("resume", _resume, "resume a cancelled or failed job from its checkpoint")
    resume.add_argument("job")
    resume.add_argument("--wait", action="store_true", help="wait for it, with a progress bar")
    resume.add_argument("--timeout", type=float, help="seconds to wait at most")
    waiting = verb("wait", _wait, "wait for a job, with a progress bar")
    waiting.add_argument("job")
    waiting.add_argument("--timeout", type=float)

    metrics = verb("metrics", _metrics, "a job's per-episode metrics: a summary, --json or --csv")
    metrics.add_argument("job")
    metrics.add_argument(
        "--csv", action="store_true", help="every episode as CSV, probes as columns, to stdout"
    )

    compare = verb(
        "compare-jobs", _compare_jobs, "the config fields in which jobs differ; their curves"
    )
    compare.add_argument("jobs", nargs="+", metavar="JOB")
    compare.add_argument("--out", metavar="PNG", help="write their learning curves overlaid")

    front = verb("front", _front, "a policy's global Q per ray (its Pareto front)")
    front.add_argument("job")
    front.add_argument("--state", type=float, nargs="+", metavar="V", help="EX EY EH PX PY [PH]")

    download = verb("download", _download, "download a job's policy file")
    download.add_argument("job")
    download.add_argument("--out", default="policy.npz")
    download.add_argument(
        "--checkpoint",
        action="store_true",
        help="the policy of its last checkpoint (a running, cancelled or failed job)",
    )

    figure = verb("figure", _figure, "a figure as PNG (trajectories, front, curve, sweep)")
    figure.add_argument("kind", choices=["trajectories", "front", "curve", "sweep"])
    figure.add_argument("id", help="a job id (a sweep id for `sweep`)")
    figure.add_argument("--out", required=True, help="the PNG file to write")
    figure.add_argument(
        "--state",
        type=float,
        nargs="+",
        metavar="V",
        help="EX EY EH PX PY [PH] (trajectories, front)",
    )

    sweep = sub.add_parser("sweep", help="sweeps: one job per cell of a grid")
    sweep_sub = sweep.add_subparsers(dest="sweep_command", required=True)
    create = sweep_sub.add_parser("create", parents=[remote], help="create a sweep")
    add_config_arguments(create)
    create.add_argument(
        "--grid",
        action="append",
        metavar="KEY=V1,V2",
        help="a grid field and its values (repeat for more fields)",
    )
    create.add_argument("--name")
    create.add_argument("--wait", action="store_true")
    create.add_argument("--timeout", type=float)
    for name, text in (
        ("status", "a sweep's table"),
        ("wait", "wait for a sweep, then its table"),
        ("cancel", "cancel every unfinished cell of a sweep"),
        ("delete", "delete a finished sweep and its jobs"),
    ):
        parser = sweep_sub.add_parser(name, parents=[remote], help=text)
        parser.add_argument("sweep")
        if name == "wait":
            parser.add_argument("--timeout", type=float)
    sweeps = sweep_sub.add_parser("list", parents=[remote], help="the sweeps, newest first")
    sweeps.add_argument("--limit", type=int, default=20, help="at most this many (default 20)")
    sweep.set_defaults(handler=_one_line_errors(_sweep))

    for name, handler in (("act", _remote_act), ("rollout", _remote_rollout)):
        parser = sub.choices[name]
        parser.add_argument("--job", metavar="ID", help="the policy of this job on the service")
        parser.add_argument(
            "--url", help="with --job: the service (default: MOFQL_URL, else MOFQL_HOST:MOFQL_PORT)"
        )
        parser.add_argument("--token", help="with --job: bearer token (default: MOFQL_TOKEN)")
        parser.set_defaults(handler=_job_or_policy(handler, parser.get_default("handler")))
