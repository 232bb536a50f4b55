"""The same 25-cell sweep on the local executor and on Ray, with the same 2 cores.

Each run starts a real `mofql serve` (its own SQLite file): with the local executor's 2
worker processes, or with `MOFQL_EXECUTOR=ray` against a local Ray instance of 2 CPUs
started here (`ray.init(num_cpus=2)`), whose dispatcher runs each job as a Ray task. The
runs alternate (local, ray, local, ray, ...) so both saw the same machine. Per run: the
sweep's wall time from creation to its last cell finished, and the jobs' own training
time (`wall_time` of each job, measured inside the runner). With 2 slots, the overhead
per job is `(2 * wall - sum of training times) / jobs`: what scheduling, claiming,
process start-up and storing the results cost beyond training.

    .venv/bin/python -m benchmarks.run --only executors report
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import httpx

from benchmarks.service import Service

CELLS = {"seed": [1, 2, 3, 4, 5], "tau": [1.0, 2.0, 5.0, 10.0, 20.0]}  # 25 cells
BASE = {"episodes": 100, "n_rays": 5, "eval_starts": 5}
SLOTS = 2
REPEATS = 2


def _sweep(url: str) -> dict:
    with httpx.Client(base_url=url, timeout=60) as client:
        began = time.monotonic()
        sweep = client.post("/v1/sweeps", json={"base": BASE, "grid": CELLS}).json()
        while not sweep["done"]:
            time.sleep(0.1)
            sweep = client.get(f"/v1/sweeps/{sweep['id']}").json()
        wall = time.monotonic() - began
    training = sum(c["wall_time"] for c in sweep["cells"])
    jobs = len(sweep["cells"])
    return {
        "jobs": jobs,
        "succeeded": sweep["counts"]["succeeded"],
        "wall_s": wall,
        "training_s": training,
        "overhead_per_job_s": (SLOTS * wall - training) / jobs,
    }


def bench_executors() -> dict:
    import ray

    ray.init(num_cpus=SLOTS, include_dashboard=False)
    address = ray.get_runtime_context().gcs_address
    runs: dict[str, list[dict]] = {"local": [], "ray": []}
    try:
        with tempfile.TemporaryDirectory() as scratch:
            for repeat in range(REPEATS):
                for name, env in (
                    ("local", {}),
                    ("ray", {"MOFQL_EXECUTOR": "ray", "MOFQL_RAY_ADDRESS": address}),
                ):
                    directory = Path(scratch) / f"{name}-{repeat}"
                    directory.mkdir()
                    with Service(directory, workers=SLOTS, env=env) as service:
                        runs[name].append(_sweep(service.url))
                        print(f"{name}: {runs[name][-1]}")
    finally:
        ray.shutdown()
    summary = {
        name: {
            key: statistics.median(r[key] for r in results)
            for key in ("wall_s", "training_s", "overhead_per_job_s")
        }
        | {"succeeded": min(r["succeeded"] for r in results), "jobs": results[0]["jobs"]}
        for name, results in runs.items()
    }
    return {"base": BASE, "grid": CELLS, "slots": SLOTS, "runs": runs, "summary": summary}


def executors_section(result: dict) -> list[str]:
    s = result["summary"]
    cells = " x ".join(f"{k} ({len(v)})" for k, v in result["grid"].items())
    lines = [
        "## Executors: local processes against Ray",
        "",
        f"`benchmarks/executors.py`: one sweep of {s['local']['jobs']} cells ({cells}; "
        f"base {result['base']}) through the API, on the local executor ({result['slots']} "
        f"worker processes) and on Ray (`MOFQL_EXECUTOR=ray`, a local Ray instance of "
        f"{result['slots']} CPUs, one dispatcher, each job a Ray task), the runs alternating; "
        f"medians of {len(result['runs']['local'])} runs each. Overhead per job = "
        f"({result['slots']} x wall - sum of the jobs' training time) / jobs.",
        "",
        "| executor | jobs succeeded | sweep wall (s) | training, summed (s) | "
        "overhead per job (s) |",
        "|---|---|---|---|---|",
    ]
    for name in ("local", "ray"):
        r = s[name]
        lines.append(
            f"| {name} | {r['succeeded']} of {r['jobs']} | {r['wall_s']:.1f} | "
            f"{r['training_s']:.1f} | {r['overhead_per_job_s']:.2f} |"
        )
    extra = s["ray"]["overhead_per_job_s"] - s["local"]["overhead_per_job_s"]
    lines += ["", f"Ray costs {extra:+.2f} s per job more than the local executor here.", ""]
    return lines


if __name__ == "__main__":
    import json

    print(json.dumps(bench_executors()["summary"], indent=1))
