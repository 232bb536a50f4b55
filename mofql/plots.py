"""Figures (matplotlib, the optional `plot` extra), as in the paper, each meant to be read
on its own: axes in their units, the start and the preference in the title, a legend that
covers nothing.

- `trajectory_figure` (`save_trajectory`): one rollout, titled with its preference, its
  outcome and its start;
- `ArenaFrames`: the same arena as a game is played, a picture (RGB array) per step, for
  the Gymnasium environment's `render`;
- `trajectories_figure`: rollouts from one start for the paper's grid of preferences, rows
  theta and columns phi as in docs/algorithm.md's table, with a row theta = pi/2 above the
  paper's that holds evade only (phi = 0) and target only (phi = pi/2); theta = 0 is
  obstacle only;
- `front_figure`: the learned trade-offs at a state as three 2-D projections (evade against
  target, evade against obstacle, target against obstacle): the fired rules' front points
  coloured by steering, each training ray's global Q, and what one preference picks;
- `curve_figure`: global hypervolume per episode (a learning curve), and beside it the
  training-time probes of the policy (outcome rates at the axis preferences, return
  hypervolume);
- `sweep_figure`: the normalised expected utility of each cell's policy, the final global
  hypervolume of its Q-sets and the wall time against each field a sweep varied (the other
  varied fields as series, the seeds as spread);
- `synthetic_figure`: the convex / plane / concave fronts with their hypervolumes.

Each `*_figure` returns a matplotlib Figure; `png(figure)` renders it."""

from __future__ import annotations

import io
import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from mofql.config import TrainConfig
from mofql.paper import PAPER_PHIS, PAPER_THETAS  # the paper's grid, rows theta

# the trajectory grid's rows: above the paper's, theta = pi/2, the row that holds evade
# only (phi = 0) and target only (phi = pi/2); its last row, theta = 0, is obstacle only
GRID_THETAS = (math.pi / 2, *PAPER_THETAS)

# what each objective's Q-value sums: the rewards are distance changes (docs/algorithm.md)
OBJECTIVE_LABELS = (
    "evade: Q_EP (m)\npursuer distance gained",
    "target: Q_ET (m)\ntarget distance closed",
    "obstacle: Q_EO (m)\nobstacle clearance gained",
)
EVADER_COLOUR, PURSUER_COLOUR = "tab:blue", "tab:red"
TARGET_COLOUR, OBSTACLE_COLOUR = "tab:green", "grey"


class FiguresUnavailable(ValueError):
    """matplotlib is not installed."""


def load_matplotlib() -> Any:
    """matplotlib, or `FiguresUnavailable` when it is not installed."""
    try:
        import matplotlib
    except ImportError:
        raise FiguresUnavailable("figures need matplotlib: pip install 'mofql[plot]'") from None
    return matplotlib


def load_pyplot() -> Any:
    matplotlib = load_matplotlib()
    matplotlib.use("Agg")  # files only; no display needed
    # every string is drawn as it is: a user's job name "$\\foo$" is text, not math text
    # that fails to parse (no figure here writes math text)
    matplotlib.rcParams["text.parse_math"] = False
    import matplotlib.pyplot as plt

    return plt


def png(figure: Any) -> bytes:
    """The figure as PNG bytes (and the figure closed)."""
    plt = load_pyplot()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    return buffer.getvalue()


def angle_label(value: float) -> str:
    """An angle as a fraction of pi, as the paper labels them."""
    for denominator in (1, 2, 4, 8, 16):
        numerator = value * denominator / math.pi
        if abs(numerator - round(numerator)) < 1e-9:
            n = round(numerator)
            if n == 0:
                return "0"
            return f"{'' if n == 1 else n}π/{denominator}" if denominator > 1 else f"{n}π"
    return f"{value:.3f}"


def _axis_preference(theta: float, phi: float) -> str | None:
    """ "evade only", "target only" or "obstacle only" when `(theta, phi)` asks for one
    objective alone (theta = 0 whatever phi), else None."""
    from mofql.evaluation import AXES
    from mofql.pareto import ray_direction

    direction = ray_direction(theta, phi)
    for name, (t, p) in AXES.items():
        if np.allclose(direction, ray_direction(t, p), rtol=0, atol=1e-9):
            return name
    return None


def _preference(theta: float, phi: float) -> str:
    text = f"θ = {angle_label(theta)}, φ = {angle_label(phi)}"
    name = _axis_preference(theta, phi)
    return f"{text} ({name})" if name else text


def _state(state: np.ndarray) -> str:
    """A game state in words: both players' positions (m) and headings (rad and degrees)."""
    ex, ey, eh, px, py, ph = (float(v) for v in state)
    return (
        f"evader at ({ex:.2f}, {ey:.2f}) m heading {eh:.2f} rad ({math.degrees(eh):.0f}°), "
        f"pursuer at ({px:.2f}, {py:.2f}) m heading {ph:.2f} rad ({math.degrees(ph):.0f}°)"
    )


def _plain(ax: Any) -> None:
    """Tick labels as plain numbers: no offset (`1e-5+1.918`) and no scientific notation."""
    from matplotlib.ticker import ScalarFormatter

    for axis in (ax.xaxis, ax.yaxis):
        formatter = axis.get_major_formatter()
        if isinstance(formatter, ScalarFormatter):
            formatter.set_useOffset(False)
            formatter.set_scientific(False)


def draw_trajectory(ax: Any, config: TrainConfig, trajectory: np.ndarray) -> tuple[Any, Any]:
    """The arena of `config` on `ax` in metres, with the target, the obstacle, the evader's
    and the pursuer's paths of a `(steps + 1, 6)` trajectory and their start (`game_legend`
    says which is which). Returns the evader's and the pursuer's path (matplotlib lines),
    which `ArenaFrames` moves on as a game goes."""
    from matplotlib.patches import Circle

    target = (config.target_x, config.target_y)
    obstacle = (config.obstacle_x, config.obstacle_y)
    ax.add_patch(Circle(target, config.target_radius, color=TARGET_COLOUR, alpha=0.35, lw=0))
    ax.add_patch(Circle(obstacle, config.obstacle_radius, color=OBSTACLE_COLOUR, alpha=0.8, lw=0))
    (evader,) = ax.plot(trajectory[:, 0], trajectory[:, 1], color=EVADER_COLOUR)
    (pursuer,) = ax.plot(trajectory[:, 3], trajectory[:, 4], color=PURSUER_COLOUR, linestyle="--")
    ax.plot(trajectory[0, [0, 3]], trajectory[0, [1, 4]], "ko", markersize=4)
    ax.set_xlim(0, config.arena_width)
    ax.set_ylim(0, config.arena_height)
    ax.set_aspect("equal")
    return evader, pursuer


def game_legend(config: TrainConfig) -> tuple[list[Any], list[str]]:
    """The handles and labels that explain `draw_trajectory`'s drawing."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Line2D([], [], color=EVADER_COLOUR),
        Line2D([], [], color=PURSUER_COLOUR, linestyle="--"),
        Patch(color=TARGET_COLOUR, alpha=0.35, lw=0),
        Patch(color=OBSTACLE_COLOUR, alpha=0.8, lw=0),
        Line2D([], [], color="k", marker="o", markersize=4, linestyle="none"),
    ]
    labels = [
        "evader path",
        "pursuer path",
        f"target (radius {config.target_radius:g} m)",
        f"obstacle (radius {config.obstacle_radius:g} m)",
        "start",
    ]
    return handles, labels


def _ending(config: TrainConfig, outcome: str, steps: int) -> str:
    return f"{outcome.replace('_', ' ')} after {steps} steps ({steps * config.dt:.1f} s)"


def trajectory_figure(
    config: TrainConfig, trajectory: Any, outcome: str, theta: float, phi: float
) -> Any:
    """One rollout of the preference `(theta, phi)` in the arena, titled with the
    preference, the outcome and the start."""
    plt = load_pyplot()
    trajectory = np.asarray(trajectory, dtype=np.float64)
    if trajectory.ndim != 2 or trajectory.shape[1] != 6:
        raise ValueError(f"a trajectory is (steps + 1, 6) game states, got {trajectory.shape}")
    figure, ax = plt.subplots(figsize=(6.4, 7.2))
    draw_trajectory(ax, config, trajectory)
    ax.set_title(
        f"Greedy rollout, {_preference(theta, phi)}: "
        f"{_ending(config, outcome, len(trajectory) - 1)}\n"
        f"from {_state(trajectory[0])}",
        fontsize=8,
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    handles, labels = game_legend(config)
    # below the arena: a legend inside it would cover a path
    ax.legend(handles, labels, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3)
    figure.tight_layout()
    return figure


def save_trajectory(
    path: str | os.PathLike[str],
    config: TrainConfig,
    trajectory: Any,
    outcome: str,
    theta: float,
    phi: float,
) -> None:
    """Write a PNG of one rollout of the preference `(theta, phi)`."""
    with open(path, "wb") as f:
        f.write(png(trajectory_figure(config, trajectory, outcome, theta, phi)))


FRAME_PIXELS = 480  # a frame's width and height: a multiple of 16, as video encoders want


class ArenaFrames:
    """Pictures of a game as it is played, `PursuitEvasionEnv.render`'s: the arena of
    `config` as the rollout figures draw it (`draw_trajectory`: the target, the obstacle,
    the arena's edge as the axes' frame, the paths so far from the start) with a dot where
    each player is now, titled with the time played and, once the game has ended, the
    outcome. Each frame is an `(FRAME_PIXELS, FRAME_PIXELS, 3)` uint8 RGB array.

    One figure draws every frame, on an Agg canvas of its own rather than through pyplot:
    no backend is chosen for the process and no figure is left open. What does not move
    (the arena, the axes, the start) is drawn once per start and kept as a picture; a frame
    puts the paths, the dots and the title on a copy of it (blitting), a few milliseconds
    where drawing the whole figure again takes ten times that."""

    def __init__(self, config: TrainConfig) -> None:
        load_matplotlib()
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.config = config
        dpi = 100
        self.figure = Figure(figsize=(FRAME_PIXELS / dpi, FRAME_PIXELS / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self._start: np.ndarray | None = None  # the start the kept picture shows
        self._background: Any = None
        self._moving: list[Any] = []

    def _draw_still(self, start: np.ndarray) -> None:
        self.figure.clear()
        ax = self.figure.add_axes((0.11, 0.09, 0.86, 0.84))
        paths = draw_trajectory(ax, self.config, start[np.newaxis])
        dots = [
            ax.plot([], [], "o", color=c, markersize=7)[0] for c in (EVADER_COLOUR, PURSUER_COLOUR)
        ]
        title = ax.set_title("", fontsize=9)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        ax.tick_params(labelsize=8)
        self._moving = [*paths, *dots, title]
        for artist in self._moving:
            artist.set_animated(True)  # left out of the kept picture
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.figure.bbox)
        self._start = start.copy()

    def frame(self, trajectory: Any, outcome: str | None = None) -> np.ndarray:
        """The game after the `(steps + 1, 6)` game states `trajectory` (from its start),
        `outcome` the way it ended, None while it goes on."""
        trajectory = np.asarray(trajectory, dtype=np.float64)
        if self._start is None or not np.array_equal(trajectory[0], self._start):
            self._draw_still(trajectory[0])
        evader_path, pursuer_path, evader, pursuer, title = self._moving
        evader_path.set_data(trajectory[:, 0], trajectory[:, 1])
        pursuer_path.set_data(trajectory[:, 3], trajectory[:, 4])
        evader.set_data(trajectory[-1:, 0], trajectory[-1:, 1])
        pursuer.set_data(trajectory[-1:, 3], trajectory[-1:, 4])
        steps = len(trajectory) - 1
        played = f"{steps} steps ({steps * self.config.dt:.1f} s)"
        title.set_text(_ending(self.config, outcome, steps) if outcome else played)
        self.canvas.restore_region(self._background)
        for artist in self._moving:
            self.figure.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Let the figure go (a later frame draws it anew)."""
        self.figure.clear()
        self._start, self._background, self._moving = None, None, []


def trajectories_figure(
    policy: Any,
    start: np.ndarray,
    thetas: Sequence[float] = GRID_THETAS,
    phis: Sequence[float] = PAPER_PHIS,
) -> Any:
    """Greedy rollouts of `policy` from `start`: a row per theta, a column per phi (the
    paper's figure, and docs/algorithm.md's table), each panel titled with its outcome;
    the axis preferences are named."""
    plt = load_pyplot()
    start = np.asarray(start, dtype=np.float64)
    config = policy.config
    # a fixed geometry in inches: a layout engine costs a second more per figure
    panel, gap, row_gap = 2.1, 0.2, 0.42
    left, right, bottom, top = 0.75, 0.15, 0.9, 1.0
    width = left + right + len(phis) * panel + (len(phis) - 1) * gap
    height = bottom + top + len(thetas) * panel + (len(thetas) - 1) * row_gap
    figure, axes = plt.subplots(len(thetas), len(phis), figsize=(width, height), squeeze=False)
    figure.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        bottom=bottom / height,
        top=1 - top / height,
        wspace=gap / panel,
        hspace=row_gap / panel,
    )
    for r, theta in enumerate(thetas):
        for c, phi in enumerate(phis):
            ax = axes[r][c]
            rollout = policy.rollout(start, theta, phi)
            draw_trajectory(ax, config, rollout.trajectory)
            name = _axis_preference(theta, phi)
            ending = f"{rollout.outcome.replace('_', ' ')} ({rollout.steps} steps)"
            title = f"{name}:\n{ending}" if name else ending  # bold on one line overflows
            if r == 0:
                title = f"φ = {angle_label(phi)}\n{title}"
            ax.set_title(title, fontsize=8, fontweight="bold" if name else "normal")
            ax.set_xticks([0, config.arena_width / 2, config.arena_width])
            ax.set_yticks([0, config.arena_height / 2, config.arena_height])
            # tick labels on the outer panels alone (sharing the axes would cost a second:
            # matplotlib updates every sibling's limits at each change)
            ax.tick_params(labelsize=7, labelleft=c == 0, labelbottom=r == len(thetas) - 1)
            if c == 0:
                ax.set_ylabel(f"θ = {angle_label(theta)}\ny (m)", fontsize=8)
            if r == len(thetas) - 1:
                ax.set_xlabel("x (m)", fontsize=8)
    figure.suptitle(
        "Greedy rollouts from one start for a grid of preferences: rows θ, columns φ\n"
        f"start: {_state(start)}",
        fontsize=9,
        y=1 - 0.12 / height,
        va="top",
    )
    handles, labels = game_legend(config)
    figure.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
    return figure


def _steering_label(value: float) -> str:
    """A steering angle in rad, with its side (positive turns left, counter-clockwise)."""
    side = (
        "straight"
        if abs(value) < 1e-9
        else f"{math.degrees(abs(value)):.0f}° " + ("left" if value > 0 else "right")
    )
    return f"steer {value:+.2f} rad ({side})"


def front_figure(
    policy: Any, state: np.ndarray, theta: float = math.pi / 4, phi: float = math.pi / 4
) -> Any:
    """What the policy has learned at the game state `state`, as three 2-D projections of
    the objective space: each fired rule's front `Q*_l` coloured by steering, each training
    ray's global `Q*_i(x)`, and for the preference `(theta, phi)` the point each fired rule
    picks (its action) and those points weighted by firing strength."""
    from matplotlib.lines import Line2D

    from mofql.pareto import preferred_point

    plt = load_pyplot()
    state = np.asarray(state, dtype=np.float64)
    observation = policy.observe(state)
    explanation = policy.explain(observation, theta, phi)
    fronts = [policy.front(rule) for rule in explanation.rules.tolist()]
    measure = policy.config.preference_measure
    picked = np.array(
        [
            points[preferred_point(points, policy.reference, theta, phi, measure)]
            for points, _ in fronts
        ]
    )
    weighted = explanation.strengths @ picked
    global_q = policy.global_q(observation)
    steering = policy.config.actions
    cmap = plt.get_cmap("viridis", len(steering))

    figure, axes = plt.subplots(1, 3, figsize=(15, 6.2), layout="constrained")
    for ax, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2)), strict=True):
        for points, actions in fronts:
            ax.scatter(
                points[:, i], points[:, j], c=[cmap(a) for a in actions], s=14, alpha=0.7, lw=0
            )
        ax.scatter(global_q[:, i], global_q[:, j], marker="x", color="black", s=30, lw=1)
        ax.scatter(
            picked[:, i],
            picked[:, j],
            facecolors="none",
            edgecolors="red",
            s=80,
            lw=1.2,
            gid="picked",
        )
        ax.scatter(
            [weighted[i]],
            [weighted[j]],
            marker="*",
            s=260,
            color="gold",
            edgecolors="black",
            zorder=5,
            gid="preference",
        )
        ax.set_xlabel(OBJECTIVE_LABELS[i], fontsize=9)
        ax.set_ylabel(OBJECTIVE_LABELS[j], fontsize=9)
        names = [label.split(":")[0] for label in OBJECTIVE_LABELS]
        ax.set_title(f"{names[i]} against {names[j]}", fontsize=9)
        _plain(ax)
    handles = [
        Line2D([], [], marker="o", color=cmap(a), linestyle="none", markersize=5)
        for a in range(len(steering))
    ]
    labels = [_steering_label(float(value)) for value in steering]
    handles += [
        Line2D([], [], marker="x", color="black", linestyle="none"),
        Line2D([], [], marker="o", markerfacecolor="none", markeredgecolor="red", linestyle="none"),
        Line2D(
            [],
            [],
            marker="*",
            color="gold",
            markeredgecolor="black",
            markersize=12,
            linestyle="none",
        ),
    ]
    labels += [
        "global Q of each training ray",
        f"point each fired rule picks for {_preference(theta, phi)}",
        "those points weighted by firing strength",
    ]
    figure.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    figure.suptitle(
        "What the policy has learned at one state: each fired rule's best trade-offs "
        "(Q-vectors: discounted sums of distance changes, m), coloured by steering\n"
        f"state: {_state(state)}\n"
        f"{_preference(theta, phi)} steers {explanation.steering:+.3f} rad "
        f"({len(fronts)} rules fired)",
        fontsize=9,
    )
    return figure


def moving_mean(values: Any, window: int) -> tuple[np.ndarray, np.ndarray]:
    """The mean of each `window` consecutive `values` and the index of the last value of
    each; the values themselves (and their indices) when `window` is 1 or more than them."""
    series = np.asarray(values, dtype=np.float64)
    if window <= 1 or len(series) < window:
        return np.arange(len(series)), series
    smooth = np.convolve(series, np.ones(window) / window, mode="valid")
    return np.arange(window - 1, len(series)), smooth


def curve_figure(
    hypervolumes: Sequence[float],
    title: str = "",
    probes: Sequence[tuple[int, Mapping[str, float]]] = (),
    probe_every: int = 0,
    probe_starts: int = 0,
    stride: int = 1,
    episodes: int | None = None,
) -> Any:
    """Global hypervolume per episode, with a moving average; beside it the probes of the
    policy during training (`(episode, probe)` pairs, `mofql.evaluation.probe`): the rate
    of the wanted outcome at each axis preference, and the return hypervolume on an axis of
    its own. Without probes the second panel says why there are none. With `stride` > 1
    each value is the mean of `stride` consecutive episodes (a long job's curve), and
    `episodes` the episodes they are of (by default `stride` a value)."""
    plt = load_pyplot()
    values = np.asarray(hypervolumes, dtype=np.float64)
    first = np.arange(len(values)) * stride  # the first episode of each value
    episodes = len(values) * stride if episodes is None else episodes
    figure, (ax, probe_ax) = plt.subplots(1, 2, figsize=(12.5, 4.4))
    raw = "per episode" if stride == 1 else f"mean of each {stride} episodes"
    ax.plot(first, values, color="tab:blue", alpha=0.4, linewidth=0.8, label=raw)
    window = max(1, len(values) // 20)
    at, smooth = moving_mean(values, window)
    if window > 1:
        ax.plot(first[at], smooth, color="tab:blue", label=f"mean of {window * stride}")
    ax.set_xlabel("episode")
    ax.set_ylabel("global hypervolume (m³)")
    over = "episode 0" if episodes == 1 else f"episodes 0 to {episodes - 1:,}"
    spread = _range_text(float(values.min()), float(values.max()), "m³")
    ax.set_title(f"Global hypervolume of the learned Q-sets\nover {over}: {spread}", fontsize=9)
    _plain(ax)
    # below the axes, as the probes' legend: the curve may run through any corner
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)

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
        probed = [episode for episode, _ in probes]
        marker = len(probes) <= 60  # markers only while they stay apart
        for key, label, colour, symbol in (
            ("target_only.target", "target only: reached the target", "tab:green", "o"),
            ("obstacle_only.collision", "obstacle only: hit the obstacle", "dimgrey", "s"),
            ("evade_only.captured", "evade only: captured", "tab:red", "^"),
        ):
            probe_ax.plot(
                probed,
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
            probed,
            [probe["return_hypervolume"] for _, probe in probes],
            color="tab:purple",
            linestyle="--",
            marker="D" if marker else None,
            markersize=3,
            label="return hypervolume (right axis)",
        )
        hv_ax.set_ylabel("return hypervolume (m³)", color="tab:purple")
        _plain(hv_ax)
        hv_ax.tick_params(axis="y", colors="tab:purple")
        every = f" every {probe_every} episodes" if probe_every else ""
        if probe_every and len(probed) > 1 and probed[1] - probed[0] > probe_every:
            every += f", drawn every {probed[1] - probed[0]}"  # a long job's, thinned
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


COMPARED = (
    ("target_only.target", "target only: reached the target (rate)"),
    ("obstacle_only.collision", "obstacle only: hit the obstacle (rate)"),
    ("return_hypervolume", "return hypervolume of the probes (m³)"),
)


def compare_figure(runs: Sequence[Mapping[str, Any]], title: str = "") -> Any:
    """Learning curves of several jobs overlaid, a colour each: the global hypervolume
    (a moving mean over one window for every job, a twentieth of the shortest job's
    episodes, so that equal values draw equal curves) and, from the probes (`(episode,
    probe)` pairs), the target-only target rate, the obstacle-only collision rate and the
    return hypervolume. Each run: `{"label", "hypervolumes", "probes"}`, a value an
    episode."""
    plt = load_pyplot()
    figure, axes = plt.subplots(2, 2, figsize=(12.5, 8.0))
    hv_ax, *probe_axes = axes.ravel()
    colours = plt.get_cmap("tab10")
    window = max(
        1, min((len(r["hypervolumes"]) for r in runs if r["hypervolumes"]), default=0) // 20
    )
    for i, run in enumerate(runs):
        colour = colours(i % 10)
        hv_ax.plot(*moving_mean(run["hypervolumes"], window), color=colour, label=run["label"])
        probes = run["probes"]
        for ax, (key, _) in zip(probe_axes, COMPARED, strict=True):
            ax.plot(
                [episode for episode, _ in probes],
                [probe[key] for _, probe in probes],
                color=colour,
                marker="o" if len(probes) <= 60 else None,
                markersize=3,
                label=run["label"],
            )
    smoothing = f"moving mean of {window} episodes, every job's" if window > 1 else "per episode"
    hv_ax.set_title(f"Global hypervolume of the learned Q-sets ({smoothing})", fontsize=9)
    hv_ax.set_ylabel("global hypervolume (m³)")
    for ax, (key, label) in zip(probe_axes, COMPARED, strict=True):
        ax.set_title(f"Probe: {label}", fontsize=9)
        ax.set_ylabel(label.rsplit(" (", 1)[0] if key != "return_hypervolume" else "m³")
        if key != "return_hypervolume":
            ax.set_ylim(-0.03, 1.03)
    if not any(run["probes"] for run in runs):
        for ax in probe_axes:
            ax.text(0.5, 0.5, "no probes (probe_every = 0)", ha="center", transform=ax.transAxes)
    for ax in axes.ravel():
        ax.set_xlabel("episode")
        _plain(ax)
    handles, labels = hv_ax.get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=min(4, len(runs)), fontsize=8)
    figure.suptitle(title or f"Learning curves of {len(runs)} jobs", fontsize=10)
    figure.tight_layout(rect=(0, 0.06, 1, 1))
    return figure


def value_label(value: Any) -> str:
    """A swept field's value as a label: numbers in their shortest form."""
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "(" + ", ".join(value_label(v) for v in value) + ")"
    return str(value)


def _key(value: Any) -> Any:
    """A swept field's value as a dict key (a list of a vector setting is not hashable)."""
    return tuple(_key(v) for v in value) if isinstance(value, list | tuple) else value


def _range_text(low: float, high: float, unit: str) -> str:
    """From `low` to `high` in `unit`, with as many decimals as it takes to tell them apart
    (significant digits when they are decades apart), and, when they are within 5% of each
    other, how far apart they are: "from 9,723 to 9,814 m³, 0.93% apart"; "4.20 m³" when
    they are equal."""
    unit = f" {unit}" if unit else ""
    if low > 0 and high >= 10**LOG_DECADES * low:  # decades apart: significant digits
        return f"from {low:.3g} to {high:.3g}{unit}"
    magnitude = max(abs(low), abs(high))
    decimals = max(0, 2 - math.floor(math.log10(magnitude))) if magnitude > 0 else 0
    if low == high:
        return f"{low:,.{decimals}f}{unit}"
    while f"{low:.{decimals}f}" == f"{high:.{decimals}f}" and decimals < 12:
        decimals += 1
    close = high - low < 0.05 * abs(high)
    apart = f", {100 * (high - low) / abs(high):.2g}% apart" if close else ""
    return f"from {low:,.{decimals}f} to {high:,.{decimals}f}{unit}{apart}"


def _time_unit(seconds: float) -> tuple[str, float]:
    """The unit to draw wall times up to `seconds` in, and its length in seconds."""
    if seconds >= 2 * 3600:
        return "h", 3600.0
    if seconds >= 120:
        return "min", 60.0
    return "s", 1.0


# a column draws each combination of the other swept fields as a series up to this many;
# past it, the values of the other field that moves the metrics most, over the rest (its
# title says which)
MAX_SERIES = 8
LOG_DECADES = 2  # a panel whose values span more decades than this has a log y axis


def _effect(cells: Sequence[Mapping[str, Any]], field: str, metrics: Sequence[str]) -> float:
    """How much `field` moves the metrics: the largest over them of the range of the means
    of each value's cells, relative to the largest of those means (0 to 1)."""
    largest = 0.0
    for metric in metrics:
        groups: dict[Any, list[float]] = defaultdict(list)
        for cell in cells:
            groups[_key(cell["values"][field])].append(float(cell[metric]))
        means = [float(np.mean(v)) for v in groups.values()]
        top = max(abs(m) for m in means)
        if top > 0:
            largest = max(largest, (max(means) - min(means)) / top)
    return largest


def sweep_figure(fields: Sequence[str], cells: Sequence[Mapping[str, Any]], title: str = "") -> Any:
    """The sweep over `fields` (its grid's, in order) from its `cells`: each `values` (the
    cell's value of every field), `hv` (its final global hypervolume, None unless it
    succeeded), `wall` (seconds of training) and `neu` (the normalised expected utility of
    its evaluation, against the planner; None or absent when it has none).

    A column per swept field other than `seed`, its values on the x axis; in rows, the
    normalised expected utility (how the policy plays; when a cell has one), the final
    global hypervolume (what training measures of its Q-values, not how the policy plays)
    and the wall time of a job. In a column each combination of the
    other swept fields is a series (past `MAX_SERIES` of them, each value of the other field
    that moves the panel's metric most, and its title names the fields a point is over),
    named in a legend below the panel. A point
    is the mean of its cells: over the seeds, when `seed` was swept; its bar the min to max,
    its dots the cells. A field the sweep did not vary is not drawn: every cell has the
    same. Each y axis fits its values (a log axis, named, when they span more than
    `LOG_DECADES` decades), and its panel states their range and, when they are close, how
    far apart they are."""
    plt = load_pyplot()
    done = [c for c in cells if c.get("hv") is not None]
    if not done:
        raise ValueError("no finished cell to draw")
    columns = [f for f in fields if f != "seed"] or ["seed"]
    # the seeds a point is the mean over (when seed alone was swept it is the x axis)
    seeds = sorted({_key(c["values"]["seed"]) for c in done}) if columns != list(fields) else []
    wall_unit, wall_seconds = _time_unit(max(float(c["wall"]) for c in done))
    # (key, scale, y label, heading, what it measures, unit)
    metrics = [
        (
            "hv",
            1.0,
            "final global hypervolume (m³)",
            "Final global hypervolume of the learned Q-sets",
            "what training measures of the Q-values, not how the policy plays",
            "m³",
        ),
        ("wall", wall_seconds, f"wall time per job ({wall_unit})", "Wall time", "", wall_unit),
    ]
    if any(c.get("neu") is not None for c in done):
        metrics.insert(
            0,
            (
                "neu",
                1.0,
                "normalised expected utility (1: the planner's)",
                "Normalised expected utility of the policy",
                "its evaluation against the planner: higher is better",
                "",
            ),
        )

    figure, axes = plt.subplots(
        len(metrics),
        len(columns),
        figsize=(max(7.0, 5.6 * len(columns)), 0.6 + 4.5 * len(metrics)),
        squeeze=False,
    )
    pooled = False  # a point of some column is the mean of several cells
    for c, field in enumerate(columns):
        others = [f for f in columns if f != field]
        combinations = {tuple(_key(cell["values"][o]) for o in others) for cell in done}
        xs: dict[Any, Any] = {}  # each value as given, in the grid's order
        for cell in done:
            xs.setdefault(_key(cell["values"][field]), cell["values"][field])
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in xs.values())
        order = sorted(xs) if numeric else list(xs)
        log = numeric and min(order) > 0 and max(order) >= 20 * min(order)
        joined = numeric and field != "seed"  # a line from seed to seed would be no trend
        position = {x: float(x) if numeric else float(i) for i, x in enumerate(order)}
        for r, (metric, scale, ylabel, heading, measures, unit) in enumerate(metrics):
            ax = axes[r][c]
            have = [cell for cell in done if cell.get(metric) is not None]
            if len(combinations) <= MAX_SERIES:
                by = others
            else:  # each panel its own: the field that moves its metric most
                effects = {o: _effect(have, o, (metric,)) for o in others}
                by = [max(others, key=effects.__getitem__)]
            over = [f for f in others if f not in by] + (["seeds"] if seeds else [])
            pooled = pooled or bool(over)
            series: dict[tuple, dict[Any, list[Mapping[str, Any]]]] = {}
            names: dict[tuple, str] = {}
            for cell in have:
                key = tuple(_key(cell["values"][o]) for o in by)
                series.setdefault(key, defaultdict(list))[_key(cell["values"][field])].append(cell)
                names[key] = ", ".join(f"{o} = {value_label(cell['values'][o])}" for o in by)
            colours = (
                plt.get_cmap("tab10") if len(series) <= 10 else plt.get_cmap("viridis", len(series))
            )
            drawn: list[float] = []
            for s, (key, groups) in enumerate(series.items()):
                # side by side on a categorical axis, where a value's points would overlap
                shift = 0.0 if numeric else (s - (len(series) - 1) / 2) * 0.5 / len(series)
                at = [x for x in order if x in groups]
                runs = [np.array([float(g[metric]) for g in groups[x]]) / scale for x in at]
                px = np.array([position[x] + shift for x in at])
                mean = np.array([v.mean() for v in runs])
                bar = np.vstack([mean - [v.min() for v in runs], [v.max() for v in runs] - mean])
                ax.errorbar(
                    px,
                    mean,
                    yerr=bar,
                    fmt="o-" if joined else "o",
                    color=colours(s),
                    capsize=4,
                    markersize=5,
                    label=names[key] or None,
                )
                if over:
                    ax.scatter(
                        np.repeat(px, [len(v) for v in runs]),
                        np.concatenate(runs),
                        s=14,
                        facecolors="none",
                        edgecolors=colours(s),
                        alpha=0.7,
                        zorder=3,
                        gid="cells",
                    )
                drawn.extend(np.concatenate(runs).tolist())
            if field == "seed":
                mean_all = float(np.mean(drawn))
                ax.axhline(mean_all, color="grey", linestyle=":", label=f"mean {mean_all:.4g}")
                ax.legend(fontsize=8, loc="best")
            low, high = min(drawn), max(drawn)
            log_y = low > 0 and high >= 10**LOG_DECADES * low
            if log_y:  # on a linear axis the smaller values would all lie at its foot
                ax.set_yscale("log")
                ax.set_ylim(low / 1.5, high * 1.5)
            else:  # fitted to the values: the title says how far apart they are
                ax.margins(y=0.1)
            ax.set_ylabel(ylabel + (" (log scale)" if log_y else ""))
            lines = [f"{heading} against {field}"]
            if measures:
                lines.append(f"({measures})")
            if over:
                lines.append(f"each point the mean over {', '.join(over)}")
            spread = _range_text(low, high, unit)
            lines.append(f"every cell {spread}" if low == high else f"cells {spread}")
            ax.set_title("\n".join(lines), fontsize=9)
            if log:
                ax.set_xscale("log")
            ax.set_xticks([position[x] for x in order])
            ax.set_xticklabels([value_label(xs[x]) for x in order])
            ax.minorticks_off()
            if not numeric:
                ax.set_xlim(-0.6, len(order) - 0.4)
            ax.set_xlabel(field + (" (log scale)" if log else ""))
            _plain(ax)
            ax.grid(axis="y", alpha=0.3)
            if by:
                # below the panel: the series run across it, a legend inside covers one
                ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3)
    if pooled:
        of = f" (seeds {', '.join(value_label(s) for s in seeds)})" if seeds else ""
        how = f"point: the mean of its cells{of}; bar: min to max; dot: one cell"
    else:
        how = "one cell per point"
    counted = f"{len(done)} of {len(cells)} cells succeeded"
    # the title on a line of its own: with a sweep's id it is as wide as one column
    figure.suptitle(f"{title or 'Sweep'}\nover {' x '.join(fields)}: {counted}\n{how}", fontsize=10)
    figure.tight_layout()
    return figure


def synthetic_figure(seed: int = 9) -> Any:
    """The convex, plane and concave synthetic sets, front points highlighted, with the
    hypervolume of each front from the origin."""
    from mofql.pareto import hypervolume, non_dominated
    from mofql.synthetic import KINDS, synthetic_points

    plt = load_pyplot()
    figure = plt.figure(figsize=(13, 5.2))
    for i, kind in enumerate(KINDS):
        points, surface = synthetic_points(kind, seed=seed)
        front = non_dominated(points)
        ax = figure.add_subplot(1, 3, i + 1, projection="3d")
        ax.scatter(*points.T, s=4, color="lightgrey", label="dominated")
        ax.scatter(*front.T, s=8, color="tab:red", label="non-dominated (found by ND)")
        ax.set_title(
            f"{kind}: {len(front)} of {len(points)} on the front, "
            f"HV {hypervolume(front, [0, 0, 0]):.4f}",
            fontsize=9,
        )
        ax.set_xlabel("objective x", fontsize=8)
        ax.set_ylabel("objective y", fontsize=8)
        ax.set_zlabel("objective z", fontsize=8)
    handles, labels = figure.axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    figure.suptitle(
        f"Synthetic sets (seed {seed}): {len(points)} points each, {len(surface)} on the "
        "surface and the rest below it; HV from the origin",
        fontsize=10,
    )
    figure.tight_layout(rect=(0, 0.06, 1, 0.97))
    return figure
