"""Figures (matplotlib, the optional `plot` extra): a rollout's trajectory in the arena,
the target region green and the obstacle grey, as in the paper's trajectory figure."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from mofql.config import TrainConfig


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise ValueError("figures need matplotlib: pip install 'mofql[plot]'") from None
    matplotlib.use("Agg")  # files only; no display needed
    import matplotlib.pyplot as plt

    return plt


def draw_trajectory(ax: Any, config: TrainConfig, trajectory: np.ndarray, label: str = "") -> None:
    """Evader (blue) and pursuer (red) paths of a `(steps + 1, 6)` trajectory on `ax`."""
    from matplotlib.patches import Circle

    ax.add_patch(
        Circle(
            (config.target_x, config.target_y),
            config.target_radius,
            color="tab:green",
            alpha=0.35,
            label="target",
        )
    )
    ax.add_patch(
        Circle(
            (config.obstacle_x, config.obstacle_y),
            config.obstacle_radius,
            color="grey",
            alpha=0.8,
            label="obstacle",
        )
    )
    ax.plot(trajectory[:, 0], trajectory[:, 1], color="tab:blue", label="evader")
    ax.plot(trajectory[:, 3], trajectory[:, 4], color="tab:red", linestyle="--", label="pursuer")
    ax.plot(trajectory[0, [0, 3]], trajectory[0, [1, 4]], "k.", markersize=6)
    ax.set_xlim(0, config.arena_width)
    ax.set_ylim(0, config.arena_height)
    ax.set_aspect("equal")
    if label:
        ax.set_title(label, fontsize=9)


def save_trajectory(
    path: str | os.PathLike, config: TrainConfig, trajectory: Any, outcome: str, title: str = ""
) -> None:
    """Write a PNG of one rollout."""
    plt = _pyplot()
    trajectory = np.asarray(trajectory, dtype=np.float64)
    if trajectory.ndim != 2 or trajectory.shape[1] != 6:
        raise ValueError(f"a trajectory is (steps + 1, 6) game states, got {trajectory.shape}")
    figure, ax = plt.subplots(figsize=(5, 5))
    draw_trajectory(ax, config, trajectory, title or f"{outcome} after {len(trajectory) - 1} steps")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
