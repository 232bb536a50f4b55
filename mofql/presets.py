"""The presets of `TrainConfig.preset`: their names, and the values of the paper's.

Plain data, importing nothing, so that the command line offers `--preset` without loading
the learner (numba)."""

from __future__ import annotations

from typing import Any

PRESETS = ("default", "paper")
# set explicitly so that a change of the project's defaults leaves the paper preset the paper
PAPER_PRESET: dict[str, Any] = {
    "episodes": 1000,
    "alpha": 0.01,
    "decision_interval": 1,
    "arena_edge": "end",
    "preference_measure": "ray",
    "inputs": "paper",
    "exploration": "boltzmann",
    "tau": 2.0,
    "gamma": 0.9,
    "n_rays": 10,
    "ray_layout": "spread",
    "alpha_decay": 0.0,
    "train_scenarios": (),
}
