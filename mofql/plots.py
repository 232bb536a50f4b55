"""Figures (matplotlib, the optional `plot` extra), as in the paper:

- `trajectories_figure`: rollouts from one start for a grid of preferences (the paper's
  "PEG trajectories under different sampling angles"), target green, obstacle grey;
- `front_figure`: the learned front at a state in 3-D, the fired rules' front points
  coloured by action and each ray's global Q;
- `curve_figure`: global hypervolume per episode (a learning curve), and beside it the
  training-time probes of the policy (outcome rates at the axis preferences, return
  hypervolume);
- `sweep_figure`: final global hypervolume against H for each tau and for each gamma
  (the paper's two sweep figures, mean and spread over seeds) and the time table;
- `synthetic_figure`: the convex / plane / concave fronts with their hypervolumes.

Each returns a matplotlib Figure; `png(figure)` renders it."""

from __future__ import annotations

import io
import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mofql.config import TrainConfig

# the paper's grid of preferences
PAPER_PHIS = (math.pi / 2, 3 * math.pi / 8, math.pi / 4, math.pi / 8, 0.0)
PAPER_THETAS = (math.pi / 4, 3 * math.pi / 16, math.pi / 8, math.pi / 16, 0.0)


class FiguresUnavailable(ValueError):
    """matplotlib is not installed."""


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError:
        raise FiguresUnavailable("figures need matplotlib: pip install 'mofql[plot]'") from None
    matplotlib.use("Agg")  # files only; no display needed
    import matplotlib.pyplot as plt

    return plt


def png(figure: Any) -> bytes:
    """The figure as PNG bytes (and the figure closed)."""
    plt = _pyplot()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    return buffer.getvalue()


def _angle(value: float) -> str:
    """An angle as a fraction of pi, as the paper labels them."""
    for denominator in (1, 2, 4, 8, 16):
        numerator = value * denominator / math.pi
        if abs(numerator - round(numerator)) < 1e-9:
            n = round(numerator)
            if n == 0:
                return "0"
            return f"{'' if n == 1 else n}π/{denominator}" if denominator > 1 else f"{n}π"
    return f"{value:.3f}"


def draw_trajectory(ax: Any, config: TrainConfig, trajectory: np.ndarray, label: str = "") -> None:
    """Evader (blue) and pursuer (red) paths of a `(steps + 1, 6)` trajectory on `ax`."""
    from matplotlib.patches import Circle

    for (x, y, radius), colour, alpha, name in (
        ((config.target_x, config.target_y, config.target_radius), "tab:green", 0.35, "target"),
        ((config.obstacle_x, config.obstacle_y, config.obstacle_radius), "grey", 0.8, "obstacle"),
    ):
        ax.add_patch(Circle((x, y), radius, color=colour, alpha=alpha, label=name))
    ax.plot(trajectory[:, 0], trajectory[:, 1], color="tab:blue", label="evader")
    ax.plot(trajectory[:, 3], trajectory[:, 4], color="tab:red", linestyle="--", label="pursuer")
    ax.plot(trajectory[0, [0, 3]], trajectory[0, [1, 4]], "k.", markersize=5)
    ax.set_xlim(0, config.arena_width)
    ax.set_ylim(0, config.arena_height)
    ax.set_aspect("equal")
    if label:
        ax.set_title(label, fontsize=8)


def trajectory_figure(config: TrainConfig, trajectory: Any, outcome: str, title: str = "") -> Any:
    """One rollout in the arena."""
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
    return figure


def save_trajectory(
    path: str | os.PathLike[str],
    config: TrainConfig,
    trajectory: Any,
    outcome: str,
    title: str = "",
) -> None:
    """Write a PNG of one rollout."""
    with open(path, "wb") as f:
        f.write(png(trajectory_figure(config, trajectory, outcome, title)))


def trajectories_figure(
    policy: Any,
    start: np.ndarray,
    thetas: Sequence[float] = PAPER_THETAS,
    phis: Sequence[float] = PAPER_PHIS,
) -> Any:
    """Greedy rollouts of `policy` from `start`: a row per phi, a column per theta."""
    plt = _pyplot()
    figure, axes = plt.subplots(
        len(phis), len(thetas), figsize=(2.3 * len(thetas), 2.3 * len(phis)), squeeze=False
    )
    for r, phi in enumerate(phis):
        for c, theta in enumerate(thetas):
            rollout = policy.rollout(start, theta, phi)
            label = f"θ={_angle(theta)} φ={_angle(phi)}\n{rollout.outcome} ({rollout.steps})"
            draw_trajectory(axes[r][c], policy.config, rollout.trajectory, label)
            axes[r][c].set_xticks([])
            axes[r][c].set_yticks([])
    figure.suptitle("Trajectories: rows phi, columns theta (evader blue, pursuer red)")
    figure.tight_layout()
    return figure


def front_figure(policy: Any, observation: np.ndarray) -> Any:
    """The fired rules' fronts `Q*_l` at `observation`, coloured by action, with each
    training ray's global `Q*_i(x)` as a black star."""
    from mofql.fuzzy import fire

    plt = _pyplot()
    figure = plt.figure(figsize=(6.5, 5.5))
    ax = figure.add_subplot(projection="3d")
    rules, _ = fire(policy.grid, observation)
    steering = policy.config.actions
    cmap = plt.get_cmap("viridis", len(steering))
    for rule in rules.tolist():
        points, actions = policy.front(rule)
        ax.scatter(*points.T, c=[cmap(a) for a in actions], s=14, alpha=0.7)
    q = policy.global_q(observation)
    ax.scatter(*q.T, marker="*", s=90, color="black", label="global Q per ray")
    for a, value in enumerate(steering):
        ax.scatter([], [], [], color=cmap(a), label=f"action {a} ({value:+.2f} rad)")
    ax.set_xlabel("Q_EP (evade)")
    ax.set_ylabel("Q_ET (target)")
    ax.set_zlabel("Q_EO (obstacle)")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Learned front at the state: fired rules' Q*_l by action", fontsize=9)
    return figure


def curve_figure(
    hypervolumes: Sequence[float],
    title: str = "",
    probes: Sequence[tuple[int, Mapping[str, float]]] = (),
    probe_every: int = 0,
    probe_starts: int = 0,
) -> Any:
    """Global hypervolume per episode, with a moving average; beside it the probes of the
    policy during training (`(episode, probe)` pairs, `mofql.evaluation.probe`): the rate
    of the wanted outcome at each axis preference, and the return hypervolume on an axis of
    its own. Without probes the second panel says why there are none."""
    plt = _pyplot()
    values = np.asarray(hypervolumes, dtype=np.float64)
    figure, (ax, probe_ax) = plt.subplots(1, 2, figsize=(12.5, 4.4))
    ax.plot(values, color="tab:blue", alpha=0.4, linewidth=0.8, label="per episode")
    window = max(1, len(values) // 20)
    if len(values) >= window > 1:
        smooth = np.convolve(values, np.ones(window) / window, mode="valid")
        ax.plot(
            np.arange(window - 1, len(values)), smooth, color="tab:blue", label=f"mean of {window}"
        )
    ax.set_xlabel("episode")
    ax.set_ylabel("global hypervolume (m³)")
    ax.set_title("Global hypervolume of the learned Q-sets", fontsize=9)
    ax.legend(fontsize=8)

    if not probes:
        if probe_every == 0:
            why = "No probes: this job trains without them (probe_every = 0)."
        else:
            why = (
                f"No probe in these {len(values)} episodes:\n"
                f"the policy is probed once every {probe_every} episodes."
            )
        probe_ax.axis("off")
        probe_ax.text(
            0.5,
            0.5,
            why,
            ha="center",
            va="center",
            fontsize=10,
            transform=probe_ax.transAxes,
            bbox={"boxstyle": "round", "facecolor": "whitesmoke", "edgecolor": "lightgrey"},
        )
        probe_ax.set_title("Probe of the current policy", fontsize=9)
    else:
        probe_ax.set_xlabel("episode")
        probe_ax.set_xlim(ax.get_xlim())
        episodes = [episode for episode, _ in probes]
        marker = len(probes) <= 60  # markers only while they stay apart
        for key, label, colour, symbol in (
            ("target_only.target", "target only: reached the target", "tab:green", "o"),
            ("obstacle_only.collision", "obstacle only: hit the obstacle", "dimgrey", "s"),
            ("evade_only.captured", "evade only: captured", "tab:red", "^"),
        ):
            probe_ax.plot(
                episodes,
                [probe[key] for _, probe in probes],
                color=colour,
                marker=symbol if marker else None,
                markersize=4,
                label=label,
            )
        probe_ax.set_ylim(-0.03, 1.03)
        probe_ax.set_ylabel(f"rate over {probe_starts} held-out starts" if probe_starts else "rate")
        hv_ax = probe_ax.twinx()
        hv_ax.plot(
            episodes,
            [probe["return_hypervolume"] for _, probe in probes],
            color="tab:purple",
            linestyle="--",
            marker="D" if marker else None,
            markersize=3,
            label="return hypervolume (right axis)",
        )
        hv_ax.set_ylabel("return hypervolume (m³)", color="tab:purple")
        hv_ax.tick_params(axis="y", colors="tab:purple")
        every = f" every {probe_every} episodes" if probe_every else ""
        probe_ax.set_title(f"Probe of the current policy{every}, greedy", fontsize=9)
        handles = [*probe_ax.get_lines(), *hv_ax.get_lines()]
        # below the axes: the rates span the panel's height, a legend inside covers them
        probe_ax.legend(
            handles,
            [h.get_label() for h in handles],
            fontsize=7,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.16),
            ncol=2,
        )
    figure.suptitle(title or "Learning curve", fontsize=10)
    figure.tight_layout()
    return figure


def sweep_figure(cells: Sequence[dict[str, Any]]) -> Any:
    """From sweep cells (`values` with n_rays, tau, gamma; a final hypervolume; a wall
    time): final global hypervolume against H for each tau (at the default gamma, 0.9, as
    in the paper's figure, or the most common gamma when the sweep has no such cell) and
    for each gamma (at the default tau, 2, likewise; on a log scale when the values span
    more than a decade), mean over the other fields (seeds) with their min-max spread, and
    the mean wall time per (H, tau) as a table."""
    plt = _pyplot()
    rows = [
        (c["config"]["n_rays"], c["config"]["tau"], c["config"]["gamma"], c["hv"], c["wall"])
        for c in cells
        if c.get("hv") is not None
    ]
    if not rows:
        raise ValueError("no finished cell to draw")
    figure, axes = plt.subplots(1, 3, figsize=(15, 4.2))

    defaults = TrainConfig.preset("paper")  # the paper's slices: its gamma and tau

    def fixed_value(index: int, default: float) -> float:
        counts: dict[float, int] = defaultdict(int)
        for row in rows:
            counts[row[index]] += 1
        return default if default in counts else max(counts, key=lambda k: counts[k])

    panels = ((1, 2, "tau", defaults.gamma), (2, 1, "gamma", defaults.tau))
    for ax, (vary, fixed, label, default) in zip(axes[:2], panels, strict=True):
        keep = fixed_value(fixed, default)
        groups: dict[tuple[float, int], list[float]] = defaultdict(list)
        for row in rows:
            if row[fixed] == keep:
                groups[(row[vary], row[0])].append(row[3])
        for value in sorted({k[0] for k in groups}):
            hs = sorted(h for v, h in groups if v == value)
            means = [np.mean(groups[(value, h)]) for h in hs]
            low = [np.min(groups[(value, h)]) for h in hs]
            high = [np.max(groups[(value, h)]) for h in hs]
            ax.plot(hs, means, marker="o", label=f"{label} = {value:g}")
            ax.fill_between(hs, low, high, alpha=0.15)
        drawn = [v for vs in groups.values() for v in vs]
        if min(drawn) > 0 and max(drawn) > 10 * min(drawn):
            ax.set_yscale("log")
        other = "gamma" if label == "tau" else "tau"
        ax.set_title(f"Final global HV against H, per {label} ({other} = {keep:g})", fontsize=9)
        ax.set_xlabel("H (rays)")
        ax.set_ylabel("global hypervolume")
        # below the axes: the lines span the panel's width, a legend inside would cover one
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=5)
    times: dict[tuple[int, float], list[float]] = defaultdict(list)
    for h, tau, _, _, wall in rows:
        times[(h, tau)].append(wall)
    hs = sorted({k[0] for k in times})
    taus = sorted({k[1] for k in times})
    table = [[f"{np.mean(times[(h, t)]):.0f}" if (h, t) in times else "" for t in taus] for h in hs]
    axes[2].axis("off")
    axes[2].table(
        cellText=table,
        rowLabels=[f"H={h}" for h in hs],
        colLabels=[f"τ={t:g}" for t in taus],
        loc="center",
    )
    axes[2].set_title("Mean wall time per job (s)", fontsize=9)
    figure.tight_layout()
    return figure


def synthetic_figure(seed: int = 9) -> Any:
    """The convex, plane and concave synthetic sets, front points highlighted, with the
    hypervolume of each front from the origin."""
    from mofql.pareto import hypervolume, non_dominated
    from mofql.synthetic import KINDS, synthetic_points

    plt = _pyplot()
    figure = plt.figure(figsize=(13, 4.5))
    for i, kind in enumerate(KINDS):
        points, _ = synthetic_points(kind, seed=seed)
        front = non_dominated(points)
        ax = figure.add_subplot(1, 3, i + 1, projection="3d")
        ax.scatter(*points.T, s=4, color="lightgrey")
        ax.scatter(*front.T, s=8, color="tab:red")
        ax.set_title(
            f"{kind}: {len(front)} of {len(points)} on the front, "
            f"HV {hypervolume(front, [0, 0, 0]):.4f}",
            fontsize=9,
        )
    figure.tight_layout()
    return figure
