"""The planner's speed (`mofql.planner`, the yardstick of docs/quality.md): CPU seconds of one
core per plan at the report's beam (128) and the default beam (512), in the standard scenario
and in two where no pursuer ends the episode early (a straight and a slower pursuer), for
the 28 served preferences from the first starts of the selection stream; the time of the
issue's question, 28 preferences x 200 starts, extrapolated from them (target: 10 min on
one core at the default beam).

    .venv/bin/python -m benchmarks.run --only planner report
"""

from __future__ import annotations

import time
from datetime import UTC, datetime

from mofql.evaluation import DISCOUNT
from mofql.planner import PlannerSettings, plan
from mofql.quality.harness import Settings, preference_weights_of, preferences

SCENARIOS = ("standard", "straight", "slow_pursuer")
BEAMS = (128, 512)
STARTS = {"standard": 20, "straight": 5, "slow_pursuer": 5}  # plans run to max_steps there
QUESTION = 28 * 200  # plans of the question
TARGET_MINUTES = 10.0


def bench_planner() -> dict:
    settings = Settings(scenarios=tuple(s for s in SCENARIOS if s != "standard"))
    held = settings.held_out()
    config = settings.mofql_config(0)
    weights = preference_weights_of(preferences())
    plan(config, held["standard"][:1], weights[:1], DISCOUNT, settings=PlannerSettings(beam=2))
    rows = []
    for scenario in SCENARIOS:
        game = settings.evaluation_config(scenario).game_params()
        starts = held[scenario][: STARTS[scenario]]
        for beam in BEAMS:
            began = time.process_time()
            plan(config, starts, weights, DISCOUNT, game, PlannerSettings(beam=beam))
            seconds = time.process_time() - began
            per_plan = seconds / (len(starts) * len(weights))
            rows.append(
                {
                    "scenario": scenario,
                    "beam": beam,
                    "plans": len(starts) * len(weights),
                    "seconds_per_plan": per_plan,
                    "question_minutes": per_plan * QUESTION / 60,
                }
            )
            print(
                f"planner {scenario:13s} beam {beam:4d}: {per_plan:.3f} s a plan, "
                f"28 x 200 in {per_plan * QUESTION / 60:.1f} min",
                flush=True,
            )
    return {"measured": f"{datetime.now(UTC):%Y-%m-%d}", "rows": rows}


def planner_section(result: dict) -> list[str]:
    lines = [
        "## The planner",
        "",
        "`mofql.planner.plan` (`benchmarks/planner.py`, measured "
        f"{result['measured']}): CPU seconds of one core per plan (one start, one weight "
        "vector; the beam search and the controllers' plays it compares with), for the 28 "
        "served preferences from the first starts of the selection stream, the defaults' "
        "7 actions every 5 steps; the issue's question, 28 preferences x 200 starts, "
        f"extrapolated from them (target: {TARGET_MINUTES:g} min on one core at the default "
        "beam of 512). Where the pursuer cannot end the episode early (a straight or a "
        "slower pursuer) every beam node plays to `max_steps`.",
        "",
        "| scenario | beam | plans timed | s a plan | 28 x 200 (min) | target |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for r in result["rows"]:
        target = (
            ("met" if r["question_minutes"] <= TARGET_MINUTES else "missed")
            if r["beam"] == 512
            else ""
        )
        lines.append(
            f"| {r['scenario']} | {r['beam']} | {r['plans']} | {r['seconds_per_plan']:.3f} | "
            f"{r['question_minutes']:.1f} | {target} |"
        )
    lines.append("")
    return lines
