"""Batch queries for controllers: `POST /v1/policies/{id}/act-batch` against a real
`mofql serve`, end to end (the client's JSON, HTTP on loopback, the service's parsing and
validation, the compiled steering, the answer), for several batch sizes, one connection,
requests one after another; beside it the core's `Policy.act_batch` alone and one `act`
request per state. The policy is an H = 10 job of the project's defaults.

    .venv/bin/python -m benchmarks.run --only act_batch report
"""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx
import numpy as np

from benchmarks.service import Service, trained_job
from mofql.policy import Policy

BATCHES = (100, 1000, 5000)  # 5000: the server's default most (MOFQL_MAX_BATCH_STATES)
REPEATS = 7
SINGLE_REQUESTS = 300
TARGET = 20_000  # states per second on one core
CONFIG = {"episodes": 200, "seed": 3, "probe_every": 0}  # the defaults otherwise: H = 10


def _states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 10.0, (n, 4))
    headings = rng.uniform(-math.pi, math.pi, (n, 2))
    return np.column_stack([xy[:, :2], headings[:, 0], xy[:, 2:], headings[:, 1]])


def bench_act_batch() -> dict:
    with tempfile.TemporaryDirectory() as folder:
        service = Service(Path(folder), workers=1)
        with service, httpx.Client(base_url=service.url, timeout=120) as client:
            job = trained_job(client, CONFIG, "bench-batch", timeout=600)
            url = f"/v1/policies/{job['id']}"
            policy = Policy.from_bytes(client.get(f"{url}/download").content)
            rows = []
            for size in BATCHES:
                body = {"states": _states(size, size).tolist(), "theta": 0.7, "phi": 0.9}
                client.post(f"{url}/act-batch", json=body).raise_for_status()  # warm
                walls, cpus = [], []
                for _ in range(REPEATS):
                    cpu = service.cpu_seconds()
                    began = time.perf_counter()
                    done = client.post(f"{url}/act-batch", json=body)
                    walls.append(time.perf_counter() - began)
                    cpus.append(service.cpu_seconds() - cpu)
                    done.raise_for_status()
                    assert len(done.json()["steering"]) == size
                states = _states(size, size)
                policy.act_batch(policy.observe_batch(states), 0.7, 0.9)  # compiled
                core = []
                for _ in range(REPEATS):
                    began = time.perf_counter()
                    policy.act_batch(policy.observe_batch(states), 0.7, 0.9)
                    core.append(time.perf_counter() - began)
                row = {
                    "states": size,
                    "seconds": statistics.median(walls),
                    "states_per_second": size / statistics.median(walls),
                    "api_cpu_seconds": statistics.median(cpus),
                    "core_states_per_second": size / statistics.median(core),
                }
                rows.append(row)
                print(
                    f"act-batch of {size:6d}: {row['states_per_second']:9.0f} states/s end to "
                    f"end, API process {row['api_cpu_seconds'] * 1e3:.1f} ms CPU; core alone "
                    f"{row['core_states_per_second']:.0f} states/s",
                    flush=True,
                )
            single_state = {
                "evader": {"x": 1.0, "y": 5.0, "heading": 0.0},
                "pursuer": {"x": 3.0, "y": 1.0},
            }
            single_body = {"state": single_state, "theta": 0.7, "phi": 0.9}
            began = time.perf_counter()
            for _ in range(SINGLE_REQUESTS):
                client.post(f"{url}/act", json=single_body).raise_for_status()
            single = SINGLE_REQUESTS / (time.perf_counter() - began)
            print(f"one act request per state: {single:.0f} states/s", flush=True)
    return {
        "measured": f"{datetime.now(UTC):%Y-%m-%d}",
        "config": CONFIG,
        "repeats": REPEATS,
        "target": TARGET,
        "rows": rows,
        "single_states_per_second": single,
    }


def act_batch_section(result: dict) -> list[str]:
    lines = [
        "## Batch queries: act-batch",
        "",
        "`benchmarks/act_batch.py`: `POST /v1/policies/{id}/act-batch` with random game "
        "states at one preference, against a real `mofql serve` of a default H = 10 job "
        f"({result['config']}), one keep-alive connection, each batch size "
        f"{result['repeats']} times, medians; measured {result['measured']} with the client "
        "on the same 2-core machine. End to end counts the client's JSON, HTTP, the "
        "service's validation, the compiled steering and the answer; API CPU is the service "
        "process's CPU time for one request (its states per CPU-second: the one-core "
        "figure); core alone is `Policy.act_batch(Policy.observe_batch(states))` in this "
        f"process. Target: {result['target']:,} states per second on one core.",
        "",
        "| states a request | end to end (states/s) | request (ms) | API CPU (ms) | API: states "
        "per CPU-second | core alone (states/s) |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["rows"]:
        cpu = r["api_cpu_seconds"]  # counted in clock ticks of 10 ms
        per_cpu = f"{r['states'] / cpu:,.0f}" if cpu > 0 else "(under one tick)"
        lines.append(
            f"| {r['states']:,} | {r['states_per_second']:,.0f} | {r['seconds'] * 1e3:.1f} | "
            f"{cpu * 1e3:.0f} | {per_cpu} | {r['core_states_per_second']:,.0f} |"
        )
    best = max(r["states_per_second"] for r in result["rows"])
    lines += [
        "",
        f"Beside it, one `POST /v1/policies/{{id}}/act` per state on the same connection: "
        f"{result['single_states_per_second']:,.0f} states per second. Best end to end: "
        f"{best:,.0f} states per second, "
        + ("meeting" if best >= result["target"] else "missing")
        + f" the {result['target']:,} target.",
        "",
    ]
    return lines
