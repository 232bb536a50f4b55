"""mofql: multi-objective fuzzy Q-learning (MO-FQL) for pursuit-evasion games."""

from __future__ import annotations

import gymnasium

from mofql.config import TrainConfig
from mofql.policy import Policy
from mofql.train import EpisodeMetrics, Reporter, TrainResult, run

__version__ = "0.1.0"
__all__ = ["EpisodeMetrics", "Policy", "Reporter", "TrainConfig", "TrainResult", "run"]

if "mofql/PursuitEvasion-v0" not in gymnasium.registry:
    # the reward is a vector, which Gymnasium's scalar-reward checker would flag
    gymnasium.register(
        id="mofql/PursuitEvasion-v0",
        entry_point="mofql.env:PursuitEvasionEnv",
        disable_env_checker=True,
    )
