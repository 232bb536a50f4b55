"""Experiment tracking: a training run's config, per-episode metrics and results sent to
MLflow and to TensorBoard event files, each an optional extra (`mofql[mlflow]`,
`mofql[tensorboard]`), imported only when a run is tracked (docs/tracking.md).

A target is written `mlflow:<tracking URI>` (`mlflow` alone: MLflow's own
`MLFLOW_TRACKING_URI`) or `tensorboard:<log dir>`, several separated by commas:
`parse_targets("mlflow:sqlite:///runs.db,tensorboard:tb")`. `Tracking` is a `Reporter` that
logs to each: the config as parameters (each field's value as `--set` takes it), each
episode's numbers at step = the episode's index (its steps, global hypervolume, return, the
probe when there is one), written in batches about once a second with the count of each
outcome so far; at the end the policy file, the config and the learning-curve figure. Both
`mofql train --track` and the service's workers use it.

A run of a service job carries the job's id: an attempt that resumes the job from a
checkpoint continues the same run and skips the episodes the target already holds (the
replay is deterministic, so they are the same numbers). A target that fails (a store that
cannot be reached, a full disk) is left for the rest of the run with one warning: tracking
never fails a training run.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import re
import struct
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mofql.config import TrainConfig
from mofql.game import OUTCOMES
from mofql.train import EpisodeMetrics, Reporter

log = logging.getLogger("mofql.tracking")

# kind -> (the module it needs, the extra that installs it)
KINDS = {"mlflow": ("mlflow", "mlflow"), "tensorboard": ("tensorboard", "tensorboard")}
EXPERIMENT = "mofql"  # the MLflow experiment of a run unless told otherwise
JOB_TAG = "mofql.job_id"  # the tag of a service job's run, by which a resumed attempt finds it
LOGGED_TAG = "mofql.episodes_logged"  # how many episodes (from 0) the run holds
FLUSH_SECONDS = 1.0  # how often the pending episodes are written
COUNTED = OUTCOMES[1:]  # the outcomes an episode can end in
# how a run ended: None leaves it open, for the attempt that resumes it
Status = Literal["FINISHED", "FAILED", "KILLED"] | None


@dataclass(frozen=True)
class Target:
    """Where a run is tracked: `kind` (mlflow, tensorboard) and its location."""

    kind: str
    location: str  # MLflow's tracking URI ("": MLflow's default), TensorBoard's log dir

    def __str__(self) -> str:
        return f"{self.kind}:{self.location}" if self.location else self.kind


def parse_targets(spec: str) -> tuple[Target, ...]:
    """The targets of a comma-separated spec (`""`: none); a ValueError names a part that is
    not one, or whose extra is not installed."""
    targets: list[Target] = []
    if not spec.strip():
        return ()
    for part in (p.strip() for p in spec.split(",")):
        kind, _, location = part.partition(":")
        kind, location = kind.strip(), location.strip()
        if kind not in KINDS:
            raise ValueError(
                f"tracking target {part!r} is not one: give mlflow:<tracking URI> or "
                "tensorboard:<log dir>, several separated by commas"
            )
        if kind == "tensorboard" and not location:
            raise ValueError(f"tracking target {part!r} needs a log dir: tensorboard:<log dir>")
        module, extra = KINDS[kind]
        if importlib.util.find_spec(module) is None:
            raise ValueError(
                f"tracking target {part!r} needs {module}: pip install 'mofql[{extra}]'"
            )
        targets.append(Target(kind, location))
    return tuple(dict.fromkeys(targets))


@dataclass(frozen=True)
class TrackedRun:
    """What a tracked run is called."""

    name: str  # MLflow's run name; TensorBoard's run folder unless it is a job's
    experiment: str = EXPERIMENT  # MLflow's experiment
    job_id: str | None = None  # a service job: tagged, its folder, resumed into the same run

    def __post_init__(self) -> None:
        # a job's id names a folder and goes into a search filter: a letter or digit, then
        # letters, digits, _ . and -
        if self.job_id is not None and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", self.job_id):
            raise ValueError(
                "a tracked job id is a letter or digit, then letters, digits, _ . and -, "
                f"got {self.job_id!r}"
            )


def config_params(config: TrainConfig) -> dict[str, str]:
    """The config as parameters: each field's value as `mofql train --set` takes it (a
    string as it is, anything else as JSON)."""
    return {
        name: value if isinstance(value, str) else json.dumps(value)
        for name, value in config.to_dict().items()
    }


def episode_values(metrics: EpisodeMetrics) -> dict[str, float]:
    """What is logged of one episode: its numbers, and its probe when it has one."""
    evade, target, obstacle = metrics.episode_return
    values = {
        "steps": float(metrics.steps),
        "global_hypervolume": metrics.global_hypervolume,
        "return_ep": evade,
        "return_et": target,
        "return_eo": obstacle,
    }
    for key, value in (metrics.probe or {}).items():
        values[f"probe/{key}"] = value
    return values


def count_values(counts: Mapping[str, int]) -> dict[str, float]:
    """The outcome counts as logged: how many episodes so far ended in each outcome."""
    return {f"outcomes/{name}": float(count) for name, count in counts.items()}


def curve_png(curve: Callable[[], Sequence[Any]]) -> bytes | None:
    """The learning-curve figure, `mofql.plots.curve_figure(*curve())`, as PNG bytes; None
    (and a warning) when it cannot be drawn, which leaves the figure out and nothing else."""
    from mofql.plots import FiguresUnavailable, curve_figure, png

    try:
        return png(curve_figure(*curve()))
    except FiguresUnavailable as error:
        log.warning("tracking: no learning-curve figure: %s", error)
    except Exception as error:  # a figure is never worth a run
        log.warning("tracking: the learning-curve figure failed: %s", _said(error))
    return None


class Tracking(Reporter):
    """A training run tracked on each of `targets`: a `Reporter` (beside the others, in a
    `mofql.train.Reporters`), then `finish` when the run has succeeded, or `end`.

    It writes between episodes, on the training thread: a writing thread of its own made
    training take twice as long (docs/tracking.md, "What it costs")."""

    def __init__(
        self,
        targets: Sequence[Target],
        config: TrainConfig,
        run: TrackedRun,
        flush_seconds: float = FLUSH_SECONDS,
    ) -> None:
        self.config, self.run, self.flush_seconds = config, run, flush_seconds
        self.trackers = [_TRACKERS[target.kind](target, config, run) for target in targets]
        self.last_flush = time.perf_counter()

    @property
    def logged(self) -> int:
        """The episodes (from 0) that every target still tracking holds already."""
        live = [tracker.logged for tracker in self.trackers if not tracker.broken]
        return min(live) if live else self.config.episodes

    def episode(self, metrics: EpisodeMetrics) -> None:
        now = time.time()
        for tracker in self.trackers:
            tracker.add(metrics, now)
        if time.perf_counter() - self.last_flush >= self.flush_seconds:
            self.flush()

    def flush(self) -> None:
        """Write the pending episodes now."""
        for tracker in self.trackers:
            tracker.flush()
        self.last_flush = time.perf_counter()

    def finish(self, policy_file: bytes, curve: Callable[[], Sequence[Any]]) -> None:
        """The run succeeded: its last episodes, then the artifacts `policy.npz` (the policy
        file), `config.json` and `curve.png` (`curve_png(curve)`: `curve` gives the
        arguments of `mofql.plots.curve_figure`), and the run ended FINISHED."""
        self.flush()
        artifacts = {"policy.npz": policy_file, "config.json": self.config.to_json().encode()}
        if self.trackers:
            figure = curve_png(curve)
            if figure is not None:
                artifacts["curve.png"] = figure
        for tracker in self.trackers:
            tracker.guard(tracker.log_artifacts, artifacts)
        self.end("FINISHED")

    def end(self, status: Status) -> None:
        """Write the pending episodes and end the run as `status` (None: leave it open for
        the attempt that resumes it)."""
        for tracker in self.trackers:
            tracker.flush()
            tracker.guard(tracker.end, status)
            tracker.broken = True  # ended: nothing more is sent


class _Tracker:
    """One target's side of a tracked run: the episodes pending until a flush, the outcome
    counts so far, and the target's own way to open, write and end a run."""

    def __init__(self, target: Target, config: TrainConfig, run: TrackedRun) -> None:
        self.target, self.config = target, config
        self.broken = False
        self.pending: list[tuple[int, float, dict[str, float]]] = []  # (episode, time, values)
        self.counts = dict.fromkeys(COUNTED, 0)
        self.logged = 0  # episodes (from 0) the target holds already: not sent again
        self.guard(self.open, run)

    def guard(self, action: Any, *args: Any) -> None:
        """`action(*args)`, unless the target has failed; a failure turns it off, saying so
        once."""
        if self.broken:
            return
        try:
            action(*args)
        except Exception as error:
            self.broken = True
            log.warning(
                "tracking to %s is off for the rest of this run: %s", self.target, _said(error)
            )

    def add(self, metrics: EpisodeMetrics, now: float) -> None:
        if self.broken or metrics.episode < self.logged:
            return
        self.counts[metrics.outcome] += 1
        self.pending.append((metrics.episode, now, episode_values(metrics)))

    def flush(self) -> None:
        """Write the pending episodes, the outcome counts with the last of them (once a
        flush, not every episode: what a store costs grows with the values it takes)."""
        if self.pending:
            rows, self.pending = self.pending, []
            rows[-1][2].update(count_values(self.counts))
            self.guard(self.write, rows)

    # what each kind of target does
    def open(self, run: TrackedRun) -> None:
        raise NotImplementedError

    def write(self, rows: list[tuple[int, float, dict[str, float]]]) -> None:
        raise NotImplementedError

    def log_artifacts(self, artifacts: Mapping[str, bytes]) -> None:
        raise NotImplementedError

    def end(self, status: Status) -> None:
        raise NotImplementedError


class _MLflow(_Tracker):
    """An MLflow run: the config as its parameters, each episode's values as metrics at
    step = the episode, the artifacts in its artifact store."""

    def open(self, run: TrackedRun) -> None:
        from mlflow import MlflowClient
        from mlflow.entities import Param
        from mlflow.utils.validation import MAX_PARAM_VAL_LENGTH

        self.client = MlflowClient(tracking_uri=self.target.location or None)
        experiment_id = _experiment(self.client, run.experiment)
        found = None
        if run.job_id is not None:
            found = self.client.search_runs(
                [experiment_id], f"tags.`{JOB_TAG}` = '{run.job_id}'", max_results=1
            )
        if found:
            self.run_id = found[0].info.run_id
            self.logged = int(found[0].data.tags.get(LOGGED_TAG, 0))
            latest = found[0].data.metrics
            self.counts = {name: int(latest.get(f"outcomes/{name}", 0)) for name in COUNTED}
            self.client.update_run(self.run_id, status="RUNNING")
        else:
            tags = {} if run.job_id is None else {JOB_TAG: run.job_id}
            self.run_id = self.client.create_run(
                experiment_id, run_name=run.name, tags=tags
            ).info.run_id
        # MLflow keeps a parameter at most this long (only explicit rays come near):
        # config.json has every value whole
        params = [
            Param(name, value if len(value) <= MAX_PARAM_VAL_LENGTH else "(see config.json)")
            for name, value in config_params(self.config).items()
        ]
        self.client.log_batch(self.run_id, params=params)  # again on a resume: the same values

    def write(self, rows: list[tuple[int, float, dict[str, float]]]) -> None:
        from mlflow.entities import Metric, RunTag

        # whole episodes per request, within MLflow's 1000 metrics of one batch; each
        # request's tag says how many episodes the run holds once it is written
        batch: list[Metric] = []
        for at, (episode, now, values) in enumerate(rows):
            stamp = int(now * 1000)
            batch.extend(Metric(key, value, stamp, episode) for key, value in values.items())
            following = len(rows[at + 1][2]) if at + 1 < len(rows) else None
            if following is None or len(batch) + following > 999:
                tag = RunTag(LOGGED_TAG, str(episode + 1))
                self.client.log_batch(self.run_id, metrics=batch, tags=[tag])
                batch = []

    def log_artifacts(self, artifacts: Mapping[str, bytes]) -> None:
        with tempfile.TemporaryDirectory(prefix="mofql-artifacts-") as folder:
            for name, data in artifacts.items():
                (Path(folder) / name).write_bytes(data)
            self.client.log_artifacts(self.run_id, folder)

    def end(self, status: Status) -> None:
        if status is not None:
            self.client.set_terminated(self.run_id, status)


class _TensorBoard(_Tracker):
    """TensorBoard event files in a folder of the log dir per run (a job's: its id): each
    episode one event of scalars at step = the episode, the config as text, the
    learning-curve figure as an image."""

    def open(self, run: TrackedRun) -> None:
        from tensorboard.summary.writer.event_file_writer import EventFileWriter

        base = Path(self.target.location)
        if run.job_id is not None:
            self.folder = base / run.job_id
            self.logged, self.counts = _logged_events(self.folder, self.counts)
        else:
            self.folder = _new_folder(base, run.name)
        # written out by our flushes (a long flush_secs: not by the writer's own timer)
        self.writer = EventFileWriter(str(self.folder), max_queue_size=1000, flush_secs=3600)
        if self.logged == 0:
            self._config_text()

    def _config_text(self) -> None:
        from tensorboard.compat.proto import event_pb2
        from tensorboard.plugins.text.summary_v2 import text_pb

        # markdown: indented, the JSON shows as code
        text = "\n".join("    " + line for line in self.config.to_json().splitlines())
        self.writer.add_event(
            event_pb2.Event(wall_time=time.time(), step=0, summary=text_pb("config", text))
        )

    def write(self, rows: list[tuple[int, float, dict[str, float]]]) -> None:
        from tensorboard.compat.proto import event_pb2, summary_pb2

        for episode, now, values in rows:
            summary = summary_pb2.Summary(
                value=[summary_pb2.Summary.Value(tag=k, simple_value=v) for k, v in values.items()]
            )
            self.writer.add_event(event_pb2.Event(wall_time=now, step=episode, summary=summary))
        self.writer.flush()

    def log_artifacts(self, artifacts: Mapping[str, bytes]) -> None:
        from tensorboard.compat.proto import event_pb2, summary_pb2

        figure = artifacts.get("curve.png")
        if figure is not None:
            width, height = struct.unpack(">II", figure[16:24])  # the PNG's IHDR
            image = summary_pb2.Summary.Image(
                height=height, width=width, colorspace=4, encoded_image_string=figure
            )
            summary = summary_pb2.Summary(
                value=[summary_pb2.Summary.Value(tag="curve", image=image)]
            )
            step = max(self.config.episodes - 1, 0)
            self.writer.add_event(
                event_pb2.Event(wall_time=time.time(), step=step, summary=summary)
            )
        self.writer.flush()

    def end(self, status: Status) -> None:
        self.writer.close()


def prepare(targets: Sequence[Target], experiment: str = EXPERIMENT) -> None:
    """Make each MLflow target's store and `experiment` now, before the processes that
    track on it start (`mofql serve` and `mofql worker` do): processes that make a new
    SQLite store at once collide, and all but one would track nothing. A target that fails
    here is said in a warning (its runs will say it again)."""
    for target in targets:
        if target.kind == "mlflow":
            try:
                from mlflow import MlflowClient

                _experiment(MlflowClient(tracking_uri=target.location or None), experiment)
            except Exception as error:
                log.warning("tracking to %s: %s", target, _said(error))


def _experiment(client: Any, name: str) -> str:
    """The id of the MLflow experiment `name`, made if there is none."""
    from mlflow.exceptions import MlflowException

    experiment = client.get_experiment_by_name(name)
    if experiment is not None:
        return experiment.experiment_id
    try:
        return client.create_experiment(name)
    except MlflowException:  # made meanwhile by another process
        experiment = client.get_experiment_by_name(name)
        if experiment is None:
            raise
        return experiment.experiment_id


def _new_folder(base: Path, name: str) -> Path:
    """`base / name`, or `name-2`, `name-3`, ... if that is taken: a run of its own."""
    folder, n = base / name, 1
    while folder.exists():
        n += 1
        folder = base / f"{name}-{n}"
    return folder


def _logged_events(folder: Path, counts: dict[str, int]) -> tuple[int, dict[str, int]]:
    """How many episodes (from 0) the event files in `folder` hold, and the outcome counts
    written with the last of them (a file cut short by a crash is read up to its last whole
    event). Read as written (the legacy loader: the newer one moves scalars into tensors)."""
    from tensorboard.backend.event_processing.event_file_loader import LegacyEventFileLoader

    logged, counted = 0, -1
    for path in sorted(folder.glob("events.out.tfevents.*")):
        for event in LegacyEventFileLoader(str(path)).Load():
            values = {v.tag: v.simple_value for v in event.summary.value}
            if "global_hypervolume" in values:
                logged = max(logged, event.step + 1)
            if "outcomes/target" in values and event.step > counted:
                counted = event.step
                counts = {name: int(values[f"outcomes/{name}"]) for name in COUNTED}
    return logged, counts


def _said(error: BaseException) -> str:
    """An error in one line: its type and the first line of its message."""
    first = str(error).strip().splitlines()
    return f"{type(error).__name__}: {first[0]}" if first else type(error).__name__


_TRACKERS: dict[str, type[_Tracker]] = {"mlflow": _MLflow, "tensorboard": _TensorBoard}
