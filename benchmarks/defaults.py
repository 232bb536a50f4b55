"""Training throughput of the project's defaults beside the paper preset at H = 10: per
physics step and per decision, each run in a fresh process on one thread.

    .venv/bin/python -m benchmarks.run --only defaults report
"""

from __future__ import annotations

import statistics

from benchmarks.training import REPEATS, train_child

EPISODES = {"default": 400, "paper": 150}  # each about 10-30 s at H = 10


def bench_defaults() -> list[dict]:
    """The project's defaults beside the paper preset at H = 10, one thread, each in a
    fresh process, REPEATS rounds alternating; medians per physics step."""
    runs: dict[str, list[dict]] = {"default": [], "paper": []}
    for _ in range(REPEATS):
        for preset in runs:
            runs[preset].append(train_child(10, 1, preset, EPISODES[preset]))
    rows = []
    for preset, results in runs.items():
        row = dict(results[0])
        row["us_per_step"] = statistics.median(1e6 * r["seconds"] / r["steps"] for r in results)
        row["us_per_decision"] = statistics.median(
            1e6 * r["seconds"] / r["decisions"] for r in results
        )
        row["steps_per_episode"] = statistics.median(r["steps"] / r["episodes"] for r in results)
        row["repeats"] = REPEATS
        rows.append(row)
        print(
            f"{preset}: {row['us_per_step']:.1f} us per physics step, "
            f"{row['us_per_decision']:.1f} us per decision, {row['rules']} rules",
            flush=True,
        )
    return rows


def defaults_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Training throughput: the project's defaults beside the paper preset",
        "",
        "H = 10, one thread, each run in a fresh process after one warm-up episode, "
        f"{REPEATS} rounds alternating, medians. A step is one physics step "
        "(0.1 s of game time); the defaults decide every `decision_interval` steps, and "
        "their rules fire on five inputs instead of four (docs/algorithm.md).",
        "",
        "| preset | rules | decision interval | us / physics step | us / decision | "
        "steps / episode | episodes timed |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['preset']} | {r['rules']} | {r['decision_interval']} | "
            f"{r['us_per_step']:.1f} | {r['us_per_decision']:.1f} | "
            f"{r['steps_per_episode']:.1f} | {r['episodes']} |"
        )
    lines.append("")
    return lines
