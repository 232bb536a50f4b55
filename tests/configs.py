"""Configs of the tests that check a mechanism of the paper's game or engine."""

from __future__ import annotations

from typing import Any

from mofql.config import TrainConfig


def paper_game(**overrides: Any) -> TrainConfig:
    """The paper's game and agent (`TrainConfig.preset("paper")`: a decision every physics
    step, leaving the arena ends the episode, the inputs [d_ET, d_EP, d_EO, b_E], the ray
    measure, Boltzmann exploration) at the project's learning rate 0.2, with `overrides`:
    what `TrainConfig(**overrides)` was before the project's defaults changed."""
    return TrainConfig.preset("paper", **{"alpha": 0.2, **overrides})
