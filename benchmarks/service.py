"""Load benchmark of the service: real `mofql serve` processes (each with its own SQLite
file and 2 real worker processes) on free loopback ports, loaded from this process.

1. act latency: `POST /v1/policies/{id}/act` of a succeeded tiny job, and `GET /healthz`
   (the trivial anchor) side by side, at each concurrency C: C keep-alive HTTP/1.1
   connections, each sending its next request as soon as the previous answer is read.
   The servers (as `mofql serve` runs, and with `--no-access-log`) and the two endpoints
   take turns in alternating rounds, so every number saw the same machine; per endpoint:
   p50 / p99 latency, throughput, and the CPU the API process spent per request;
2. 100 concurrent job submissions (`POST /v1/jobs`, tiny configs) on a fresh database:
   every one 201, and afterwards `GET /v1/jobs` lists exactly those 100 ids.

The load generator is a minimal asyncio HTTP/1.1 client (requests pre-encoded, answers
read by their Content-Length): it costs the client several times less CPU per request
than httpx, so on this 2-core machine the server, not the client, is what saturates
(`client_comparison` in the results measures both clients against /healthz).

    .venv/bin/python -m benchmarks.run --only service report   # the harness section
    .venv/bin/python -m benchmarks.service --baseline DIR --out FILE  # beside another tree
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import httpx

from server.testing import ServeProcess

CONCURRENCY = (1, 8, 32)
ROUNDS = 3  # alternating rounds per endpoint and concurrency
ROUND_SECONDS = 1.5
WARMUP_SECONDS = 0.3
SUBMISSIONS = 100
TINY = {"episodes": 20, "n_rays": 3, "eval_starts": 2, "max_steps": 150}
ACT_BODY = {
    "state": {"evader": {"x": 1.0, "y": 5.0, "heading": 0.0}, "pursuer": {"x": 3.0, "y": 1.0}},
    "theta": 0.785,
    "phi": 0.785,
}
TARGET_ACT_P50_MS = 2.0
TARGET_THROUGHPUT_RATIO = 0.5


# the service as the tests start it: `server.testing.ServeProcess` (a context manager)
Service = ServeProcess


def _percentile(sorted_values: list[float], q: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]


# --- the load generator ----------------------------------------------------------------


def encode_request(method: str, path: str, body: dict | None = None) -> bytes:
    head = f"{method} {path} HTTP/1.1\r\nhost: 127.0.0.1\r\nuser-agent: mofql-bench\r\n"
    if body is None:
        return (head + "\r\n").encode()
    payload = json.dumps(body).encode()
    head += f"content-type: application/json\r\ncontent-length: {len(payload)}\r\n\r\n"
    return head.encode() + payload


async def _exchange(reader, writer, request: bytes) -> tuple[int, bytes]:
    writer.write(request)
    head = await reader.readuntil(b"\r\n\r\n")
    status = int(head[9:12])
    start = head.lower().index(b"content-length:") + 15
    length = int(head[start : head.index(b"\r\n", start)])
    return status, await reader.readexactly(length)


async def _load(
    port: int, request: bytes, concurrency: int, seconds: float, server_cpu=lambda: 0.0
) -> dict:
    """`concurrency` keep-alive connections, each in a closed loop, for `seconds` after a
    warm-up; every answer is timed from the write of its request to its last byte, and
    `server_cpu()` is read at the start and end of the timed part."""
    connections = [await asyncio.open_connection("127.0.0.1", port) for _ in range(concurrency)]
    latencies: list[float] = []
    failures = 0
    measuring = False
    stop_at = float("inf")

    async def client(reader, writer) -> None:
        nonlocal failures
        while time.perf_counter() < stop_at:
            began = time.perf_counter()
            status, _ = await _exchange(reader, writer, request)
            if measuring:
                latencies.append(time.perf_counter() - began)
                failures += status != 200

    stop_at = time.perf_counter() + WARMUP_SECONDS + seconds
    tasks = [asyncio.create_task(client(r, w)) for r, w in connections]
    await asyncio.sleep(WARMUP_SECONDS)
    measuring = True
    began, cpu, server = time.perf_counter(), time.process_time(), server_cpu()
    await asyncio.gather(*tasks)
    wall, cpu, server = (
        time.perf_counter() - began,
        time.process_time() - cpu,
        server_cpu() - server,
    )
    for _, writer in connections:
        writer.close()
    return {
        "latencies": latencies,
        "failures": failures,
        "wall": wall,
        "client_cpu": cpu,
        "server_cpu": server,
    }


async def _httpx_load(url: str, path: str, concurrency: int, seconds: float) -> float:
    """Requests per second that httpx.AsyncClient reaches on `path` (for the comparison)."""
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(base_url=url, limits=limits) as client:
        count = 0
        stop_at = time.perf_counter() + seconds

        async def one() -> None:
            nonlocal count
            while time.perf_counter() < stop_at:
                (await client.get(path)).raise_for_status()
                count += 1

        began = time.perf_counter()
        await asyncio.gather(*(one() for _ in range(concurrency)))
        return count / (time.perf_counter() - began)


def _summary(runs: list[dict]) -> dict:
    latencies = sorted(x for r in runs for x in r["latencies"])
    requests = len(latencies)
    return {
        "requests": requests,
        "failures": sum(r["failures"] for r in runs),
        "rps": statistics.median(len(r["latencies"]) / r["wall"] for r in runs),
        "p50_ms": 1e3 * _percentile(latencies, 0.50),
        "p99_ms": 1e3 * _percentile(latencies, 0.99),
        "server_cpu_us": 1e6 * sum(r["server_cpu"] for r in runs) / requests,
        "client_cpu_us": 1e6 * sum(r["client_cpu"] for r in runs) / requests,
    }


def _wait_for(client: httpx.Client, job_id: str, timeout: float = 180.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return job
        time.sleep(0.1)
    raise RuntimeError(f"job {job_id} not finished after {timeout} s")


def trained_job(client: httpx.Client, config: dict, name: str, timeout: float = 180.0) -> dict:
    """A job of `config` submitted and trained by the service's workers, once succeeded."""
    answer = client.post("/v1/jobs", json={"config": config, "name": name})
    answer.raise_for_status()
    job = _wait_for(client, answer.json()["id"], timeout)
    assert job["status"] == "succeeded", job
    return job


def succeeded_job(service: Service) -> str:
    """The id of a tiny job trained by the service's workers, its act route checked."""
    with httpx.Client(base_url=service.url, timeout=30) as client:
        job = trained_job(client, TINY, "bench-act")
        check = client.post(f"/v1/policies/{job['id']}/act", json=ACT_BODY)
        check.raise_for_status()
        assert isinstance(check.json()["steering"], float), check.text
    return job["id"]


def bench_act(services: dict[str, Service]) -> dict:
    """Act and healthz of each service at each concurrency, in alternating rounds (service
    by service, endpoint by endpoint), so that every number saw the same machine."""
    requests = {}
    for label, service in services.items():
        job_id = succeeded_job(service)
        requests[label] = {
            "trivial": encode_request("GET", "/healthz"),
            "act": encode_request("POST", f"/v1/policies/{job_id}/act", ACT_BODY),
        }
    rows = []
    for concurrency in CONCURRENCY:
        runs: dict[tuple[str, str], list[dict]] = {}
        for _ in range(ROUNDS):
            for label, service in services.items():
                for name, request in requests[label].items():
                    load = _load(
                        service.port, request, concurrency, ROUND_SECONDS, service.cpu_seconds
                    )
                    runs.setdefault((label, name), []).append(asyncio.run(load))
        for label in services:
            row: dict = {"server": label, "concurrency": concurrency}
            for name in ("trivial", "act"):
                row[name] = _summary(runs[label, name])
            row["throughput_ratio"] = row["act"]["rps"] / row["trivial"]["rps"]
            rows.append(row)
            t, a = row["trivial"], row["act"]
            print(
                f"{label:>8s} C={concurrency:2d}  healthz {t['rps']:6.0f} req/s p50 "
                f"{t['p50_ms']:.2f} ms p99 {t['p99_ms']:.2f} ms | act {a['rps']:6.0f} req/s "
                f"p50 {a['p50_ms']:.2f} ms p99 {a['p99_ms']:.2f} ms | ratio "
                f"{row['throughput_ratio']:.2f} | server CPU {t['server_cpu_us']:.0f} / "
                f"{a['server_cpu_us']:.0f} us per request",
                flush=True,
            )
    return {"rows": rows}


def bench_client_comparison(service: Service, concurrency: int = 8) -> dict:
    ours = asyncio.run(_load(service.port, encode_request("GET", "/healthz"), concurrency, 2.0))
    row = {
        "concurrency": concurrency,
        "raw_rps": len(ours["latencies"]) / ours["wall"],
        "raw_client_cpu_us": 1e6 * ours["client_cpu"] / len(ours["latencies"]),
        "httpx_rps": asyncio.run(_httpx_load(service.url, "/healthz", concurrency, 2.0)),
    }
    print(
        f"load generator at C={concurrency} on /healthz: raw asyncio {row['raw_rps']:.0f} "
        f"req/s ({row['raw_client_cpu_us']:.0f} us client CPU each), httpx.AsyncClient "
        f"{row['httpx_rps']:.0f} req/s",
        flush=True,
    )
    return row


async def _submit_all(url: str, n: int) -> tuple[list[tuple[int, str, float]], float]:
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    async with httpx.AsyncClient(base_url=url, limits=limits, timeout=120) as client:
        await client.get("/healthz")  # one connection warm; the rest open in the burst

        async def one(i: int) -> tuple[int, str, float]:
            body = {"config": {**TINY, "seed": i}, "name": f"bench-{i}"}
            began = time.perf_counter()
            answer = await client.post("/v1/jobs", json=body)
            took = time.perf_counter() - began
            return answer.status_code, answer.json().get("id", ""), took

        began = time.perf_counter()
        answers = await asyncio.gather(*(one(i) for i in range(n)))
        return list(answers), time.perf_counter() - began


def bench_submissions(service: Service, n: int = SUBMISSIONS) -> dict:
    answers, wall = asyncio.run(_submit_all(service.url, n))
    submitted = {job_id for status, job_id, _ in answers if status == 201}
    listed: list[str] = []
    with httpx.Client(base_url=service.url, timeout=30) as client:
        cursor = None
        while True:
            params = {"limit": 200, **({"cursor": cursor} if cursor else {})}
            page = client.get("/v1/jobs", params=params).json()
            listed += [item["id"] for item in page["items"]]
            cursor = page["next_cursor"]
            if cursor is None:
                break
    latencies = sorted(took for _, _, took in answers)
    row = {
        "submitted": n,
        "accepted": sum(status == 201 for status, _, _ in answers),
        "statuses": sorted({status for status, _, _ in answers}),
        "distinct_ids": len(submitted),
        "listed": len(listed),
        "listed_equals_submitted": len(listed) == len(set(listed)) and set(listed) == submitted,
        "wall_s": wall,
        "p50_ms": 1e3 * _percentile(latencies, 0.50),
        "p99_ms": 1e3 * _percentile(latencies, 0.99),
    }
    print(
        f"{n} concurrent submissions: {row['accepted']} accepted (201), "
        f"{row['distinct_ids']} distinct ids, GET /v1/jobs lists {row['listed']} "
        f"(exactly those: {row['listed_equals_submitted']}); wall {wall:.2f} s, "
        f"p50 {row['p50_ms']:.0f} ms, p99 {row['p99_ms']:.0f} ms",
        flush=True,
    )
    return row


def bench_service(baseline: Path | None = None) -> dict:
    """The section of the harness: act against the server as `mofql serve` runs it and with
    `--no-access-log`, side by side; with `baseline`, also against the server of that
    source tree (default settings)."""
    with tempfile.TemporaryDirectory() as folder, contextlib.ExitStack() as stack:
        services = {}
        if baseline is not None:
            services["baseline"] = Service(Path(folder, "baseline"), source=baseline)
        services["default"] = Service(Path(folder, "default"))
        services["no_access_log"] = Service(Path(folder, "quiet"), args=("--no-access-log",))
        for service in services.values():
            service.directory.mkdir()
            stack.enter_context(service)
        act = bench_act(services)
        comparison = bench_client_comparison(services["default"])
        stack.close()
        jobs = Path(folder, "jobs")
        jobs.mkdir()
        with Service(jobs) as service:  # a fresh database
            submissions = bench_submissions(service)
    return {
        "cpus": os.cpu_count(),
        "workers": 2,
        "round_seconds": ROUND_SECONDS,
        "rounds": ROUNDS,
        "act": act,
        "client_comparison": comparison,
        "submissions": submissions,
        "targets": {"act_p50_ms": TARGET_ACT_P50_MS, "throughput_ratio": TARGET_THROUGHPUT_RATIO},
    }


SERVER_LABELS = {
    "default": "`mofql serve`",
    "no_access_log": "`--no-access-log`",
    "baseline": "baseline",
}


def service_section(service: dict) -> list[str]:
    rows = service["act"]["rows"]
    client = service["client_comparison"]
    jobs = service["submissions"]
    targets = service["targets"]
    default = [r for r in rows if r["server"] == "default"]
    out = [
        "## Service",
        "",
        "`benchmarks/service.py` starts `mofql serve` on a free loopback port, with its own "
        f"SQLite file and {service['workers']} worker processes, and loads it from the "
        f"benchmark process **on the same {service['cpus']}-core machine**: the client's CPU "
        "competes with the server's (the API is one process with one event loop; the idle "
        "workers only poll). C keep-alive HTTP/1.1 connections each send their next request "
        "as soon as the answer is read; every (server, endpoint, C) runs "
        f"{service['rounds']} rounds of {service['round_seconds']:g} s after a warm-up, the "
        "rounds alternating between servers and endpoints so that both endpoints of a row "
        "saw the same machine. `act` posts a game state and theta = phi = 0.785 to the policy "
        "of a succeeded tiny job (20 episodes, H = 3); `healthz` is `GET /healthz`, the "
        "trivial route of the same server (async: no thread hop, no database), the anchor. "
        "Throughput is the median of the rounds; latency "
        "percentiles pool them; server CPU is the API process's user + system time over the "
        "timed part, per request. `--no-access-log` is the same server without uvicorn's "
        "per-request log line.",
        "",
        f"The client is a minimal asyncio HTTP/1.1 client: {client['raw_client_cpu_us']:.0f} "
        f"us of client CPU per request; at C = {client['concurrency']} it drove /healthz at "
        f"{client['raw_rps']:.0f} req/s where `httpx.AsyncClient` reached "
        f"{client['httpx_rps']:.0f} req/s, so with httpx the client, not the server, would "
        "have been measured.",
        "",
        "| server | C | healthz req/s | p50 (ms) | p99 (ms) | act req/s | p50 (ms) | "
        "p99 (ms) | act / healthz throughput | server CPU per request, healthz / act (us) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        t, a = r["trivial"], r["act"]
        out.append(
            f"| {SERVER_LABELS.get(r['server'], r['server'])} | {r['concurrency']} | "
            f"{t['rps']:.0f} | {t['p50_ms']:.2f} | {t['p99_ms']:.2f} | {a['rps']:.0f} | "
            f"{a['p50_ms']:.2f} | {a['p99_ms']:.2f} | {r['throughput_ratio']:.2f} | "
            f"{t['server_cpu_us']:.0f} / {a['server_cpu_us']:.0f} |"
        )
    failures = sum(r[name]["failures"] for r in rows for name in ("trivial", "act"))
    out += ["", f"Answers other than 200: {failures}.", ""]
    if default:
        single = min(default, key=lambda r: r["concurrency"])
        loaded = max(default, key=lambda r: r["concurrency"])
        p50 = single["act"]["p50_ms"]
        worst = min(default, key=lambda r: r["throughput_ratio"])
        ratio_met = worst["throughput_ratio"] >= targets["throughput_ratio"]
        out += [
            "Targets (the `mofql serve` rows):",
            "",
            f"- act p50 at most {targets['act_p50_ms']:g} ms: {p50:.2f} ms at "
            f"C = {single['concurrency']}, "
            f"{'met' if p50 <= targets['act_p50_ms'] else '**missed**'}. With more "
            "connections than the one event loop serves at once the p50 is mostly queueing "
            f"(about C / throughput: at C = {loaded['concurrency']}, "
            f"{loaded['concurrency']} / {loaded['act']['rps']:.0f} req/s = "
            f"{1e3 * loaded['concurrency'] / loaded['act']['rps']:.1f} ms, measured "
            f"{loaded['act']['p50_ms']:.1f} ms).",
            f"- act throughput at least {100 * targets['throughput_ratio']:.0f}% of "
            "healthz's: "
            + ", ".join(
                f"{100 * r['throughput_ratio']:.0f}% at C = {r['concurrency']}" for r in default
            )
            + f", {'met' if ratio_met else '**missed**'}.",
            "",
            "Where act's extra time goes (measured once while tuning, by calling the app "
            "in-process and by loading a bare uvicorn app; not re-measured by this harness): "
            "uvicorn with h11 alone costs about 110-150 us of CPU per request here, FastAPI's "
            "middleware and routing to an async route about 60 us more, so /healthz is close "
            "to the floor of the stack. act adds a request body (read, JSON, pydantic "
            "validation), the bearer-token check (ASGI middleware, answered from memory), "
            "and the policy query itself (game state, observation, fired rules and each one's "
            "action: about 30 us in a tight loop, two to three times that interleaved with "
            "the server's other work), which together cost about as much again as the whole "
            "of /healthz.",
            "",
        ]
    out += [
        f"{jobs['submitted']} concurrent job submissions (`POST /v1/jobs`, tiny configs with "
        f"distinct seeds, `httpx.AsyncClient` with {jobs['submitted']} connections) to a "
        "fresh server, whose 2 workers claim and train the jobs meanwhile: "
        f"{jobs['accepted']} answered 201 (statuses {jobs['statuses']}), "
        f"{jobs['distinct_ids']} distinct ids; afterwards `GET /v1/jobs` lists "
        f"{jobs['listed']} jobs, exactly the submitted ones: "
        f"{'yes' if jobs['listed_equals_submitted'] else '**NO**'}. Wall time of the burst "
        f"{jobs['wall_s']:.2f} s; per request p50 {jobs['p50_ms']:.0f} ms, p99 "
        f"{jobs['p99_ms']:.0f} ms (each submission is one SQLite write transaction; they "
        "queue for the write lock and the API's thread pool).",
        "",
    ]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--baseline", type=Path, help="also measure act against the server of this source tree"
    )
    parser.add_argument("--out", type=Path, help="write the results here (JSON)")
    args = parser.parse_args()
    result = bench_service(args.baseline.resolve() if args.baseline else None)
    if args.out:
        args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
