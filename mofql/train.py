"""`run(config, reporter)`: the one entry point of training (`mofql train`, the library and
the service's workers all call it).

Each episode runs in compiled code; between episodes Python records the metrics, tells the
reporter, offers it a checkpoint, and asks whether to stop. A run resumed from a
checkpoint ends with the same Q-sets as an uninterrupted one (see `mofql.starts`).
"""

from __future__ import annotations

import io
import json
import math
import time
from dataclasses import asdict, dataclass, field

import numba
import numpy as np

from mofql.agent import (
    QTables,
    agent_params,
    episode_work,
    grid_params,
    initial_tables,
    mean_global_hypervolume,
    new_tables,
    refresh_all,
    run_episode,
    stored_tables,
)
from mofql.config import TrainConfig
from mofql.evaluation import held_out_starts, probe
from mofql.game import OUTCOMES
from mofql.npz import npz_bytes
from mofql.policy import Policy
from mofql.starts import TrainingGames, episode_preference, evaluation_firing


@dataclass(frozen=True)
class EpisodeMetrics:
    """What one training episode produced."""

    episode: int
    steps: int
    global_hypervolume: float
    outcome: str
    episode_return: tuple[float, ...]
    # every `probe_every` episodes: the current policy's greedy outcome rates at the axis
    # preferences and the hypervolume of their returns (`mofql.evaluation.probe`)
    probe: dict[str, float] | None = None

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Checkpoint:
    """Everything needed to continue a run: the config, the episodes done, the Q-sets and
    the visit counts of their step sizes."""

    config: TrainConfig
    episodes_done: int
    total_steps: int
    tables: QTables

    def to_bytes(self) -> bytes:
        header = {
            "config": self.config.to_dict(),
            "episodes_done": self.episodes_done,
            "total_steps": self.total_steps,
        }
        return npz_bytes(
            header=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
            points=stored_tables(self.tables).points,
            counts=self.tables.counts,
            visits=self.tables.visits,
        )

    @classmethod
    def from_bytes(cls, data: bytes) -> Checkpoint:
        try:
            archive = np.load(io.BytesIO(data), allow_pickle=False)
            header = json.loads(bytes(archive["header"]).decode())
            config = TrainConfig.from_stored(header["config"])
            tables = new_tables(config.rule_grid().n_rules, config.n_actions, config.n_rays)
            points, counts = archive["points"], archive["counts"]
            # a checkpoint from before the visit counts: its runs learned at a constant alpha
            visits = archive["visits"] if "visits" in archive.files else tables.visits
        except Exception as error:  # any damage reads as one clear error
            raise ValueError(f"not a mofql checkpoint ({error})") from None
        if (
            points.shape != tables.points.shape
            or counts.shape != tables.counts.shape
            or visits.shape != tables.visits.shape
        ):
            raise ValueError("checkpoint arrays do not match its config")
        tables.points[...] = points
        tables.counts[...] = counts
        tables.visits[...] = visits
        refresh_all(tables, agent_params(config))
        return cls(config, int(header["episodes_done"]), int(header["total_steps"]), tables)


class Reporter:
    """The channel from a training run back to its caller. Override what you need.

    `checkpoint_every` > 0 makes the run call `checkpoint` every that many episodes."""

    checkpoint_every: int = 0

    def episode(self, metrics: EpisodeMetrics) -> None:
        """Called once after every episode."""

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        """Called every `checkpoint_every` episodes with the state after them."""

    def should_stop(self) -> bool:
        """Asked after every episode; True ends the run there."""
        return False


class Reporters(Reporter):
    """Several reporters as one (`mofql train`'s progress bar and its tracking, a worker's
    database and its tracking): each is told every episode, and its own checkpoints; the
    run stops when any of them asks."""

    def __init__(self, *reporters: Reporter) -> None:
        self.reporters = reporters
        self.checkpoint_every = math.gcd(*(max(0, r.checkpoint_every) for r in reporters))

    def episode(self, metrics: EpisodeMetrics) -> None:
        for reporter in self.reporters:
            reporter.episode(metrics)

    def checkpoint(self, checkpoint: Checkpoint) -> None:
        for reporter in self.reporters:
            every = reporter.checkpoint_every
            if every > 0 and checkpoint.episodes_done % every == 0:
                reporter.checkpoint(checkpoint)

    def should_stop(self) -> bool:
        # every one is asked (a list, not a generator): asking is how a reporter reads its flags
        return any([reporter.should_stop() for reporter in self.reporters])


@dataclass
class TrainResult:
    policy: Policy
    metrics: list[EpisodeMetrics]
    steps: int  # environment (physics) steps of the episodes run here
    wall_time: float  # seconds
    episodes_done: int
    stopped: bool = False  # the reporter asked to stop before the last episode
    outcome_counts: dict[str, int] = field(default_factory=dict)

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall_time if self.wall_time > 0 else 0.0


def run(
    config: TrainConfig,
    reporter: Reporter | None = None,
    resume: Checkpoint | None = None,
    threads: int = 1,
) -> TrainResult:
    """Train an MO-FQL policy with `config`; deterministic for a config (and its seed).
    `threads` > 1 spreads each step's rule updates over that many threads (at most the
    cores numba sees): the same result, sooner at large H. Run threaded trainings from one
    Python thread at a time: numba's `workqueue` layer (its fallback without OpenMP or
    TBB) does not allow concurrent use."""
    if not isinstance(config, TrainConfig):
        raise ValueError(f"config must be a TrainConfig, got {type(config).__name__}")
    if check_threads(threads) == 1:
        return _run(config, reporter, resume, threads)
    previous_threads = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        return _run(config, reporter, resume, threads)
    finally:
        numba.set_num_threads(previous_threads)


def check_threads(threads) -> int:
    """`threads` if it is a usable thread count, else a ValueError naming the limit."""
    most = int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # noqa: B009 (set at import)
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= most:
        raise ValueError(
            f"threads must be an integer from 1 to {most} (the cores), got {threads!r}"
        )
    return threads


def _run(
    config: TrainConfig, reporter: Reporter | None, resume: Checkpoint | None, threads: int
) -> TrainResult:
    reporter = reporter or Reporter()
    agent = agent_params(config)
    grid = grid_params(config)
    games = TrainingGames(config)
    if resume is not None:
        if resume.config != config:
            raise ValueError("the checkpoint was made with another training config")
        tables, first = resume.tables, resume.episodes_done
        total_steps = resume.total_steps
    else:
        tables, first, total_steps = initial_tables(config), 0, 0
    eval_rules, eval_strengths, eval_counts = evaluation_firing(config)
    policy = Policy(config, tables)  # a view of the tables, which the episodes update
    if config.probe_every:
        # the probe's starts: held out, and apart from the harness's (its stream 0)
        probe_starts = held_out_starts(config, config.probe_starts, seed=1)
    work = episode_work(agent, threads)

    metrics: list[EpisodeMetrics] = []
    outcome_counts = dict.fromkeys(OUTCOMES[1:], 0)
    steps_here = 0
    stopped = False
    began = time.perf_counter()
    episode = first
    while episode < config.episodes:
        game, start, uniforms = games.episode(episode, grid.max_fired)
        steps, outcome, episode_return = run_episode(
            tables, agent, work, game, grid, start, uniforms, episode_preference(config, episode)
        )
        hv = mean_global_hypervolume(tables, agent, eval_rules, eval_strengths, eval_counts)
        probed = None
        if config.probe_every and (episode + 1) % config.probe_every == 0:
            probed = probe(policy, probe_starts)
        record = EpisodeMetrics(
            episode=episode,
            steps=int(steps),
            global_hypervolume=float(hv),
            outcome=OUTCOMES[outcome],
            episode_return=tuple(float(v) for v in episode_return),
            probe=probed,
        )
        metrics.append(record)
        outcome_counts[record.outcome] += 1
        steps_here += record.steps
        total_steps += record.steps
        episode += 1
        reporter.episode(record)
        if reporter.checkpoint_every > 0 and episode % reporter.checkpoint_every == 0:
            reporter.checkpoint(Checkpoint(config, episode, total_steps, tables))
        if episode < config.episodes and reporter.should_stop():
            stopped = True
            break
    wall_time = time.perf_counter() - began
    return TrainResult(
        policy=policy,
        metrics=metrics,
        steps=steps_here,
        wall_time=wall_time,
        episodes_done=episode,
        stopped=stopped,
        outcome_counts=outcome_counts,
    )
