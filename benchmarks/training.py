"""Training throughput: microseconds per step, seconds per episode, steps per episode, peak
memory and policy file size of the paper preset at H in {5, 10, 20, 30, 50}, each H in a
fresh process, on one thread and on THREADS.

    .venv/bin/python -m benchmarks.run --only training report
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
from pathlib import Path

from mofql.paper import H_VALUES

ROOT = Path(__file__).resolve().parent.parent
EPISODES = {5: 200, 10: 150, 20: 80, 30: 50, 50: 30}
THREADS = 2  # the cores of the machine the targets are for
REPEATS = 3

_CHILD = """
import json, os, resource, sys, tempfile, time
from mofql.config import TrainConfig
from mofql.train import run
h, episodes, threads = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
preset = sys.argv[4] if len(sys.argv) > 4 else "paper"
config = TrainConfig.preset(preset, n_rays=h, episodes=episodes, seed=0, probe_every=0)
run(config.replace(episodes=1), threads=threads)  # compiled kernels loaded
result = run(config, threads=threads)
with tempfile.TemporaryDirectory() as folder:
    path = os.path.join(folder, "policy.npz")
    result.policy.save(path)
    size = os.path.getsize(path)
print(json.dumps({
    "H": h, "episodes": episodes, "steps": result.steps, "seconds": result.wall_time,
    "preset": preset, "decision_interval": config.decision_interval,
    "decisions": sum(-(-m.steps // config.decision_interval) for m in result.metrics),
    "rules": config.rule_count(),
    "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "policy_file_mb": size / 2**20,
}))
"""


def train_child(h: int, threads: int, preset: str = "paper", episodes: int = 0) -> dict:
    """One training run of `preset` with H = `h` in a fresh process, after a warm-up
    episode: its steps, seconds, peak memory and policy file size."""
    episodes = episodes or EPISODES[h]
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(h), str(episodes), str(threads), preset],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_training() -> list[dict]:
    """Per H, REPEATS rounds of one process on one thread then one on THREADS
    threads (each step's rule updates spread over them), alternating; medians."""
    rows = []
    for h in H_VALUES:
        serial, threaded = [], []
        for _ in range(REPEATS):
            serial.append(train_child(h, 1))
            threaded.append(train_child(h, THREADS))
        row = dict(serial[0])
        row["us_per_step"] = statistics.median(1e6 * r["seconds"] / r["steps"] for r in serial)
        row["seconds_per_episode"] = (
            statistics.median(r["seconds"] for r in serial) / row["episodes"]
        )
        row["steps_per_episode"] = row["steps"] / row["episodes"]
        row["peak_rss_mb"] = max(r["peak_rss_mb"] for r in serial)
        row["threads"] = THREADS
        row["us_per_step_threads"] = statistics.median(
            1e6 * r["seconds"] / r["steps"] for r in threaded
        )
        row["repeats"] = REPEATS
        rows.append(row)
        print(
            f"H={h:2d}: {row['us_per_step']:8.1f} us/step ({row['us_per_step_threads']:.1f} on "
            f"{THREADS} threads), {row['seconds_per_episode']:.4f} s/episode, "
            f"{row['steps_per_episode']:.1f} steps/episode, peak {row['peak_rss_mb']:.0f} MB, "
            f"policy file {row['policy_file_mb']:.2f} MB",
            flush=True,
        )
    return rows


def training_section(rows: list[dict]) -> list[str]:
    lines = [
        "## Training throughput",
        "",
        "The paper preset (alpha 0.01, tau 2, gamma 0.9, 7 actions, 1080 rules) at each "
        "H, one process per H on one thread, after one warm-up episode; then the same run "
        f"in another process with `threads={THREADS}` (`run(config, threads=...)`, "
        "`mofql train --threads`: each step's rule updates spread over the threads, the "
        f"same Q-sets exactly); {REPEATS} rounds alternating, medians. Peak memory is "
        "the one-thread processes' largest peak resident set (Python, numpy and numba "
        "included).",
        "",
        f"| H | us / step | us / step, {THREADS} threads | speed-up | s / episode | "
        "steps / episode | episodes timed | peak memory (MB) | policy file (MB) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        threaded = r.get("us_per_step_threads")
        lines.append(
            f"| {r['H']} | {r['us_per_step']:.1f} | "
            + (
                f"{threaded:.1f} | {r['us_per_step'] / threaded:.2f}x | "
                if threaded
                else "- | - | "
            )
            + f"{r['seconds_per_episode']:.4f} | {r['steps_per_episode']:.1f} | "
            f"{r['episodes']} | {r['peak_rss_mb']:.0f} | {r['policy_file_mb']:.2f} |"
        )
    lines.append("")
    return lines
