"""What a training run will cost before it runs: memory and time, as upper bounds.

`estimate(config)` counts what the run allocates (its Q-tables, the serialised copies of a
checkpoint or policy file, the per-episode metrics, the evaluation starts' firing) and
bounds the work by assuming every episode lasts `max_steps` and every Q-set holds its H
points. The time is that work at per-operation rates measured on this project's machine
(docs/performance.md, "Cost estimates", compares the estimates with measured runs): an
upper bound on one core, typically a few times the real time, since most episodes end
early. The final evaluation's planning (its yardstick against the planner,
`mofql.quality.yardstick.evaluation_planning_seconds`, at most 120 s) is in the time,
and its plans (`evaluation_planning_bytes`) in the memory.
It is what the service refuses over-large jobs by, before they run.
"""

from __future__ import annotations

from dataclasses import dataclass

from mofql.config import TrainConfig
from mofql.quality.harness import preferences
from mofql.quality.stored import EVALUATION_STARTS
from mofql.quality.yardstick import evaluation_planning_bytes, evaluation_planning_seconds

# --- memory (bytes) ---
_FLOAT = 8
# per rule, per action and ray: the points (3 floats) and the front's points and actions
# (3 floats, one integer); per rule and action: the count, the hypervolume and the visits;
# per rule and ray: the best point (3 floats) and its action; per rule: the front's count
# (mofql.agent)
_TABLE_PER_POINT = (3 + 3 + 1) * _FLOAT
_TABLE_PER_ACTION = 3 * _FLOAT
_TABLE_PER_RAY = 4 * _FLOAT
_TABLE_PER_RULE = _FLOAT
# a checkpoint or policy file holds the points and counts (np.savez), at most uncompressed;
# a checkpoint also the visits
_FILE_PER_POINT = 3 * _FLOAT
_FILE_PER_ACTION = 2 * _FLOAT
# copies of a file alive at once while it is stored: the bytes and the database's copy
_FILE_COPIES = 2
# an episode's metrics kept in memory (measured: about 380 bytes), a probe's (about 2 KB)
_METRIC_BYTES = 512
_PROBE_BYTES = 2048
# an evaluation start's firing: a rule index and a strength per fired rule
_FIRING_BYTES = 2 * _FLOAT

# --- time (seconds per operation, measured on one core, rounded up) ---
# a Q-set update of one fired rule: the candidates (n_actions x H) and the pruning (H x H)
_UPDATE_SECONDS = 0.15e-6
# the mean global hypervolume after each episode: per evaluation start, fired rule and point
_GLOBAL_HV_SECONDS = 0.005e-6
# a greedy physics step of the batched play of probes and the final evaluation: per fired
# rule and front point
_GREEDY_SECONDS = 0.004e-6
# the final evaluation (evaluate_policy): its held-out starts x its preferences
_EVALUATION_EPISODES = EVALUATION_STARTS * len(preferences())


@dataclass(frozen=True)
class Cost:
    """Upper bounds of one training run of a config."""

    table_bytes: int  # the Q-tables (what a loaded policy holds in memory)
    policy_bytes: int  # a checkpoint or policy file, uncompressed
    memory_bytes: int  # the run's peak: tables, stored copies, metrics, evaluation firing
    decisions: int  # episodes x decisions of a max_steps episode
    seconds: float  # on one core, at the measured rates

    def describe(self) -> str:
        """`about 1.2 GiB of memory and 3.4 hours of one core`, for messages."""
        return f"about {format_bytes(self.memory_bytes)} of memory and {_duration(self.seconds)}"


def table_bytes(n_rules: int, n_actions: int, n_rays: int) -> int:
    """The bytes of the Q-tables of a grid of `n_rules` rules (`mofql.agent.new_tables`)."""
    per_rule = (
        n_actions * n_rays * _TABLE_PER_POINT
        + n_actions * _TABLE_PER_ACTION
        + n_rays * _TABLE_PER_RAY
        + _TABLE_PER_RULE
    )
    return n_rules * per_rule


def estimate(config: TrainConfig) -> Cost:
    """The memory and time `config` can take at most (see the module's docstring)."""
    if not isinstance(config, TrainConfig):
        raise ValueError(f"config must be a TrainConfig, got {type(config).__name__}")
    rules, actions, rays = config.rule_count(), config.n_actions, len(config.ray_angles)
    fired = config.rule_grid().max_fired
    tables = table_bytes(rules, actions, rays)
    policy = rules * actions * (rays * _FILE_PER_POINT + _FILE_PER_ACTION)
    probes = config.episodes // config.probe_every if config.probe_every else 0
    memory = (
        tables
        + _FILE_COPIES * policy
        + config.episodes * _METRIC_BYTES
        + probes * _PROBE_BYTES
        + config.eval_starts * fired * _FIRING_BYTES
        + evaluation_planning_bytes(config, EVALUATION_STARTS)
    )
    decisions = config.episodes * config.max_decisions
    front = actions * rays  # the points of a rule's front
    greedy_steps = (probes * config.probe_starts * 3 + _EVALUATION_EPISODES) * config.max_steps
    seconds = (
        decisions * fired * (front + rays * rays) * _UPDATE_SECONDS
        + config.episodes * config.eval_starts * fired * front * _GLOBAL_HV_SECONDS
        + greedy_steps * fired * front * _GREEDY_SECONDS
        + evaluation_planning_seconds(config, EVALUATION_STARTS)
    )
    return Cost(tables, policy, memory, decisions, seconds)


def format_bytes(n: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError  # unreachable


def _duration(seconds: float) -> str:
    for unit, size in (("days", 86400), ("hours", 3600), ("minutes", 60)):
        if seconds >= size:
            return f"{seconds / size:.1f} {unit} of one core"
    return f"{seconds:.1f} seconds of one core"
