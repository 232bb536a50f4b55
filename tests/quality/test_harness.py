"""The comparison harness end to end on tiny settings, and its report."""

from __future__ import annotations

import csv
import importlib.util
import json
import math

import numpy as np
import pytest

from mofql.cli import main
from mofql.config import TrainConfig
from mofql.controllers import CONTROLLERS
from mofql.evaluation import QUALITY_REFERENCE
from mofql.pareto import hypervolume, non_dominated
from mofql.quality import harness, report
from mofql.quality.harness import Settings, compare, preferences
from mofql.quality.stored import evaluate_policy
from mofql.train import run

pytestmark = pytest.mark.slow  # trains and measures for real

TINY = Settings(
    methods=("mofql", "paper", "scalarised", "scalarised-each", "controllers"),
    seeds=2,
    episodes=6,
    starts=6,
    workers=1,
)


@pytest.fixture(scope="module")
def tiny():
    return compare(TINY)


def test_preferences_are_the_paper_grid_and_the_three_axes():
    prefs = preferences()
    assert len(prefs) == 28
    assert sum(p.in_grid for p in prefs) == 25
    assert {(p.theta, p.phi) for p in prefs if not p.in_grid} == {
        (math.pi / 2, 0.0),
        (math.pi / 2, math.pi / 2),
        (0.0, 0.0),
    }


def test_every_method_seed_and_preference_is_one_row(tiny):
    learning = ("mofql", "paper", "scalarised", "scalarised-each")
    for method in learning:
        rows = [r for r in tiny.rows if r.method == method]
        assert len(rows) == TINY.seeds * 28
        assert {r.seed for r in rows} == {0, 1}
    assert {r.method for r in tiny.rows} == {*learning, *CONTROLLERS}
    for r in tiny.rows:
        assert sum(r.outcome_counts.values()) == r.starts == TINY.starts


def test_scalarised_runs_share_the_mofql_steps_or_each_get_them(tiny):
    representatives, run_of = harness._weight_runs(preferences())
    # the grid's theta = 0 row and obstacle only are one weight vector: 23 runs of 28
    assert len(representatives) == 23
    for seed in range(TINY.seeds):
        mofql = next(r for r in tiny.rows if r.method == "mofql" and r.seed == seed)
        for method, total in (("scalarised", 1), ("scalarised-each", 23)):
            rows = [r for r in tiny.rows if r.method == method and r.seed == seed]
            steps = {run_of[i]: r.train_steps for i, r in enumerate(rows)}
            assert sum(steps.values()) == total * mofql.train_steps
            assert max(steps.values()) - min(steps.values()) <= (1 if total == 1 else 0)


def test_mofql_rows_are_the_policys_own_rollouts(tiny):
    """The harness measures what the trained policy does from the held-out starts."""
    config = TINY.mofql_config(1)
    policy = run(config).policy
    pref = preferences()[-2]  # target only
    row = next(
        r for r in tiny.rows if r.method == "mofql" and r.seed == 1 and r.preference == pref.label
    )
    outcomes = [policy.rollout(s, pref.theta, pref.phi).outcome for s in tiny.starts]
    assert row.outcome_counts == {o: outcomes.count(o) for o in row.outcome_counts}


def test_the_report_has_its_tables_csv_and_figures(tiny, tmp_path):
    summary = report.write(tiny, tmp_path, "mofql compare (test)")
    text = (tmp_path / "quality.md").read_text()
    for heading in ("## Methods", "## Outcome rates", "## Return fronts", "## The paper's trends"):
        assert heading in text
    assert "target only: target" in text and "go_to_target" in text
    rows = list(csv.DictReader((tmp_path / "quality.csv").open()))
    assert len(rows) == len(tiny.rows)
    assert set(report.CSV_COLUMNS) == set(rows[0])
    for name in ("outcomes.png", "fronts.png"):
        assert (tmp_path / "quality" / name).read_bytes()[:4] == b"\x89PNG"
    # a front's hypervolume is that of the non-dominated mean returns from the fixed point
    key = ("mofql", 0)
    points = [r.mean_discounted_return for r in tiny.rows if (r.method, r.seed) == key]
    assert summary.front_metrics[key]["hypervolume"] == pytest.approx(
        hypervolume(non_dominated(points), QUALITY_REFERENCE)
    )
    assert summary.front_metrics[key]["igd_plus"] >= 0


@pytest.mark.parametrize(
    ("rho", "low", "high", "sign", "expected"),
    [
        (0.5, 0.2, 0.7, +1, "the paper's direction"),
        (0.5, 0.2, 0.7, -1, "against the paper"),
        (-0.5, -0.7, -0.2, -1, "the paper's direction"),
        (0.1, -0.2, 0.4, +1, "no trend shown (interval contains 0)"),
    ],
)
def test_trend_verdicts(rho, low, high, sign, expected):
    assert report.verdict(rho, low, high, sign) == expected


def test_bad_settings_are_refused_before_anything_runs():
    with pytest.raises(ValueError, match="unknown method"):
        Settings(methods=("mofql", "magic"))
    with pytest.raises(ValueError, match="seeds must be a positive integer"):
        Settings(seeds=0)
    with pytest.raises(ValueError, match="unknown field"):
        Settings(mofql_overrides={"no_such_setting": 1})
    with pytest.raises(ValueError, match="discount"):
        Settings(discount=0.0)
    for steps in (0, -5, 2.5, True, "1000"):
        with pytest.raises(ValueError, match="baselines_steps must be a positive integer"):
            Settings(methods=("morl-baselines",), baselines_steps=steps)
    with pytest.raises(ValueError, match="morl-baselines method alone"):
        Settings(methods=("mofql",), baselines_steps=1000)
    assert Settings(methods=("morl-baselines",), baselines_steps=1000).baselines_steps == 1000


def test_compare_command_writes_the_report(tmp_path, capsys):
    out = tmp_path / "q"
    code = main(
        [
            "compare",
            "--methods",
            "mofql,controllers",
            "--seeds",
            "1",
            "--episodes",
            "3",
            "--starts",
            "4",
            "--workers",
            "1",
            "--quiet",
            "--no-figures",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    assert (out / "quality.md").exists() and (out / "quality.csv").exists()
    assert not (out / "quality").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--methods", "mofql,nonsense"], "unknown method(s) nonsense"),
        (["--seeds", "0"], "seeds must be a positive integer"),
        (["--set", "tau=-1"], "tau must be at least 0"),
        (["--methods", "mofql", "--baselines-steps", "0"], "baselines_steps must be a positive"),
        (["--methods", "mofql", "--baselines-steps", "100"], "morl-baselines method alone"),
        pytest.param(
            ["--methods", "morl-baselines"],
            "morl-baselines",
            marks=pytest.mark.skipif(
                importlib.util.find_spec("morl_baselines") is not None,
                reason="MORL-Baselines is installed here: the method would run",
            ),
        ),
    ],
)
def test_compare_command_refuses_bad_arguments_in_one_line(args, message, capsys, tmp_path):
    assert main(["compare", *args, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_compare_policy_prints_the_evaluation_a_job_stores(tmp_path, capsys):
    config = TrainConfig(episodes=4, n_rays=3, seed=2)
    policy = run(config).policy
    path = tmp_path / "p.npz"
    policy.save(path)
    assert main(["compare", "--policy", str(path), "--starts", "7", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(json.dumps(evaluate_policy(policy, starts=7)))
    headline = printed["headline"]
    target_only = next(p for p in printed["preferences"] if p["preference"] == "target only")
    assert headline["target_only_target_rate"] == target_only["outcome_rates"]["target"]
    assert len(printed["preferences"]) == 28
    front = np.array(printed["front"]["points"])
    assert printed["front"]["cardinality"] == len(front) == len(non_dominated(front))
    # against the planner: the normalised expected utility in the headline, the regret of
    # every preference, and how many of the 7 starts can be won or evaded at all
    yardstick = printed["yardstick"]
    assert headline["normalised_expected_utility"] == yardstick["normalised_expected_utility"]
    assert math.isfinite(headline["normalised_expected_utility"])
    assert len(yardstick["regret"]) == 28
    assert yardstick["mean_regret"] == pytest.approx(np.mean(yardstick["regret"]))
    assert 0 <= yardstick["winnable_starts"] <= 7 and 0 <= yardstick["evadable_starts"] <= 7


def test_a_game_too_costly_to_plan_gets_no_yardstick():
    from mofql.quality.yardstick import EVALUATION_PLANNING_SECONDS

    config = TrainConfig(
        episodes=1, n_rays=3, max_steps=10_000, decision_interval=1, n_actions=101, probe_every=0
    )
    evaluation = evaluate_policy(run(config).policy, starts=20)
    assert evaluation["yardstick"] is None
    assert evaluation["headline"]["normalised_expected_utility"] is None
    assert EVALUATION_PLANNING_SECONDS <= 300  # a stored evaluation waits minutes at most


def test_harness_names_are_exported():
    assert set(harness.__all__) <= set(dir(harness))


def test_the_measurement_game_can_be_changed_and_drops_bonuses():
    def flee(settings: Settings) -> dict:
        return next(r for r in compare(settings).rows if r.method == "flee").outcome_counts

    walled = Settings(methods=("controllers",), starts=30, workers=1)
    assert walled.evaluation_config().arena_edge == "wall"  # the default game
    assert flee(walled)["out_of_bounds"] == 0
    ending = Settings(
        methods=("controllers",), starts=30, workers=1, evaluation_overrides={"arena_edge": "end"}
    )
    assert ending.evaluation_config().arena_edge == "end"
    assert flee(ending)["out_of_bounds"] == 30  # every episode leaves an ending arena
    with pytest.raises(ValueError, match="unknown field"):
        Settings(evaluation_overrides={"arena_sides": 3})
    bonus = Settings(evaluation_overrides={"bonus_captured": [-10.0, 0.0, 0.0]})
    assert bonus.evaluation_config().bonus_captured == (0.0, 0.0, 0.0)


def test_a_policy_is_measured_in_its_own_game():
    policy = run(TrainConfig(episodes=3, n_rays=3, arena_edge="wall")).policy
    evaluation = evaluate_policy(policy, starts=10)
    assert all(p["outcome_counts"]["out_of_bounds"] == 0 for p in evaluation["preferences"])
    # and a policy of an ending arena (not the default) in its own, which it leaves
    policy = run(TrainConfig(episodes=3, n_rays=3, arena_edge="end")).policy
    evaluation = evaluate_policy(policy, starts=10)
    assert any(p["outcome_counts"]["out_of_bounds"] > 0 for p in evaluation["preferences"])


def test_the_planners_convergence_line_reads_its_own_width_from_the_planner_rows():
    from mofql.planner import PlannerSettings, plan
    from mofql.quality.harness import (
        CONVERGENCE_STARTS,
        _planned_config,
        preference_weights_of,
    )

    settings = Settings(
        methods=("planner",),
        starts=CONVERGENCE_STARTS,
        workers=1,
        planner=PlannerSettings(beam=4),
    )
    convergence = compare(settings).yardsticks["standard"].convergence
    assert sorted(convergence) == [2, 4, 16]
    # the report's own width scores as its plans, made afresh, do
    weights = preference_weights_of(preferences())
    game = settings.evaluation_config().game_params()
    starts = settings.held_out()["standard"]
    again = plan(
        _planned_config(settings), starts, weights, settings.discount, game, settings.planner
    )
    assert convergence[4] == pytest.approx(float(again.scalarised(weights).mean()), abs=1e-12)
