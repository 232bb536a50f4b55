"""Learning is real: with the project's default settings the served policy does what each
preference asks, measured as the quality harness does (docs/quality.md): greedy episodes
from held-out starts, beside the full-state go-to-target controller on the same starts."""

from __future__ import annotations

import pytest

from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.evaluation import AXES, DISCOUNT, held_out_starts, measurement_config, play_preferences
from mofql.rollouts import play_batch
from mofql.train import run

pytestmark = pytest.mark.slow  # trains the default policy for real


def test_the_default_policy_does_what_each_preference_asks():
    config = TrainConfig().replace(probe_every=0)  # the defaults; probes change nothing
    policy = run(config).policy
    game = measurement_config(config)
    starts = held_out_starts(game, 100)
    names = ("evade only", "target only", "obstacle only")
    episodes = play_preferences(policy, [AXES[n] for n in names], starts, DISCOUNT)
    evade, target, obstacle = (episodes.outcome_rates(p) for p in range(3))
    controller = play_batch(game, starts, DISCOUNT, controller=CONTROLLERS["go_to_target"])
    # target only: about as often at the target as the controller that sees positions
    # (measured: 57% against the controller's 59% from these starts; evade only 1%)
    assert target["target"] >= controller.outcome_rates(0)["target"] - 0.1
    assert target["target"] >= evade["target"] + 0.3
    # obstacle only: never collides, and keeps farther from the obstacle than target only
    # (measured: least distance 2.94 m against 1.36 m)
    assert obstacle["collision"] == 0
    least = episodes.least_obstacle_distance.mean(axis=1)
    assert least[2] >= least[1] + 0.3
