"""Cost estimates against measured runs: what `mofql.cost.estimate` says a job will take
at most (memory, time on one core) beside what a worker's job of that config takes: its
training, its policy file and the final evaluation, each config in a fresh process on one
thread. An estimate is an upper bound when its ratio (estimate / measured) is at least 1.

    .venv/bin/python -m benchmarks.run --only cost report
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path

from mofql.config import TrainConfig
from mofql.cost import estimate

ROOT = Path(__file__).resolve().parent.parent

# (label, preset, overrides): the configs a user is likely to submit, and the fields the
# estimate scales with
CASES = [
    ("defaults, 1000 episodes", "default", {"episodes": 1000}),
    ("defaults, 5000 episodes (the default job)", "default", {}),
    ("defaults, H = 20", "default", {"episodes": 500, "n_rays": 20}),
    ("defaults, H = 40", "default", {"episodes": 200, "n_rays": 40}),
    ("defaults, 15 actions", "default", {"episodes": 500, "n_actions": 15}),
    ("defaults, 500 evaluation starts", "default", {"episodes": 500, "eval_starts": 500}),
    (
        "defaults, every physics step a decision",
        "default",
        {"episodes": 300, "decision_interval": 1},
    ),
    ("paper preset (1000 episodes)", "paper", {}),
    ("paper preset, H = 30", "paper", {"episodes": 100, "n_rays": 30}),
]

_CHILD = """
import json, resource, sys, time
from mofql.quality.stored import evaluate_policy
from mofql.config import TrainConfig
from mofql.train import Checkpoint, run
config = TrainConfig.preset(sys.argv[1], **json.loads(sys.argv[2]))
warm = config.replace(episodes=2)
evaluate_policy(run(warm).policy, starts=2)  # compiled kernels loaded
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
began = time.perf_counter()
result = run(config)
checkpoint = Checkpoint(config, result.episodes_done, result.steps, result.policy.tables)
stored = [checkpoint.to_bytes(), result.policy.to_bytes()]  # what a worker writes
evaluation = evaluate_policy(result.policy)
seconds = time.perf_counter() - began
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({"seconds": seconds, "train_seconds": result.wall_time,
                  "steps": result.steps, "memory_bytes": peak - before,
                  "policy_bytes": len(stored[1])}))
"""


def _measure(preset: str, overrides: dict) -> dict:
    # an empty plan cache: the evaluation plans its yardstick, as a game's first job does
    with tempfile.TemporaryDirectory() as plans:
        out = subprocess.run(
            [sys.executable, "-c", _CHILD, preset, json.dumps(overrides)],
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
            env={**os.environ, "MOFQL_PLAN_CACHE": plans},
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_cost() -> dict:
    rows = []
    for label, preset, overrides in CASES:
        config = TrainConfig.preset(preset, **overrides)
        cost = estimate(config)
        measured = _measure(preset, overrides)
        row = {
            "label": label,
            "episodes": config.episodes,
            "estimated_seconds": cost.seconds,
            "measured_seconds": measured["seconds"],
            "estimated_memory_bytes": cost.memory_bytes,
            "measured_memory_bytes": measured["memory_bytes"],
            "estimated_policy_bytes": cost.policy_bytes,
            "measured_policy_bytes": measured["policy_bytes"],
        }
        rows.append(row)
        print(
            f"{label:45s} time {cost.seconds:8.1f} s estimated / {measured['seconds']:7.1f} s "
            f"measured = {cost.seconds / measured['seconds']:5.1f}x; memory "
            f"{cost.memory_bytes / 2**20:7.1f} / {measured['memory_bytes'] / 2**20:7.1f} MiB",
            flush=True,
        )
    return {"measured": f"{datetime.now(UTC):%Y-%m-%d}", "rows": rows}


def cost_section(result: dict) -> list[str]:
    rows = result["rows"]
    time_ratios = [r["estimated_seconds"] / r["measured_seconds"] for r in rows]
    memory_ratios = [r["estimated_memory_bytes"] / max(r["measured_memory_bytes"], 1) for r in rows]
    lines = [
        "## Cost estimates",
        "",
        "`mofql.cost.estimate(config)` is what the service refuses over-large jobs by "
        '(docs/api.md, "Limits by cost"). Beside each estimate, the same config run as a '
        "worker runs a job (`benchmarks/cost.py`, measured "
        f"{result['measured']}): the training, a checkpoint and the policy file serialised, "
        "and the final evaluation (28 preferences x 200 starts, its yardstick planned with an "
        "empty plan cache, as a game's first job plans it), in a fresh process on one "
        "thread after the compiled kernels are loaded. Memory measured is the growth of the "
        "process's peak resident size over the run. Ratio = estimate / measured: at least 1 "
        "is an upper bound.",
        "",
        "| Config | Episodes | Time estimated (s) | Measured (s) | Ratio | Memory estimated "
        "(MiB) | Measured (MiB) | Ratio | Policy file estimated / measured (MiB) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r, tr, mr in zip(rows, time_ratios, memory_ratios, strict=True):
        lines.append(
            f"| {r['label']} | {r['episodes']} | {r['estimated_seconds']:.1f} | "
            f"{r['measured_seconds']:.1f} | {tr:.1f} | "
            f"{r['estimated_memory_bytes'] / 2**20:.1f} | "
            f"{r['measured_memory_bytes'] / 2**20:.1f} | {mr:.1f} | "
            f"{r['estimated_policy_bytes'] / 2**20:.1f} / "
            f"{r['measured_policy_bytes'] / 2**20:.1f} |"
        )
    lines += [
        "",
        f"Time: the estimate is {min(time_ratios):.1f}-{max(time_ratios):.1f} times the "
        "measured time (it assumes every episode runs to `max_steps` and every Q-set is "
        f"full). Memory: {min(memory_ratios):.1f}-{max(memory_ratios):.1f} times the "
        "measured growth. "
        + (
            "Every estimate is an upper bound here."
            if min(time_ratios + memory_ratios) >= 1
            else "An estimate below 1 is not an upper bound on this run: see the row."
        ),
        "",
    ]
    return lines
