"""The figures show what they say: the paper's grid of rollouts, the sweep means, the
synthetic fronts."""

from __future__ import annotations

import numpy as np
import pytest

from mofql import plots
from mofql.starts import evaluation_starts


def test_the_trajectory_grid_is_the_policys_rollouts(small_result):
    policy = small_result.policy
    start = evaluation_starts(policy.config)[0]
    figure = plots.trajectories_figure(policy, start)
    assert len(figure.axes) == 25
    for r, phi in enumerate(plots.PAPER_PHIS):
        for c, theta in enumerate(plots.PAPER_THETAS):
            rollout = policy.rollout(start, theta, phi)
            ax = figure.axes[r * 5 + c]
            assert f"{rollout.outcome} ({rollout.steps})" in ax.get_title()
            evader = ax.lines[0].get_xydata()
            np.testing.assert_allclose(evader, rollout.trajectory[:, :2])
    assert plots.png(figure).startswith(b"\x89PNG")


def test_the_sweep_figure_plots_means_over_seeds():
    cells = [
        {"config": {"n_rays": h, "tau": tau, "gamma": 0.9}, "hv": h + tau + seed, "wall": 1.0}
        for h in (5, 10)
        for tau in (1.0, 2.0)
        for seed in (0.0, 1.0)
    ]
    figure = plots.sweep_figure(cells)
    by_tau = {line.get_label(): line.get_ydata() for line in figure.axes[0].lines}
    np.testing.assert_allclose(by_tau["tau = 1"], [5 + 1 + 0.5, 10 + 1 + 0.5])
    np.testing.assert_allclose(by_tau["tau = 2"], [5 + 2 + 0.5, 10 + 2 + 0.5])
    # a full grid draws the paper's slices: per tau at gamma = 0.9, per gamma at tau = 2
    grid = [
        {"config": {"n_rays": h, "tau": tau, "gamma": gamma}, "hv": 10**gamma * h * tau, "wall": 1}
        for h in (5, 10)
        for tau in (1.0, 2.0)
        for gamma in (0.1, 0.9, 3.0)
    ]
    figure = plots.sweep_figure(grid)
    assert "(gamma = 0.9)" in figure.axes[0].get_title()
    assert "(tau = 2)" in figure.axes[1].get_title()
    by_gamma = {line.get_label(): line.get_ydata() for line in figure.axes[1].lines}
    np.testing.assert_allclose(by_gamma["gamma = 3"], [1000 * 5 * 2, 1000 * 10 * 2])
    assert figure.axes[1].get_yscale() == "log" and figure.axes[0].get_yscale() == "linear"
    with pytest.raises(ValueError, match="no finished cell"):
        plots.sweep_figure(
            [{"config": {"n_rays": 5, "tau": 1, "gamma": 0.9}, "hv": None, "wall": 0}]
        )


def test_the_synthetic_figure_finds_each_surface():
    figure = plots.synthetic_figure()
    titles = [ax.get_title() for ax in figure.axes]
    assert [t.split(":")[0] for t in titles] == ["convex", "plane", "concave"]
    assert all("150 of 500 on the front" in t for t in titles)
