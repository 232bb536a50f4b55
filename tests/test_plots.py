"""The figures show what they say, in words a reader has: the paper's grid of rollouts with
the axis preferences, one rollout with its preference, the learned trade-offs with what a
preference picks, the learning curve, the swept fields of a sweep, the synthetic fronts."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from mofql import plots
from mofql.policy import game_state
from mofql.starts import evaluation_starts


def _texts(legend) -> list[str]:
    return [text.get_text() for text in legend.get_texts()]


def _no_offset(figure) -> bool:
    """No axis of `figure` labels its ticks relative to an offset (`1e-5+1.918`)."""
    figure.canvas.draw()
    return all(
        axis.get_offset_text().get_text() == ""
        for ax in figure.axes
        for axis in (ax.xaxis, ax.yaxis)
    )


def test_the_trajectory_grid_is_rows_theta_columns_phi_with_the_axis_preferences(small_result):
    policy = small_result.policy
    start = evaluation_starts(policy.config)[0]
    figure = plots.trajectories_figure(policy, start)
    thetas, phis = plots.GRID_THETAS, plots.PAPER_PHIS
    assert thetas == (math.pi / 2, *plots.PAPER_THETAS)
    assert len(figure.axes) == len(thetas) * len(phis) == 30
    for (r, theta), (c, phi) in itertools.product(enumerate(thetas), enumerate(phis)):
        rollout = policy.rollout(start, theta, phi)
        ax = figure.axes[r * len(phis) + c]
        title = ax.get_title()
        assert f"{rollout.outcome.replace('_', ' ')} ({rollout.steps} steps)" in title
        np.testing.assert_allclose(ax.lines[0].get_xydata(), rollout.trajectory[:, :2])
        np.testing.assert_allclose(ax.lines[1].get_xydata(), rollout.trajectory[:, 3:5])
        if r == 0:  # each column headed by its phi
            assert title.startswith(f"φ = {plots.angle_label(phi)}\n")
        if c == 0:  # each row labelled by its theta, in metres
            assert ax.get_ylabel() == f"θ = {plots.angle_label(theta)}\ny (m)"
        if r == len(thetas) - 1:
            assert ax.get_xlabel() == "x (m)"
        assert ax.get_xlim() == (0, policy.config.arena_width)
    # the README's headline preferences, named where they are
    named = {
        i: ax.get_title().split("\n")[-2].rstrip(":")  # the line above the outcome
        for i, ax in enumerate(figure.axes)
        if " only:" in ax.get_title()
    }
    assert named == {
        0: "target only",  # theta = pi/2, phi = pi/2
        4: "evade only",  # theta = pi/2, phi = 0
        **{25 + c: "obstacle only" for c in range(5)},  # theta = 0, any phi
    }
    assert "start: evader at (1.00, " in figure._suptitle.get_text()
    assert "rows θ, columns φ" in figure._suptitle.get_text()
    (legend,) = figure.legends
    assert _texts(legend) == [
        "evader path",
        "pursuer path",
        "target (radius 2 m)",
        "obstacle (radius 1 m)",
        "start",
    ]
    assert plots.png(figure).startswith(b"\x89PNG")


def test_a_rollout_plot_names_its_preference_its_outcome_and_its_start(small_result, tmp_path):
    policy = small_result.policy
    start = game_state((1, 5, 0), (3, 1))
    rollout = policy.rollout(start, math.pi / 2, math.pi / 2)
    figure = plots.trajectory_figure(
        policy.config, rollout.trajectory, rollout.outcome, math.pi / 2, math.pi / 2
    )
    (ax,) = figure.axes
    title = ax.get_title()
    assert "θ = π/2, φ = π/2 (target only)" in title
    assert f"{rollout.outcome.replace('_', ' ')} after {rollout.steps} steps" in title
    assert "from evader at (1.00, 5.00) m heading 0.00 rad (0°), pursuer at (3.00, 1.00) m" in title
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")
    legend = ax.get_legend()
    assert _texts(legend)[0] == "evader path" and "start" in _texts(legend)
    # the legend lies below the arena, where it covers no path
    figure.canvas.draw()
    assert legend.get_window_extent().y1 < ax.get_window_extent().y0
    # a preference given as a rounded number is written as given
    other = plots.trajectory_figure(policy.config, rollout.trajectory, "target", 0.785, 0.3)
    assert "θ = 0.785, φ = 0.300:" in other.axes[0].get_title()

    path = tmp_path / "rollout.png"
    plots.save_trajectory(path, policy.config, rollout.trajectory, rollout.outcome, 0.0, 0.0)
    assert path.read_bytes().startswith(b"\x89PNG")


def _offsets(ax, gid: str) -> np.ndarray:
    (collection,) = [c for c in ax.collections if c.get_gid() == gid]
    return np.asarray(collection.get_offsets())


def test_the_front_figure_projects_the_objectives_and_marks_what_the_preference_picks(
    small_result,
):
    policy = small_result.policy
    start = evaluation_starts(policy.config)[0]
    theta, phi = math.pi / 2, math.pi / 2
    figure = plots.front_figure(policy, start, theta, phi)
    assert len(figure.axes) == 3
    pairs = [(0, 1), (0, 2), (1, 2)]
    for ax, (i, j) in zip(figure.axes, pairs, strict=True):
        assert ax.get_xlabel() == plots.OBJECTIVE_LABELS[i]
        assert ax.get_ylabel() == plots.OBJECTIVE_LABELS[j]
        assert "(m)" in ax.get_xlabel() and "(m)" in ax.get_ylabel()
    assert [label.split(":")[0] for label in plots.OBJECTIVE_LABELS] == [
        "evade",
        "target",
        "obstacle",
    ]
    # the ringed points are, per fired rule, a point of its front with the action the
    # policy takes there for this preference; the star is them weighted by firing strength
    explanation = policy.explain(policy.observe(start), theta, phi)
    picked = np.column_stack(
        [_offsets(figure.axes[0], "picked"), _offsets(figure.axes[1], "picked")[:, 1]]
    )
    assert len(picked) == len(explanation.rules)
    for point, rule, action in zip(picked, explanation.rules, explanation.actions, strict=True):
        points, actions = policy.front(int(rule))
        matches = np.flatnonzero(np.all(np.isclose(points, point), axis=1))
        assert action in actions[matches]
    star = _offsets(figure.axes[0], "preference")[0]
    np.testing.assert_allclose(star, (explanation.strengths @ picked)[:2])
    title = figure._suptitle.get_text()
    assert "θ = π/2, φ = π/2 (target only) steers" in title
    assert "evader at (1.00, " in title
    (legend,) = figure.legends
    labels = _texts(legend)
    assert "point each fired rule picks for θ = π/2, φ = π/2 (target only)" in labels
    assert sum(label.startswith("steer ") for label in labels) == policy.config.n_actions
    # below the panels: it covers none of them
    figure.canvas.draw()
    top = legend.get_window_extent().y1
    assert all(top < ax.get_window_extent().y0 for ax in figure.axes)
    assert _no_offset(figure)


def test_the_learning_curve_is_labelled_plainly_and_its_legends_cover_nothing():
    values = [1.918 + 1e-6 * i for i in range(100)]  # differences in the sixth decimal
    probes = [
        (e, {"target_only.target": 0.5, "obstacle_only.collision": 0.0,
             "evade_only.captured": 0.2, "return_hypervolume": 20.0})
        for e in range(9, 100, 10)
    ]  # fmt: skip
    figure = plots.curve_figure(values, "Learning curve of x", probes, 10, 20)
    ax, probe_ax, hv_ax = figure.axes
    assert ax.get_ylabel() == "global hypervolume (m³)" and ax.get_xlabel() == "episode"
    assert ax.get_title().split("\n") == [
        "Global hypervolume of the learned Q-sets",
        "over episodes 0 to 99: from 1.9180 to 1.9181 m³, 0.0052% apart",
    ]
    assert probe_ax.get_ylabel() == "rate over 20 held-out starts"
    assert hv_ax.get_ylabel() == "return hypervolume (m³)"
    assert _no_offset(figure)
    for axes in (ax, probe_ax):
        assert axes.get_legend().get_window_extent().y1 < axes.get_window_extent().y0


def _sweep(grid: dict, hv, wall=lambda values: 1.0) -> tuple[list[str], list[dict]]:
    fields = list(grid)
    cells = []
    for combination in itertools.product(*grid.values()):
        values = dict(zip(fields, combination, strict=True))
        cells.append({"values": values, "hv": hv(values), "wall": wall(values)})
    return fields, cells


def _series(ax) -> dict[str | None, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each errorbar series of `ax` by label: its x, its means, and its bars (low, high)."""
    drawn = {}
    for container in ax.containers:
        line, _, (bars,) = container.lines
        segments = np.array(bars.get_segments())
        label = container.get_label()
        drawn[None if label.startswith("_") else label] = (
            line.get_xdata(),
            line.get_ydata(),
            segments[:, :, 1],
        )
    return drawn


def test_a_sweep_over_alpha_and_seed_draws_alpha_with_the_seeds_as_spread():
    fields, cells = _sweep(
        {"alpha": [0.01, 0.1, 0.2], "seed": [0, 1, 2]},
        hv=lambda v: 1.918 + 1e-4 * v["alpha"] + 2e-5 * v["seed"],  # tiny differences
        wall=lambda v: 0.41 + 0.05 * v["seed"],
    )
    figure = plots.sweep_figure(fields, cells, "Sweep a (sweep_1)")
    hv_ax, wall_ax = figure.axes
    assert hv_ax.get_xlabel() == "alpha (log scale)" and wall_ax.get_xlabel().startswith("alpha")
    assert [t.get_text() for t in hv_ax.get_xticklabels()] == ["0.01", "0.1", "0.2"]
    labels = " ".join(ax.get_xlabel() + ax.get_title() for ax in figure.axes)
    assert not any(name in labels for name in ("n_rays", "tau", "gamma", "H ("))
    ((x, mean, bars),) = _series(hv_ax).values()
    np.testing.assert_allclose(x, [0.01, 0.1, 0.2])
    np.testing.assert_allclose(mean, [1.918 + 1e-4 * a + 2e-5 for a in (0.01, 0.1, 0.2)])
    np.testing.assert_allclose(bars[:, 0], [1.918 + 1e-4 * a for a in (0.01, 0.1, 0.2)])
    np.testing.assert_allclose(bars[:, 1], [1.918 + 1e-4 * a + 4e-5 for a in (0.01, 0.1, 0.2)])
    # fitted to the values, no offset; the title gives the range and how close it is
    low, high = hv_ax.get_ylim()
    assert 1.9179 < low < 1.918 and 1.91805 < high < 1.9182 and _no_offset(figure)
    assert "cells from 1.9180 to 1.9181 m³, 0.0031% apart" in hv_ax.get_title()
    assert "Final global hypervolume of the learned Q-sets against alpha" in hv_ax.get_title()
    assert "not how the policy plays" in hv_ax.get_title()
    assert "each point the mean over seeds" in hv_ax.get_title()
    # wall times of under a second keep their decimals
    assert wall_ax.get_ylabel() == "wall time per job (s)"
    assert "cells from 0.410 to 0.510 s" in wall_ax.get_title()
    ticks = [t.get_text() for t in wall_ax.get_yticklabels()]
    assert "0.50" in ticks and all("." in t for t in ticks), ticks
    title = figure._suptitle.get_text()
    assert title.startswith("Sweep a (sweep_1)\nover alpha x seed: 9 of 9 cells succeeded")
    assert "mean of its cells (seeds 0, 1, 2); bar: min to max" in title


def test_a_swept_field_with_one_value_still_shows_the_seeds_spread():
    fields, cells = _sweep({"n_rays": [10], "seed": [0, 1, 2]}, hv=lambda v: 30.0 + v["seed"])
    hv_ax = plots.sweep_figure(fields, cells).axes[0]
    ((x, mean, bars),) = _series(hv_ax).values()
    assert list(x) == [10] and list(mean) == [31.0]
    assert bars.tolist() == [[30.0, 32.0]]  # a bar, not a band that one x cannot draw
    assert sorted(_offsets(hv_ax, "cells")[:, 1]) == [30.0, 31.0, 32.0]  # each seed a dot


def test_each_swept_field_is_an_axis_and_the_others_its_series():
    fields, cells = _sweep(
        {"n_rays": [5, 10], "tau": [1.0, 5.0], "seed": [0, 1]},
        hv=lambda v: v["n_rays"] + v["tau"] / 10 + v["seed"] / 100,
        wall=lambda v: 300.0 * v["n_rays"],
    )
    cells[0]["hv"] = None  # a cell that did not succeed
    figure = plots.sweep_figure(fields, cells)
    (h_hv, tau_hv), (h_wall, _) = np.array(figure.axes).reshape(2, 2)
    assert (h_hv.get_xlabel(), tau_hv.get_xlabel()) == ("n_rays", "tau")
    by_tau = _series(h_hv)
    assert set(by_tau) == {"tau = 1", "tau = 5"}
    np.testing.assert_allclose(by_tau["tau = 5"][1], [5.505, 10.505])
    np.testing.assert_allclose(by_tau["tau = 1"][1], [5.11, 10.105])  # seed 0 of H = 5 failed
    assert set(_series(tau_hv)) == {"n_rays = 5", "n_rays = 10"}
    assert h_wall.get_ylabel() == "wall time per job (min)"  # 25 to 50 min
    np.testing.assert_allclose(_series(h_wall)["tau = 5"][1], [25, 50])
    assert "7 of 8 cells succeeded" in figure._suptitle.get_text()
    # past MAX_SERIES combinations a column's series are the next field's values, and its
    # title names what a point is the mean over
    fields, cells = _sweep(
        {"n_rays": [2, 3, 4], "tau": [1.0, 2.0, 3.0, 4.0, 5.0], "gamma": [0.5, 0.9]},
        hv=lambda v: v["n_rays"] * v["tau"] * v["gamma"],
    )
    h_hv = plots.sweep_figure(fields, cells).axes[0]
    assert set(_series(h_hv)) == {f"tau = {tau}" for tau in range(1, 6)}
    assert "each point the mean over gamma" in h_hv.get_title()
    np.testing.assert_allclose(_series(h_hv)["tau = 2"][1], [2 * 2 * 0.7, 3 * 2 * 0.7, 4 * 2 * 0.7])


def test_past_max_series_each_panel_draws_the_field_that_moves_it_and_decades_get_a_log_axis():
    """The paper's protocol in shape: gamma moves the hypervolume by decades, H the wall
    time; each panel's series are the field that moves its own metric, so that neither
    effect is averaged into a bar."""
    fields, cells = _sweep(
        {"n_rays": [5, 10, 20], "tau": [1.0, 2.0, 5.0], "gamma": [0.1, 0.5, 0.9]},
        hv=lambda v: 10.0 ** (5 * v["gamma"]) / 1e3,  # 0.0032 to 32
        wall=lambda v: 6.0 * v["n_rays"] + v["tau"],
    )
    (h_hv, tau_hv, gamma_hv), (h_wall, tau_wall, _) = np.array(
        plots.sweep_figure(fields, cells).axes
    ).reshape(2, 3)
    gammas = {f"gamma = {g}" for g in (0.1, 0.5, 0.9)}
    assert set(_series(h_hv)) == gammas and set(_series(tau_hv)) == gammas
    assert set(_series(tau_wall)) == {f"n_rays = {h}" for h in (5, 10, 20)}
    assert set(_series(gamma_hv)) == {f"n_rays = {h}" for h in (5, 10, 20)}  # both flat: first
    assert "each point the mean over tau" in h_hv.get_title()
    assert tau_wall.get_ylabel() == "wall time per job (min)"  # up to 125 s
    np.testing.assert_allclose(_series(tau_wall)["n_rays = 10"][1], np.array([61, 62, 65]) / 60)
    # five decades: a log axis, named, and the range in significant digits
    assert h_hv.get_yscale() == "log" and h_hv.get_ylabel().endswith("(log scale)")
    assert "cells from 0.00316 to 31.6 m³" in h_hv.get_title()
    assert h_wall.get_yscale() == "linear" and h_wall.get_ylim()[0] > 0  # 31 s to 125 s
    for ax in (h_hv, h_wall):  # each panel its own legend
        assert ax.get_legend() is not None


def test_a_sweep_of_words_and_of_seeds_alone():
    fields, cells = _sweep(
        {"exploration": ["minmax", "boltzmann"], "seed": [0, 1]},
        hv=lambda v: 30.0 + (v["exploration"] == "minmax") + v["seed"],
    )
    hv_ax = plots.sweep_figure(fields, cells).axes[0]
    assert [t.get_text() for t in hv_ax.get_xticklabels()] == ["minmax", "boltzmann"]
    ((_, mean, _),) = _series(hv_ax).values()
    assert list(mean) == [31.5, 30.5]
    fields, cells = _sweep({"seed": [0, 1, 2]}, hv=lambda v: 10.0 + v["seed"])
    figure = plots.sweep_figure(fields, cells)
    assert figure.axes[0].get_xlabel() == "seed"
    assert "one cell per point" in figure._suptitle.get_text()
    assert "mean 11" in _texts(figure.axes[0].get_legend())
    with pytest.raises(ValueError, match="no finished cell"):
        plots.sweep_figure(["seed"], [{"values": {"seed": 0}, "hv": None, "wall": 0.0}])


def test_the_synthetic_figure_finds_each_surface():
    figure = plots.synthetic_figure()
    titles = [ax.get_title() for ax in figure.axes]
    assert [t.split(":")[0] for t in titles] == ["convex", "plane", "concave"]
    assert all("150 of 500 on the front" in t for t in titles)
    for ax in figure.axes:
        assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == (
            "objective x",
            "objective y",
            "objective z",
        )
    (legend,) = figure.legends
    assert _texts(legend) == ["dominated", "non-dominated (found by ND)"]


def test_the_comparison_overlays_each_job_in_every_panel():
    probe = {"target_only.target": 0.5, "obstacle_only.collision": 0.1, "return_hypervolume": 20.0}
    runs = [
        {"label": "job_a (tau 1)", "hypervolumes": list(range(100)), "probes": [(49, probe)]},
        {"label": "job_b (tau 5)", "hypervolumes": [5.0] * 100, "probes": [(49, probe)]},
    ]
    figure = plots.compare_figure(runs)
    axes = figure.axes
    assert len(axes) == 4
    for ax in axes:
        assert [line.get_label() for line in ax.get_lines()] == ["job_a (tau 1)", "job_b (tau 5)"]
        assert ax.get_xlabel() == "episode"
    assert "target only: reached the target" in axes[1].get_title()
    assert axes[0].get_ylabel() == "global hypervolume (m³)"
    (legend,) = figure.legends
    assert [t.get_text() for t in legend.get_texts()] == ["job_a (tau 1)", "job_b (tau 5)"]


def test_jobs_compared_are_smoothed_over_one_window_so_equal_values_draw_equal_curves():
    """A job of 100 episodes and one of 300 that has the same values for its first 100
    draw the same moving mean over those episodes: one window for both, a twentieth of the
    shorter job's episodes, and the panel says how long it is."""
    values = [math.sin(e / 7) + e / 50 for e in range(300)]
    runs = [
        {"label": "short", "hypervolumes": values[:100], "probes": []},
        {"label": "long", "hypervolumes": values, "probes": []},
    ]
    hv_ax = plots.compare_figure(runs).axes[0]
    short, long = (line.get_xydata() for line in hv_ax.get_lines())
    assert short[0, 0] == long[0, 0] == 4  # the mean of 5 episodes, drawn at its last
    np.testing.assert_array_equal(long[: len(short)], short)
    assert "moving mean of 5 episodes, every job's" in hv_ax.get_title()


def test_a_sweep_with_evaluated_cells_draws_their_normalised_expected_utility_first():
    fields, cells = _sweep({"tau": [1.0, 5.0], "seed": [0, 1]}, hv=lambda v: 30.0 + v["tau"])
    for cell in cells:
        cell["neu"] = 0.8 + 0.02 * cell["values"]["tau"] + 0.01 * cell["values"]["seed"]
    cells[-1]["neu"] = None  # evaluated before the service measured it
    neu_ax, hv_ax, wall_ax = plots.sweep_figure(fields, cells).axes
    assert neu_ax.get_ylabel() == "normalised expected utility (1: the planner's)"
    assert neu_ax.get_title().startswith("Normalised expected utility of the policy against tau")
    assert "higher is better" in neu_ax.get_title()
    ((_, mean, _),) = _series(neu_ax).values()
    np.testing.assert_allclose(mean, [0.825, 0.9])  # tau = 5: its one cell with a NEU
    assert "cells from 0.820 to 0.900" in neu_ax.get_title()
    low, high = neu_ax.get_ylim()
    assert 0.81 < low < 0.82 and 0.9 < high < 0.91  # fitted: not from 0
    assert hv_ax.get_ylabel() == "final global hypervolume (m³)"
    assert wall_ax.get_ylabel() == "wall time per job (s)"


@pytest.mark.parametrize(
    "name", ["$\\foo$", "$" + "x^{" * 45 + "x" + "}" * 45 + "$", "50$ and 60$"]
)
def test_a_name_is_drawn_as_text_never_as_math(name):
    """A job's or sweep's name reaches the titles and legends as it is: no math text to
    fail to parse (an unknown command, a recursion too deep)."""
    runs = [{"label": name, "hypervolumes": [1.0, 2.0], "probes": []}]
    figure = plots.compare_figure(runs, title=name)
    (legend,) = figure.legends
    assert _texts(legend) == [name] and figure.get_suptitle() == name
    assert plots.png(figure).startswith(b"\x89PNG")
    curve = plots.curve_figure([1.0, 2.0], name, [], 0, 20)
    assert plots.png(curve).startswith(b"\x89PNG")
    fields, cells = _sweep({"tau": [1.0, 5.0]}, hv=lambda v: v["tau"])
    assert plots.png(plots.sweep_figure(fields, cells, title=name)).startswith(b"\x89PNG")
