"""mofql: multi-objective fuzzy Q-learning (MO-FQL) for pursuit-evasion games."""

from __future__ import annotations

from mofql._kernel_cache import drop_stale_kernels

drop_stale_kernels()

import gymnasium  # noqa: E402

from mofql.config import TrainConfig  # noqa: E402
from mofql.policy import Policy  # noqa: E402
from mofql.train import EpisodeMetrics, Reporter, TrainResult, run  # noqa: E402

__version__ = "0.1.0"
__all__ = ["EpisodeMetrics", "Policy", "Reporter", "TrainConfig", "TrainResult", "run"]

if "mofql/PursuitEvasion-v0" not in gymnasium.registry:
    # the reward is a vector, which Gymnasium's scalar-reward checker would flag
    gymnasium.register(
        id="mofql/PursuitEvasion-v0",
        entry_point="mofql.env:PursuitEvasionEnv",
        disable_env_checker=True,
    )

if "mofql/PursuitEvasionDiscrete-v0" not in gymnasium.registry:
    # the same game with the steering as an index into config.actions, for discrete agents
    gymnasium.register(
        id="mofql/PursuitEvasionDiscrete-v0",
        entry_point="mofql.env:discrete_pursuit_evasion",
        disable_env_checker=True,
    )
