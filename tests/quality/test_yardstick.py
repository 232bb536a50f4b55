"""Metrics against the planner (mofql.quality.yardstick), the streams of held-out starts,
the scenarios and the paired verdicts of a comparison, on tiny settings."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mofql.cli import main
from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.evaluation import HELD_OUT_TAG, held_out_starts, measurement_config, simplex_weights
from mofql.game import CAPTURED, TARGET
from mofql.planner import PlannerSettings
from mofql.quality import report
from mofql.quality.harness import Settings, compare, preference_weights_of, preferences
from mofql.quality.verdicts import Table
from mofql.quality.yardstick import (
    rate_on,
    regret,
    seed_scores,
    served_utility_ratio,
    simplex_utility_ratio,
)
from mofql.scenarios import SCENARIOS, training_start

pytestmark = pytest.mark.slow  # plans and measures every scenario

REFERENCE = np.array([-4.5, -2.0, -3.0])
ROOT = Path(__file__).resolve().parents[2]


def test_regret_is_the_weighted_gap_to_the_planner_per_preference():
    rng = np.random.default_rng(0)
    method = rng.normal(size=(4, 10, 3))
    gap = np.array([0.5, 1.0, 2.0])
    weights = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.2, 0.3, 0.5]])
    got = regret(method, method + gap, weights)
    np.testing.assert_allclose(got, weights @ gap)
    assert regret(method, method, weights) == pytest.approx(np.zeros(4))


def test_normalised_expected_utility_is_one_for_the_planner_itself_and_a_share_below():
    rng = np.random.default_rng(1)
    planner = rng.uniform(0, 2, size=(5, 3))
    weights = rng.dirichlet(np.ones(3), size=5)
    assert served_utility_ratio(planner, planner, weights, REFERENCE) == pytest.approx(1.0)
    # halfway between the reference point and the planner: half the utility
    half = REFERENCE + (planner - REFERENCE) / 2
    assert served_utility_ratio(half, planner, weights, REFERENCE) == pytest.approx(0.5)
    # on the simplex: one point equal to the planner's for every weight is the planner
    simplex = simplex_weights()
    same = np.tile([1.0, 0.5, -1.0], (len(simplex), 1))
    assert simplex_utility_ratio(same[:1], same, simplex, REFERENCE) == pytest.approx(1.0)
    # by hand: two weights, the method's best point for each
    front = np.array([[0.0, 0.0, 0.0], [-4.5, 4.0, -3.0]])
    w = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    planner_means = np.array([[1.5, 0.0, 0.0], [0.0, 4.0, 0.0]])
    # achieved: w1 -> 4.5 (first point), w2 -> 6 (second); attainable: 6 and 6
    assert simplex_utility_ratio(front, planner_means, w, REFERENCE) == pytest.approx(10.5 / 12)


def test_rates_on_winnable_starts_count_only_those_starts():
    outcomes = np.array([TARGET, CAPTURED, TARGET, TARGET])
    assert rate_on(outcomes, [True, True, False, False], TARGET) == 0.5
    assert math.isnan(rate_on(outcomes, [False] * 4, TARGET))
    with pytest.raises(ValueError, match="one shape"):
        rate_on(outcomes, [True], TARGET)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: regret(np.zeros((2, 3, 3)), np.zeros((2, 4, 3)), np.zeros((2, 3))), "same"),
        (lambda: regret(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3))), "dimensions"),
        (
            lambda: served_utility_ratio(
                np.zeros((2, 3)), [[np.nan] * 3] * 2, np.ones((2, 3)), REFERENCE
            ),
            "finite",
        ),
        (
            lambda: served_utility_ratio(
                np.zeros((1, 3)), REFERENCE.reshape(1, 3), np.ones((1, 3)), REFERENCE
            ),
            "positive",
        ),
        (
            lambda: simplex_utility_ratio(
                np.zeros((0, 3)), np.zeros((2, 3)), np.ones((2, 3)), REFERENCE
            ),
            "at least one point",
        ),
        (
            lambda: served_utility_ratio(np.zeros((2, 3)), np.ones((2, 3)), np.ones((2, 3)), 0),
            "reference must be 3 numbers",
        ),
    ],
)
def test_bad_input_is_refused(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# --- the streams of held-out starts ------------------------------------------------------


def test_the_selection_stream_is_the_one_settings_were_always_chosen_on_and_test_is_new():
    config = measurement_config(TrainConfig())
    selection = held_out_starts(config, 20)
    rng = np.random.default_rng([HELD_OUT_TAG, 0, 0])  # the stream before it had a name
    np.testing.assert_array_equal(selection, [training_start(config, rng) for _ in range(20)])
    test = held_out_starts(config, 20, stream="test")
    assert not np.isclose(selection[:, None, :], test[None, :, :]).all(axis=2).any()
    with pytest.raises(ValueError, match="unknown start stream 'train'"):
        held_out_starts(config, 5, stream="train")


def test_a_scenarios_starts_are_drawn_by_the_scenario():
    config = measurement_config(TrainConfig())
    close = held_out_starts(config, 50, scenario=SCENARIOS["close_starts"])
    distance = np.hypot(close[:, 0] - close[:, 3], close[:, 1] - close[:, 4])
    assert ((distance >= 1.5) & (distance <= 3.0)).all()
    training = held_out_starts(config, 50, scenario=SCENARIOS["straight"])
    np.testing.assert_array_equal(training, held_out_starts(config, 50))


def test_the_test_stream_is_refused_unless_for_the_final_report():
    with pytest.raises(ValueError, match="the test stream is for the final report"):
        Settings(stream="test")
    assert Settings(stream="test", final=True).stream == "test"
    with pytest.raises(ValueError, match="unknown start stream"):
        Settings(stream="validation")
    with pytest.raises(ValueError, match="unknown scenario"):
        Settings(scenarios=("moon",))
    with pytest.raises(ValueError, match="beside 'standard'"):
        Settings(scenarios=("standard",))


def test_an_ablation_asked_for_the_test_stream_is_refused_without_final():
    done = subprocess.run(
        [sys.executable, "experiments/ablation.py", "--stream", "test", "--seeds", "1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode != 0
    assert "the test stream is for the final report" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_compare_refuses_the_test_stream_without_final_in_one_line(capsys, tmp_path):
    assert main(["compare", "--stream", "test", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--final" in err


# --- a comparison with the planner and scenarios -----------------------------------------

TINY = Settings(
    methods=("mofql", "scalarised", "controllers", "planner"),
    seeds=2,
    episodes=8,
    starts=8,
    workers=1,
    scenarios=("straight", "close_starts"),
    planner=PlannerSettings(beam=16),
)


@pytest.fixture(scope="module")
def tiny():
    return compare(TINY)


def test_every_method_is_measured_in_every_scenario_on_that_scenarios_starts(tiny):
    for scenario in TINY.all_scenarios:
        rows = [r for r in tiny.rows if r.scenario == scenario]
        assert len([r for r in rows if r.method == "mofql"]) == TINY.seeds * 28
        assert len([r for r in rows if r.method == "planner"]) == 28
        assert {r.method for r in rows} >= {"go_to_target", "flee", "straight"}
        stick = tiny.yardsticks[scenario]
        assert stick.winnable.shape == stick.evadable.shape == (TINY.starts,)
        for r in rows:
            assert r.start_outcomes.shape == (TINY.starts,)
            assert r.start_returns.shape == (TINY.starts, 3)
            np.testing.assert_allclose(r.start_returns.mean(axis=0), r.mean_discounted_return)
    close = tiny.held["close_starts"]
    assert not np.array_equal(close, tiny.held["standard"])
    np.testing.assert_array_equal(tiny.held["straight"], tiny.held["standard"])
    assert tiny.yardsticks["standard"].simplex_returns.shape == (66, 3)
    assert tiny.yardsticks["straight"].simplex_returns is None


def test_a_straight_pursuer_is_easier_to_escape_than_pure_pursuit(tiny):
    # the planner's decisions: at least as many starts winnable against a pursuer that never
    # turns as against one that chases (same starts)
    assert tiny.yardsticks["straight"].winnable.sum() >= tiny.yardsticks["standard"].winnable.sum()
    assert tiny.yardsticks["straight"].evadable.sum() >= tiny.yardsticks["standard"].evadable.sum()


def test_the_yardstick_sits_at_or_above_every_controller_on_every_start(tiny):
    # a beam of 16 alone can lose to a controller; the yardstick then takes that controller's
    # play, so no controller beats it and no start a controller wins (or survives) is called
    # unwinnable (or unevadable)
    weights = preference_weights_of(preferences())
    labels = [p.label for p in preferences()]
    for scenario in TINY.all_scenarios:
        rows = [r for r in tiny.rows if r.scenario == scenario]
        planned = {r.preference: r for r in rows if r.method == "planner"}
        planner = np.array(
            [(planned[label].start_returns @ w) for label, w in zip(labels, weights, strict=True)]
        )
        stick = tiny.yardsticks[scenario]
        for name in CONTROLLERS:
            (row,) = [r for r in rows if r.method == name]
            assert np.all(planner >= (row.start_returns @ weights.T).T - 1e-12), (scenario, name)
            assert stick.winnable[row.start_outcomes == TARGET].all(), (scenario, name)
            assert stick.evadable[row.start_outcomes != CAPTURED].all(), (scenario, name)


def test_the_scores_against_the_planner_are_those_of_the_rows(tiny):
    scores = seed_scores(tiny, "standard")
    assert "planner" not in scores and {"mofql", "scalarised", "go_to_target"} <= set(scores)
    assert len(scores["mofql"]["neu_served"]) == TINY.seeds
    stick = tiny.yardsticks["standard"]
    row = next(
        r for r in tiny.rows if (r.method, r.seed, r.preference) == ("mofql", 1, "target only")
    )
    assert scores["mofql"]["target_on_winnable"][1] == rate_on(
        row.start_outcomes, stick.winnable, TARGET
    )
    planned = [
        r for r in tiny.rows if r.method == "planner" and r.scenario == "standard"
    ]  # in preferences() order
    mine = [r for r in tiny.rows if (r.method, r.seed, r.scenario) == ("mofql", 0, "standard")]
    expected = regret(
        np.array([r.start_returns for r in mine]),
        np.array([r.start_returns for r in planned]),
        preference_weights_of(preferences()),
    ).mean()
    assert scores["mofql"]["regret"][0] == pytest.approx(expected)


def test_the_report_names_every_verdicts_paired_test_and_every_scenario(tiny, tmp_path):
    report.write(tiny, tmp_path, "mofql compare (test)", figures=False)
    text = (tmp_path / "quality.md").read_text()
    assert "## Against the planner" in text and "## Robustness" in text
    assert "the planner's rows are its return-maximising plays" in text.lower()
    for scenario in TINY.all_scenarios:
        assert f"**{scenario}**" in text
    verdicts = text.split("## Verdicts")[1].split("## Methods")[0].strip().splitlines()
    assert verdicts and all("paired bootstrap" in line for line in verdicts)
    assert any("McNemar per seed" in line for line in verdicts)
    assert "the selection stream" in text


def test_seed_level_rates_are_the_mean_of_each_seeds_rate(tiny):
    table = Table(tiny, "standard")
    seed_level, pooled = table.rate("mofql", "target only", "target")
    per_seed = [
        r.outcome_counts["target"] / r.starts
        for r in tiny.rows
        if (r.method, r.preference, r.scenario) == ("mofql", "target only", "standard")
    ]
    assert seed_level.mean == pytest.approx(np.mean(per_seed))
    assert pooled.mean == pytest.approx(np.mean(per_seed))  # equal starts per seed
    assert 0.0 <= seed_level.low <= seed_level.mean <= seed_level.high <= 1.0
