"""The API while 20 clients query the largest policy the service admits: 20 concurrent
`POST /v1/policies/{id}/act` on a cold policy (the first read of it from the database),
then 20 clients acting on it warm for `WARM_SECONDS`; meanwhile one client asks for
GET /healthz and one for GET /v1/jobs, each every `PROBE_PAUSE` seconds, and their
latencies are what this measures (idle first, as a reference), with the growth of the API
process's peak memory (VmHWM).

The policy: the tiny job's settings with the largest `n_rays` whose Q-tables fit the API's
policy cache (`MOFQL_POLICY_CACHE_BYTES`, 1 GiB: the submission limit), 2 episodes. A real
`mofql serve` (its own SQLite file, 1 worker process, idle once the job is trained), as
it runs by default.

    .venv/bin/python -m benchmarks.run --only big_policy report
"""

from __future__ import annotations

import asyncio
import json
import os
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx

from benchmarks.figures import _answer, _latency, _probe
from benchmarks.service import ACT_BODY, Service, encode_request, trained_job
from mofql.config import TrainConfig
from mofql.cost import estimate, format_bytes
from server.settings import Settings

CLIENTS = 20
WARM_SECONDS = 10.0
IDLE_SECONDS = 3.0
PROBE_PAUSE = 0.05
TARGET_P99_MS = 100.0
BASE = {"episodes": 2, "max_steps": 20, "eval_starts": 1, "probe_every": 0}


def largest_admissible() -> tuple[dict, int]:
    """The config with the largest n_rays whose tables fit the API's policy cache (within
    the ray limit), and its table bytes."""
    settings = Settings()
    best = None
    for rays in range(3, settings.max_rays + 1):
        config = {**BASE, "n_rays": rays}
        cost = estimate(TrainConfig.from_dict(config))
        if cost.table_bytes > settings.policy_cache_bytes:
            break
        if cost.memory_bytes > settings.max_job_memory_bytes:
            break
        best = (config, cost.table_bytes)
    assert best is not None
    return best


def _peak_rss(pid: int) -> int:
    """The process's peak resident memory (VmHWM) in bytes."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    raise AssertionError("no VmHWM")


async def _actor(port: int, request: bytes, stop_at: float | None, out: list[float]) -> None:
    """Acts once (stop_at None) or until stop_at, on one keep-alive connection."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    while True:
        began = time.perf_counter()
        status, _ = await _answer(reader, writer, request)
        assert status == 200, status
        out.append(time.perf_counter() - began)
        if stop_at is None or time.perf_counter() >= stop_at:
            break
    writer.close()


async def _phase(port: int, job_id: str, acting: str) -> dict:
    """Probes while `acting` is "idle" (for IDLE_SECONDS), "cold" (20 first acts at once,
    until the last is answered) or "warm" (20 clients acting for WARM_SECONDS)."""
    act = encode_request("POST", f"/v1/policies/{job_id}/act", ACT_BODY)
    out: dict = {"healthz": [], "jobs": [], "acts": []}
    done = asyncio.Event()
    if acting == "idle":
        load = [asyncio.sleep(IDLE_SECONDS)]
    elif acting == "cold":
        load = [_actor(port, act, None, out["acts"]) for _ in range(CLIENTS)]
    else:
        stop_at = time.perf_counter() + WARM_SECONDS
        load = [_actor(port, act, stop_at, out["acts"]) for _ in range(CLIENTS)]

    async def loaded() -> None:
        await asyncio.gather(*load)
        done.set()

    async def probe(request: bytes, latencies: list[float]) -> None:
        while not done.is_set():
            await _probe(port, request, time.perf_counter() + 0.5, latencies)

    began = time.perf_counter()
    await asyncio.gather(
        loaded(),
        probe(encode_request("GET", "/healthz"), out["healthz"]),
        probe(encode_request("GET", "/v1/jobs"), out["jobs"]),
    )
    out["wall"] = time.perf_counter() - began
    return out


def bench_big_policy() -> dict:
    config, tables = largest_admissible()
    with tempfile.TemporaryDirectory() as folder, Service(Path(folder), workers=1) as service:
        with httpx.Client(base_url=service.url, timeout=1800) as client:
            began = time.perf_counter()
            job = trained_job(client, config, "largest admissible", timeout=1800)
            trained = time.perf_counter() - began
        assert service.process is not None
        pid = service.process.pid
        rows = {}
        before = _peak_rss(pid)
        for acting in ("idle", "cold", "warm"):
            result = asyncio.run(_phase(service.port, job["id"], acting))
            peak = _peak_rss(pid)
            rows[acting] = {
                "healthz": _latency(result["healthz"]),
                "jobs": _latency(result["jobs"]),
                "acts": _latency(result["acts"]) if result["acts"] else None,
                "acts_per_second": len(result["acts"]) / result["wall"],
                "wall": result["wall"],
                "peak_growth_bytes": peak - before,
            }
            h, j = rows[acting]["healthz"], rows[acting]["jobs"]
            print(
                f"{acting:>5s}: healthz p50 {h['p50_ms']:.1f} p99 {h['p99_ms']:.1f} max "
                f"{h['max_ms']:.0f} ms | jobs p50 {j['p50_ms']:.1f} p99 {j['p99_ms']:.1f} "
                f"max {j['max_ms']:.0f} ms | {len(result['acts'])} acts in "
                f"{result['wall']:.1f} s | API peak +{(peak - before) / 2**20:.0f} MiB",
                flush=True,
            )
    return {
        "measured": f"{datetime.now(UTC):%Y-%m-%d}",
        "cpus": os.cpu_count(),
        "config": config,
        "table_bytes": tables,
        "cache_bytes": Settings().policy_cache_bytes,
        "train_seconds": trained,
        "clients": CLIENTS,
        "warm_seconds": WARM_SECONDS,
        "probe_pause": PROBE_PAUSE,
        "target_p99_ms": TARGET_P99_MS,
        "rows": rows,
    }


def big_policy_section(result: dict) -> list[str]:
    rows = result["rows"]
    lines = [
        "## The largest admissible policy under concurrent queries",
        "",
        f"`benchmarks/big_policy.py`: the policy of `{json.dumps(result['config'])}`, the "
        f"largest H whose Q-tables ({format_bytes(result['table_bytes'])}) fit the API's "
        f"policy cache ({format_bytes(result['cache_bytes'])}, `MOFQL_POLICY_CACHE_BYTES`: "
        f"the submission limit). {result['clients']} concurrent first "
        "`POST /v1/policies/{id}/act` (cold: the policy read once, single flight), then "
        f"{result['clients']} clients acting on it for {result['warm_seconds']:g} s (warm); "
        f"meanwhile one client asks for `GET /healthz` and one for `GET /v1/jobs`, each every "
        f"{1e3 * result['probe_pause']:.0f} ms. A real `mofql serve` (1 worker, idle), on "
        f"the same {result['cpus']}-core machine as the clients. Measured "
        f"{result['measured']}. Target: the reads' p99 within {result['target_p99_ms']:g} ms, "
        "the API's peak memory within the cache and one policy.",
        "",
        "| phase | healthz p50 / p99 / max (ms) | jobs list p50 / p99 / max (ms) | acts "
        "p50 / max (ms) | acts per s | API peak memory growth |",
        "|---|---|---|---|---|---|",
    ]
    for phase, r in rows.items():
        h, j, a = r["healthz"], r["jobs"], r["acts"]
        acts = "-" if a is None else f"{a['p50_ms']:.0f} / {a['max_ms']:.0f}"
        lines.append(
            f"| {phase} | {h['p50_ms']:.1f} / {h['p99_ms']:.1f} / {h['max_ms']:.0f} | "
            f"{j['p50_ms']:.1f} / {j['p99_ms']:.1f} / {j['max_ms']:.0f} | {acts} | "
            f"{r['acts_per_second']:.0f} | {format_bytes(r['peak_growth_bytes'])} |"
        )
    loaded = [r for phase, r in rows.items() if phase != "idle"]
    worst = max(max(r["healthz"]["p99_ms"], r["jobs"]["p99_ms"]) for r in loaded)
    grown = max(r["peak_growth_bytes"] for r in loaded)
    bound = result["cache_bytes"] + result["table_bytes"]
    reads = "met" if worst <= result["target_p99_ms"] else "missed"
    memory = "met" if grown <= bound else "missed"
    lines += [
        "",
        f"Memory: the API's peak grew by {format_bytes(grown)}, within the cache and one "
        f"policy ({format_bytes(bound)}): {memory}. The reads' p99 under the load: "
        f"{worst:.0f} ms at worst, against {result['target_p99_ms']:g} ms: {reads}. What "
        "holds them there (one API process, whose event loop answers the acts and whose "
        "interpreter the threads of the other routes share): the queries yield to the other "
        "requests (`server/scheduling.py`: at most 4 at once, none begun while another "
        "request is handled, for at most 50 ms; before it, with 20 clients acting warm, a "
        "job list waited 255 ms at the median and 607 ms at worst); the policy's caches are "
        "rebuilt without the interpreter's lock (a 295 ms stop before); and what the service "
        "made at start is frozen out of the garbage collector's sight (each full collection "
        "was a 112 ms stop).",
        "",
    ]
    return lines


if __name__ == "__main__":
    print(json.dumps(bench_big_policy(), indent=1))
