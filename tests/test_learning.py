"""Learning is real: with the project's default settings the learned policies differ by
preference in the direction the paper claims (docs/algorithm.md, "Learning rate")."""

from __future__ import annotations

from mofql.config import TrainConfig
from mofql.evaluation import evaluate, leaning_groups
from mofql.starts import evaluation_starts
from mofql.train import run


def test_default_training_separates_the_preferences_as_the_paper_claims():
    config = TrainConfig()  # the project defaults: 1000 episodes, H = 10, alpha = 0.2
    result = run(config)
    starts = evaluation_starts(config.replace(eval_starts=100, eval_seed=777))
    groups = leaning_groups(evaluate(result.policy, None, starts))
    evade, target, obstacle = groups["evade"], groups["target"], groups["obstacle"]
    # a target-leaning ray reaches the target more often than an evade-leaning one
    assert target["target_rate"] >= 2 * evade["target_rate"]
    assert target["target_rate"] - evade["target_rate"] >= 0.05
    # obstacle-leaning rays keep a larger least distance to the obstacle
    assert obstacle["mean_min_obstacle_distance"] >= target["mean_min_obstacle_distance"] + 0.1
    assert obstacle["collision_rate"] < target["collision_rate"]
