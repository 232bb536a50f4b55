"""The API under figure load: 45 clients asking for GET /v1/policies/{id}/trajectories.png
of a succeeded tiny job (20 episodes, H = 3), each sending its next request as soon as it
has its answer (after the `Retry-After` of a 503), for `SECONDS`; meanwhile one client asks
for GET /healthz and one for GET /v1/jobs/{id}, each every `PROBE_PAUSE` seconds, and
their latencies are what this measures (before the load too, as a reference).

Each server is a real `mofql serve` (its own SQLite file, 2 worker processes, idle once the
tiny job is trained): as it runs (`default`), with a figure queue deeper than the clients
(`deep_queue`: every figure waits, none is refused, so what is measured is the drawing off
the API's threads alone), and with `--baseline DIR` the server of another source tree. The
servers take turns in alternating rounds; latency percentiles pool the rounds.

    .venv/bin/python -m benchmarks.run --only figures report
    .venv/bin/python -m benchmarks.figures --baseline DIR --out FILE  # beside another tree
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx

from benchmarks.service import Service, _percentile, encode_request, succeeded_job

CLIENTS = 45
SECONDS = 20.0
ROUNDS = 2
PROBE_PAUSE = 0.05
IDLE_SECONDS = 3.0
TARGET_P99_MS = 100.0
SERVERS = {
    "default": {},
    "deep_queue": {"MOFQL_FIGURE_QUEUE": str(2 * CLIENTS)},
}
LABELS = {
    "default": "figure process, defaults (1 process, queue 8)",
    "deep_queue": f"figure process, queue {2 * CLIENTS} (none refused)",
}


async def _answer(reader, writer, request: bytes) -> tuple[int, float]:
    """The status of one exchange on a keep-alive connection, and its Retry-After (0 when
    it has none)."""
    writer.write(request)
    head = (await reader.readuntil(b"\r\n\r\n")).lower()
    status = int(head[9:12])
    fields = dict(line.split(b":", 1) for line in head.split(b"\r\n")[1:] if line and b":" in line)
    await reader.readexactly(int(fields[b"content-length"]))
    return status, float(fields.get(b"retry-after", b"0"))


async def _figure_client(port: int, request: bytes, stop_at: float, out: dict) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    while time.perf_counter() < stop_at:
        began = time.perf_counter()
        status, retry_after = await _answer(reader, writer, request)
        if status == 200:
            out["figure_latencies"].append(time.perf_counter() - began)
        elif status == 503:
            out["busy"] += 1
            writer.close()  # the server closes a connection idle for 5 s
            await asyncio.sleep(retry_after)
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
        else:
            out["other"] += 1
    writer.close()


async def _probe(port: int, request: bytes, stop_at: float, latencies: list[float]) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    while time.perf_counter() < stop_at:
        began = time.perf_counter()
        status, _ = await _answer(reader, writer, request)
        assert status == 200, status
        latencies.append(time.perf_counter() - began)
        await asyncio.sleep(PROBE_PAUSE)
    writer.close()


async def _round(port: int, job_id: str, seconds: float, figures: bool) -> dict:
    healthz = encode_request("GET", "/healthz")
    job = encode_request("GET", f"/v1/jobs/{job_id}")
    figure = encode_request("GET", f"/v1/policies/{job_id}/trajectories.png")
    out: dict = {"healthz": [], "job": [], "figure_latencies": [], "busy": 0, "other": 0}
    stop_at = time.perf_counter() + seconds
    load = [_figure_client(port, figure, stop_at, out) for _ in range(CLIENTS if figures else 0)]
    probes = [
        _probe(port, healthz, stop_at, out["healthz"]),
        _probe(port, job, stop_at, out["job"]),
    ]
    began = time.perf_counter()
    await asyncio.gather(*probes, *load)  # the figures asked for before the end are awaited
    out["wall"] = time.perf_counter() - began
    return out


def _latency(values: list[float]) -> dict:
    ordered = sorted(values)
    return {
        "count": len(ordered),
        "p50_ms": 1e3 * _percentile(ordered, 0.50),
        "p99_ms": 1e3 * _percentile(ordered, 0.99),
        "max_ms": 1e3 * ordered[-1],
    }


def bench_figures(
    baseline: Path | None = None, seconds: float = SECONDS, baseline_label: str = "baseline"
) -> dict:
    with tempfile.TemporaryDirectory() as folder, contextlib.ExitStack() as stack:
        services: dict[str, Service] = {}
        if baseline is not None:
            services["baseline"] = Service(Path(folder, "baseline"), source=baseline)
        for label, env in SERVERS.items():
            services[label] = Service(Path(folder, label), env=env)
        jobs = {}
        for label, service in services.items():
            service.directory.mkdir()
            stack.enter_context(service)
            jobs[label] = succeeded_job(service)
            asyncio.run(_round(service.port, jobs[label], 2.0, figures=False))  # warm
            with httpx.Client(base_url=service.url, timeout=120) as client:
                first = client.get(f"/v1/policies/{jobs[label]}/trajectories.png")
                assert first.status_code == 200, first.text  # the figure process started
        runs: dict[str, list[dict]] = {label: [] for label in services}
        idle: dict[str, list[dict]] = {label: [] for label in services}
        for _ in range(ROUNDS):
            for label, service in services.items():
                idle[label].append(
                    asyncio.run(_round(service.port, jobs[label], IDLE_SECONDS, False))
                )
                runs[label].append(asyncio.run(_round(service.port, jobs[label], seconds, True)))
        rows = []
        for label in services:
            loaded, quiet = runs[label], idle[label]
            row = {
                "server": label,
                "figures_answered": sum(len(r["figure_latencies"]) for r in loaded),
                "figures_busy": sum(r["busy"] for r in loaded),
                "figures_other": sum(r["other"] for r in loaded),
                "figure": _latency([x for r in loaded for x in r["figure_latencies"]]),
                "healthz": _latency([x for r in loaded for x in r["healthz"]]),
                "job": _latency([x for r in loaded for x in r["job"]]),
                "idle_healthz": _latency([x for r in quiet for x in r["healthz"]]),
                "idle_job": _latency([x for r in quiet for x in r["job"]]),
                "figures_per_second": sum(len(r["figure_latencies"]) for r in loaded)
                / sum(r["wall"] for r in loaded),
            }
            rows.append(row)
            h, j, f = row["healthz"], row["job"], row["figure"]
            print(
                f"{label:>10s}: healthz p50 {h['p50_ms']:.1f} p99 {h['p99_ms']:.1f} max "
                f"{h['max_ms']:.0f} ms | job p50 {j['p50_ms']:.1f} p99 {j['p99_ms']:.1f} max "
                f"{j['max_ms']:.0f} ms | figures {row['figures_answered']} answered "
                f"({row['figures_per_second']:.2f}/s, p50 {f['p50_ms'] / 1e3:.1f} s), "
                f"{row['figures_busy']} busy (503)",
                flush=True,
            )
    return {
        "measured": f"{datetime.now(UTC):%Y-%m-%d}",
        "cpus": os.cpu_count(),
        "clients": CLIENTS,
        "seconds": seconds,
        "rounds": ROUNDS,
        "probe_pause": PROBE_PAUSE,
        "target_p99_ms": TARGET_P99_MS,
        "rows": rows,
        "labels": {**LABELS, "baseline": baseline_label},
    }


def figures_section(result: dict) -> list[str]:
    lines = [
        "## Figures under load",
        "",
        f"`benchmarks/figures.py`: {result['clients']} clients ask for "
        "`GET /v1/policies/{id}/trajectories.png` of a succeeded tiny job (25 rollouts and "
        "25 panels a figure), each its next as soon as it has its answer (after the "
        "`Retry-After` of a 503), for "
        f"{result['seconds']:g} s; meanwhile one client asks for `GET /healthz` and one for "
        f"`GET /v1/jobs/{{id}}`, each every {1e3 * result['probe_pause']:.0f} ms. A real "
        f"`mofql serve` each, on the same {result['cpus']}-core machine as the clients; "
        f"{result['rounds']} alternating rounds, percentiles pooled; idle: the same probes "
        f"without the figure clients. Measured {result['measured']}. Target: p99 under "
        f"{result['target_p99_ms']:g} ms for both probes under the load.",
        "",
        "| server | healthz p50 / p99 / max (ms) | job p50 / p99 / max (ms) | idle healthz / job "
        "p99 (ms) | figures answered (per s) | figure p50 (s) | 503 busy |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        h, j, f = r["healthz"], r["job"], r["figure"]
        lines.append(
            f"| {result['labels'][r['server']]} | {h['p50_ms']:.1f} / {h['p99_ms']:.1f} / "
            f"{h['max_ms']:.0f} | {j['p50_ms']:.1f} / {j['p99_ms']:.1f} / {j['max_ms']:.0f} | "
            f"{r['idle_healthz']['p99_ms']:.1f} / {r['idle_job']['p99_ms']:.1f} | "
            f"{r['figures_answered']} ({r['figures_per_second']:.2f}) | "
            f"{f['p50_ms'] / 1e3:.1f} | {r['figures_busy']} |"
        )
    target = result["target_p99_ms"]
    lines += ["", f"Target, p99 under {target:g} ms under the load:", ""]
    for r in result["rows"]:
        worst = max(r["healthz"]["p99_ms"], r["job"]["p99_ms"])
        lines.append(
            f"- {result['labels'][r['server']]}: healthz {r['healthz']['p99_ms']:.1f} ms, job "
            f"{r['job']['p99_ms']:.1f} ms ({r['job']['count']} job probes answered), "
            f"{'met' if worst < target else '**missed**'}."
        )
    lines += [
        "",
        "Why processes (measured once while choosing, in 8 s rounds; not re-measured by this "
        "harness): one render thread in the API process instead, behind the same queue, gave "
        "healthz p99 179 ms and job p99 237 ms where the figure process gave 9.5 and 23.3 ms "
        "in the same run: the drawing's Python (the rollouts' bookkeeping, matplotlib's "
        "artists) holds the GIL that the event loop needs. The figure processes run at nice "
        "10 (`MOFQL_FIGURE_NICENESS`); at 0, in a 5 s run, job p99 was 59 ms against 17 ms "
        "at 10, since on 2 cores the API process competes with the drawing for a core. The "
        "price: a figure gets only the CPU that the API, the workers and anything else on "
        "the machine leave it, so a machine busy training draws figures slowly (and answers "
        "503 sooner).",
        "",
    ]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="also measure the server of this tree")
    parser.add_argument("--out", type=Path, help="write the results here (JSON)")
    parser.add_argument("--baseline-label", default="baseline", help="its row's name")
    parser.add_argument("--seconds", type=float, default=SECONDS, help="of figure load a round")
    args = parser.parse_args()
    baseline = args.baseline.resolve() if args.baseline else None
    result = bench_figures(baseline, args.seconds, args.baseline_label)
    if args.out:
        args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
