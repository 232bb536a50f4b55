"""mofql: multi-objective fuzzy Q-learning (MO-FQL) for pursuit-evasion games."""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from mofql._kernel_cache import drop_stale_kernels

drop_stale_kernels()

import gymnasium  # noqa: E402

if TYPE_CHECKING:
    from mofql.config import TrainConfig
    from mofql.policy import Policy
    from mofql.train import EpisodeMetrics, Reporter, TrainResult, run

__version__ = "0.1.0"
__all__ = ["EpisodeMetrics", "Policy", "Reporter", "TrainConfig", "TrainResult", "run"]

# where each public name lives; it is imported at first use, so that `import mofql` (and
# with it every `mofql` command's start-up) does not load numba and the learner
_HOMES = {
    "TrainConfig": "mofql.config",
    "Policy": "mofql.policy",
    "EpisodeMetrics": "mofql.train",
    "Reporter": "mofql.train",
    "TrainResult": "mofql.train",
    "run": "mofql.train",
}


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'mofql' has no attribute {name!r}")
    return getattr(import_module(_HOMES[name]), name)


# TrainConfig().max_decisions (max_steps 400 at decision_interval 5), written out: importing
# the config would load the kernels; tests/test_env.py checks the two agree. gymnasium.make's
# TimeLimit then ends an episode where the env's own timeout does (mofql.env's docstring)
_MAX_EPISODE_STEPS = 80

if "mofql/PursuitEvasion-v0" not in gymnasium.registry:
    # the reward is a vector, which Gymnasium's scalar-reward checker would flag
    gymnasium.register(
        id="mofql/PursuitEvasion-v0",
        entry_point="mofql.env:PursuitEvasionEnv",
        max_episode_steps=_MAX_EPISODE_STEPS,
        disable_env_checker=True,
    )

if "mofql/PursuitEvasionDiscrete-v0" not in gymnasium.registry:
    # the same game with the steering as an index into config.actions, for discrete agents
    gymnasium.register(
        id="mofql/PursuitEvasionDiscrete-v0",
        entry_point="mofql.env:discrete_pursuit_evasion",
        max_episode_steps=_MAX_EPISODE_STEPS,
        disable_env_checker=True,
    )
