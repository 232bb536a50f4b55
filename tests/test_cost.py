"""mofql.cost: what a training run will need, estimated before it runs."""

from __future__ import annotations

import math

import pytest

from mofql.agent import initial_tables
from mofql.config import TrainConfig
from mofql.cost import estimate, format_bytes
from mofql.quality.yardstick import (
    EVALUATION_PLANNER,
    EVALUATION_PLANNING_SECONDS,
    controller_seconds,
    evaluation_planning_bytes,
    evaluation_planning_seconds,
    planning_seconds,
)
from mofql.train import run
from tests.configs import paper_game

SHAPES = [
    {},
    {"n_rays": 3, "n_actions": 2},
    {"inputs": "paper", "distance_sets": 3, "angle_sets": 4, "n_actions": 11, "n_rays": 17},
    {
        "inputs": "bearings_obstacle",
        "distance_sets": 2,
        "bearing_sets": 3,
        "n_rays": 1,
        "ray_layout": "spread",
    },
]


@pytest.mark.parametrize("values", SHAPES, ids=lambda v: ",".join(map(str, v.values())))
def test_the_table_estimate_is_what_training_allocates(values):
    config = TrainConfig(**values)
    tables = initial_tables(config)
    assert estimate(config).table_bytes == sum(array.nbytes for array in tables)


def test_the_policy_file_is_at_most_its_estimate():
    for config in (TrainConfig(episodes=20, n_rays=4), paper_game().replace(episodes=20)):
        data = run(config).policy.to_bytes()
        cost = estimate(config)
        assert len(data) <= cost.policy_bytes
        assert cost.memory_bytes > cost.table_bytes + 2 * cost.policy_bytes


def test_the_estimate_grows_with_what_the_run_does():
    base = TrainConfig(episodes=100)
    cost = estimate(base)
    assert cost.decisions == 100 * math.ceil(base.max_steps / base.decision_interval)
    for change in (
        {"episodes": 200},
        {"max_steps": 500},  # 800 would pass the planning cap: no yardstick, less time
        {"n_rays": 20},
        {"n_actions": 9},
        {"eval_starts": 1000},
        {"decision_interval": 1},
    ):
        assert estimate(base.replace(**change)).seconds > cost.seconds, change
    # memory: the tables with rules, actions and rays; the metrics with episodes (the rules
    # cost memory, not time: a decision updates the fired rules only)
    for change in ({"n_rays": 20}, {"n_actions": 9}, {"distance_sets": 8}):
        assert estimate(base.replace(**change)).memory_bytes > cost.memory_bytes, change
    assert estimate(base.replace(episodes=100_000)).memory_bytes > cost.memory_bytes + 40e6


def test_the_issues_46_gb_job_is_estimated_as_such():
    # 20^3 x 6 = 48,000 rules, 101 actions, H = 200: two arrays of 48000 x 101 x 200 x 3
    # float64 alone are 2 x 23.3 GB
    config = TrainConfig(
        inputs="paper", distance_sets=20, angle_sets=6, n_actions=101, n_rays=200, episodes=1
    )
    cost = estimate(config)
    assert cost.table_bytes > 2 * 48_000 * 101 * 200 * 3 * 8
    assert "GiB of memory" in cost.describe()


def test_estimate_refuses_what_is_not_a_config():
    with pytest.raises(ValueError, match="TrainConfig"):
        estimate({"episodes": 3})  # type: ignore[arg-type]


def test_sizes_read_as_people_write_them():
    assert format_bytes(512) == "512 bytes"
    assert format_bytes(2 * 1024**3) == "2.0 GiB"
    assert format_bytes(1536 * 1024) == "1.5 MiB"


def test_the_time_counts_the_evaluations_planning_within_its_cap():
    # a default job's evaluation plans its 200 starts for the 28 preferences and 2 decisions,
    # and plays the controllers from them for each of the three
    base = TrainConfig(episodes=100)
    planning = evaluation_planning_seconds(base, 200)
    beam = planning_seconds(base, 200, 30, EVALUATION_PLANNER)
    assert planning == beam + 3 * controller_seconds(base, 200) > beam > 0
    assert estimate(base).seconds > planning
    # twice the physics steps an episode may take: planning would pass the cap, so the
    # evaluation plans nothing and the estimate counts nothing for it
    long = base.replace(max_steps=2 * base.max_steps)
    assert planning_seconds(long, 200, 30, EVALUATION_PLANNER) > EVALUATION_PLANNING_SECONDS
    assert evaluation_planning_seconds(long, 200) == 0.0
    # its plans are in the memory: 30 plans a start, 80 one-byte decisions and 88 bytes of
    # figures each, twice (the copy written to the plan cache); none when it plans nothing
    assert evaluation_planning_bytes(base, 200) == 2 * 30 * 200 * (80 + 88)
    assert evaluation_planning_bytes(long, 200) == 0
    # the least time step there is (5e-324 s, which the schema allows): the controllers'
    # lookahead has no end, so the evaluation plans nothing, and the estimate says so
    # (it once raised OverflowError: a 500 to POST /v1/jobs)
    tiny = base.replace(dt=5e-324)
    assert controller_seconds(tiny, 200) == math.inf
    assert evaluation_planning_seconds(tiny, 200) == 0.0
    assert math.isfinite(estimate(tiny).seconds)
