"""Evaluation speed: the harness's measurement of one policy (28 preferences x 200
held-out starts, compiled and batched) against the same episodes one `Policy.rollout` at a
time, and the cost of training-time probes (`probe_every`) against training without them.

    .venv/bin/python -m benchmarks.run --only evaluation report
"""

from __future__ import annotations

import statistics
import time
from datetime import UTC, datetime

from mofql.config import TrainConfig
from mofql.evaluation import held_out_starts
from mofql.quality.harness import preferences
from mofql.quality.stored import evaluate_policy
from mofql.train import run

REPEATS = 5
PROBE_ROUNDS = 3
PROBE_EPISODES = 500


def _median_seconds(call, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        call()
        times.append(time.perf_counter() - began)
    return statistics.median(times)


def bench_evaluation() -> dict:
    config = TrainConfig()  # the project defaults: H = 10, 5000 episodes
    policy = run(config).policy
    evaluate_policy(policy)  # compiled once before timing
    batched = _median_seconds(lambda: evaluate_policy(policy))
    starts = held_out_starts(config, 200)
    prefs = preferences()

    def one_by_one() -> None:
        for p in prefs:
            for start in starts:
                policy.rollout(start, p.theta, p.phi)

    one_by_one()
    single = _median_seconds(one_by_one, repeats=1)
    with_probe, without = [], []
    for _ in range(PROBE_ROUNDS):
        for every, into in ((50, with_probe), (0, without)):
            result = run(config.replace(episodes=PROBE_EPISODES, probe_every=every))
            into.append(result.wall_time)
    row = {
        "measured": f"{datetime.now(UTC):%Y-%m-%d}",
        "episodes": config.episodes,
        "preferences": len(prefs),
        "starts": len(starts),
        "batched_seconds": batched,
        "one_by_one_seconds": single,
        "probe_every": 50,
        "probe_starts": config.probe_starts,
        "probe_episodes": PROBE_EPISODES,
        "train_with_probes_seconds": statistics.median(with_probe),
        "train_without_probes_seconds": statistics.median(without),
    }
    print(
        f"evaluate_policy: {batched:.3f} s for {len(prefs)} x {len(starts)} episodes "
        f"({single:.2f} s one Policy.rollout at a time); training {PROBE_EPISODES} episodes "
        f"{row['train_with_probes_seconds']:.2f} s with probes every 50, "
        f"{row['train_without_probes_seconds']:.2f} s without",
        flush=True,
    )
    return row


def evaluation_section(row: dict) -> list[str]:
    overhead = row["train_with_probes_seconds"] / row["train_without_probes_seconds"] - 1
    return [
        "## Evaluation",
        "",
        "The harness's measurement of one policy (`mofql.quality.stored.evaluate_policy`, "
        "what `mofql compare --policy` prints and a finished job stores): the project "
        f"defaults' policy ({row.get('episodes', 5000)} episodes, H = 10), "
        f"{row['preferences']} preferences x "
        f"{row['starts']} held-out starts, greedy, every preference's rule table computed "
        "once and all episodes in one compiled call on one thread; median of "
        f"{REPEATS} calls. Beside it the same episodes one `Policy.rollout` call at a time. "
        f"Measured {row['measured']}.",
        "",
        "| episodes | batched (s) | one rollout at a time (s) | ratio | target |",
        "|---|---|---|---|---|",
        f"| {row['preferences'] * row['starts']:,} | {row['batched_seconds']:.3f} | "
        f"{row['one_by_one_seconds']:.2f} | "
        f"{row['one_by_one_seconds'] / row['batched_seconds']:.0f}x | at most 5 s |",
        "",
        f"Training-time probes (every {row['probe_every']} episodes, {row['probe_starts']} "
        f"starts at the three axis preferences): {PROBE_EPISODES} training episodes of the "
        f"defaults took {row['train_with_probes_seconds']:.2f} s with them and "
        f"{row['train_without_probes_seconds']:.2f} s without (medians of {PROBE_ROUNDS} "
        f"alternating rounds): {100 * overhead:+.1f}% (target: at most 10%).",
        "",
    ]
