"""The performance harness: prints each table and writes docs/performance.md.

    make bench                      # kernels, training throughput, cold start, report
    .venv/bin/python -m benchmarks.run --only report   # the report from saved results

Sections (each saves its results under benchmarks/results/ so the report can be rebuilt):
1. kernels: `mofql.pareto.hypervolume` / `non_dominated` against moocore's public
   functions, side by side in one process, medians of repeated calls;
2. training: microseconds per step, seconds per episode, steps per episode, peak memory
   and policy file size at H in {5, 10, 20, 30, 50} (the paper preset otherwise), each H
   in a fresh process;
   defaults: the project's defaults beside the paper preset at H = 10;
3. cold start: time from a new process to its first training step, with an empty and
   with a warm numba cache;
4. profile: the parts of one rule update at H = 5 and H = 50;
5. the paper's 125-cell protocol: `benchmarks/protocol.py` runs it; the report puts each
   measured cell beside the paper's table, and estimates cells not yet run;
6. service: a real `mofql serve` under load (`benchmarks/service.py`): act latency and
   throughput beside /healthz at several concurrencies, and 100 concurrent job submissions;
7. figures: /healthz and GET /v1/jobs/{id} while 45 clients ask for figures
   (`benchmarks/figures.py`);
8. cost: `mofql.cost.estimate` beside measured runs of the same configs
   (`benchmarks/cost.py`);
9. act_batch: `POST /v1/policies/{id}/act-batch` end to end (`benchmarks/act_batch.py`);
10. dashboard: the policy explorer's slider-to-path latency in chromium
   (`benchmarks/dashboard.py`; needs Debian's chromium).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from benchmarks.timing import median_seconds
from mofql.paper import (
    GAMMA_VALUES,
    H_VALUES,
    PAPER_SECONDS,
    PAPER_TOTAL_SECONDS,
    TAU_VALUES,
)

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"
REPORT = ROOT / "docs" / "performance.md"
KERNEL_SIZES = (25, 50, 500, 2500, 10000)
TRAIN_EPISODES = {5: 200, 10: 150, 20: 80, 30: 50, 50: 30}
TRAIN_THREADS = 2  # the cores of the machine the targets are for
TRAIN_REPEATS = 3
DEFAULTS_EPISODES = {"default": 400, "paper": 150}  # each about 10-30 s at H = 10


# --- inputs -------------------------------------------------------------------------


def uniform_cube(n: int, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(0.0, 1.0, size=(n, 3))


def spherical_front(n: int, rng: np.random.Generator) -> np.ndarray:
    """Points on the positive octant of the unit sphere: every one non-dominated."""
    points = np.abs(rng.normal(size=(n, 3)))
    return points / np.linalg.norm(points, axis=1, keepdims=True)


def staircase_front(n: int, rng: np.random.Generator) -> np.ndarray:
    """Adversarial: a 2-D staircase (x rising, y falling) whose z order zigzags, so that in
    z-descending order each point lands at a different end of a flat staircase array."""
    t = np.arange(n, dtype=float)
    z = np.where(t % 2 == 0, t, n - t) / n
    return np.column_stack([t / n, 1.0 - t / n, z])[rng.permutation(n)]


DISTRIBUTIONS = {
    "uniform cube": uniform_cube,
    "spherical front": spherical_front,
    "staircase (adversarial)": staircase_front,
}


# --- 1. kernels ---------------------------------------------------------------------


def bench_kernels() -> list[dict]:
    import moocore

    from mofql.pareto import hypervolume, non_dominated

    rng = np.random.default_rng(2024)
    rows = []
    for name, make in DISTRIBUTIONS.items():
        for n in KERNEL_SIZES:
            points = make(n, rng)
            reference = np.zeros(3) - (1.0 if name.startswith("staircase") else 0.0)
            ours_hv = hypervolume(points, reference)
            theirs_hv = moocore.hypervolume(points, ref=reference, maximise=True)
            ours_nd = non_dominated(points)
            theirs_nd = points[moocore.is_nondominated(points, maximise=True)]
            agree_hv = abs(ours_hv - theirs_hv) <= 1e-9 * abs(theirs_hv)
            agree_nd = {tuple(p) for p in ours_nd} == {tuple(p) for p in theirs_nd}
            t_ours_hv = median_seconds(lambda p=points, r=reference: hypervolume(p, r))
            t_moo_hv = median_seconds(
                lambda p=points, r=reference: moocore.hypervolume(p, ref=r, maximise=True)
            )
            t_ours_nd = median_seconds(lambda p=points: non_dominated(p))
            t_moo_nd = median_seconds(lambda p=points: p[moocore.is_nondominated(p, maximise=True)])
            row = {
                "distribution": name,
                "n": n,
                "hv_ours_us": t_ours_hv * 1e6,
                "hv_moocore_us": t_moo_hv * 1e6,
                "nd_ours_us": t_ours_nd * 1e6,
                "nd_moocore_us": t_moo_nd * 1e6,
                "front_size": len(ours_nd),
                "hv_agrees": bool(agree_hv),
                "nd_agrees": bool(agree_nd),
            }
            rows.append(row)
            print(
                f"{name:24s} n={n:5d}  hypervolume {row['hv_ours_us']:9.1f} us vs "
                f"{row['hv_moocore_us']:9.1f} us   non_dominated {row['nd_ours_us']:9.1f} us "
                f"vs {row['nd_moocore_us']:9.1f} us   agree {agree_hv and agree_nd}",
                flush=True,
            )
    return rows


# --- 2. training throughput -----------------------------------------------------------

_TRAIN_CHILD = """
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


def _train_child(h: int, threads: int, preset: str = "paper", episodes: int = 0) -> dict:
    episodes = episodes or TRAIN_EPISODES[h]
    out = subprocess.run(
        [sys.executable, "-c", _TRAIN_CHILD, str(h), str(episodes), str(threads), preset],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_training() -> list[dict]:
    """Per H, TRAIN_REPEATS rounds of one process on one thread then one on TRAIN_THREADS
    threads (each step's rule updates spread over them), alternating; medians."""
    rows = []
    for h in H_VALUES:
        serial, threaded = [], []
        for _ in range(TRAIN_REPEATS):
            serial.append(_train_child(h, 1))
            threaded.append(_train_child(h, TRAIN_THREADS))
        row = dict(serial[0])
        row["us_per_step"] = statistics.median(1e6 * r["seconds"] / r["steps"] for r in serial)
        row["seconds_per_episode"] = (
            statistics.median(r["seconds"] for r in serial) / row["episodes"]
        )
        row["steps_per_episode"] = row["steps"] / row["episodes"]
        row["peak_rss_mb"] = max(r["peak_rss_mb"] for r in serial)
        row["threads"] = TRAIN_THREADS
        row["us_per_step_threads"] = statistics.median(
            1e6 * r["seconds"] / r["steps"] for r in threaded
        )
        row["repeats"] = TRAIN_REPEATS
        rows.append(row)
        print(
            f"H={h:2d}: {row['us_per_step']:8.1f} us/step ({row['us_per_step_threads']:.1f} on "
            f"{TRAIN_THREADS} threads), {row['seconds_per_episode']:.4f} s/episode, "
            f"{row['steps_per_episode']:.1f} steps/episode, peak {row['peak_rss_mb']:.0f} MB, "
            f"policy file {row['policy_file_mb']:.2f} MB",
            flush=True,
        )
    return rows


def bench_defaults() -> list[dict]:
    """The project's defaults beside the paper preset at H = 10, one thread, each in a
    fresh process, TRAIN_REPEATS rounds alternating; medians per physics step."""
    runs: dict[str, list[dict]] = {"default": [], "paper": []}
    for _ in range(TRAIN_REPEATS):
        for preset in runs:
            runs[preset].append(_train_child(10, 1, preset, DEFAULTS_EPISODES[preset]))
    rows = []
    for preset, results in runs.items():
        row = dict(results[0])
        row["us_per_step"] = statistics.median(1e6 * r["seconds"] / r["steps"] for r in results)
        row["us_per_decision"] = statistics.median(
            1e6 * r["seconds"] / r["decisions"] for r in results
        )
        row["steps_per_episode"] = statistics.median(r["steps"] / r["episodes"] for r in results)
        row["repeats"] = TRAIN_REPEATS
        rows.append(row)
        print(
            f"{preset}: {row['us_per_step']:.1f} us per physics step, "
            f"{row['us_per_decision']:.1f} us per decision, {row['rules']} rules",
            flush=True,
        )
    return rows


# --- 3. cold start --------------------------------------------------------------------

_COLD_CHILD = """
import time
from collections.abc import Callable
began = time.perf_counter()
from mofql.config import TrainConfig
from mofql.train import run
run(TrainConfig(episodes=1, max_steps=1, n_rays=10))
print(time.perf_counter() - began)
"""


def bench_cold_start() -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}

        def first_step() -> float:
            began = time.perf_counter()
            subprocess.run(
                [sys.executable, "-c", _COLD_CHILD], env=env, check=True, capture_output=True
            )
            return time.perf_counter() - began

        cold = first_step()
        warm = statistics.median(first_step() for _ in range(3))
    row = {"empty_cache_s": cold, "warm_cache_s": warm}
    print(f"first training step of a new process: {cold:.2f} s empty cache, {warm:.2f} s warm")
    return row


# --- 4. where the time goes -----------------------------------------------------------


def bench_profile() -> list[dict]:
    from benchmarks.profile import profile

    rows = []
    for h in (5, 50):
        row = profile(h)
        rows.append(row)
        print(
            f"H={h}: one rule update {row['update_us']:.1f} us; alone: non-dominated filter "
            f"{row['non_dominated_us']:.1f}, closest per ray {row['closest_per_ray_us']:.1f}, "
            f"front refresh {row['refresh_front_us']:.1f}",
            flush=True,
        )
    return rows


# --- 6. the service under load --------------------------------------------------------


def _from(module: str) -> Callable[[], dict]:
    """The section `bench_<name>` of `benchmarks/<module>.py`, imported only when it runs
    (these start services, Ray, a browser)."""
    return lambda: getattr(importlib.import_module(f"benchmarks.{module}"), f"bench_{module}")()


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


# --- the report -----------------------------------------------------------------------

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


def _load(name: str):
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _protocol_cells() -> dict:
    path = RESULTS / "protocol.jsonl"
    cells = {}
    if path.exists():
        for line in path.read_text().splitlines():
            r = json.loads(line)
            if r["episodes"] == 1000:
                cells[(r["H"], r["tau"], r["gamma"])] = r
    return cells


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    return (
        f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {np.__version__}, numba {numba.__version__}, {platform.system()} "
        f"{platform.machine()}"
    )


def protocol_tables(cells: dict, training: list[dict] | None) -> tuple[str, dict]:
    """The per-cell table beside the paper's, and the totals (measured + estimated)."""
    per_step = {r["H"]: r["us_per_step"] * 1e-6 for r in training or []}
    steps_guess = {r["H"]: r["steps_per_episode"] for r in training or []}
    lines = []
    measured = estimated = 0.0
    n_measured = 0
    for h in H_VALUES:
        lines += [
            f"\n**H = {h}** (ours s / paper s, ratio paper/ours; `~` marks an estimate)\n",
            "| gamma | " + " | ".join(f"tau = {t:g}" for t in TAU_VALUES) + " |",
            "|---|" + "---|" * len(TAU_VALUES),
        ]
        for gamma in GAMMA_VALUES:
            cells_text = []
            for tau in TAU_VALUES:
                paper = PAPER_SECONDS[(h, tau, gamma)]
                cell = cells.get((h, tau, gamma))
                if cell is not None:
                    ours = cell["seconds"]
                    measured += ours
                    n_measured += 1
                    cells_text.append(f"{ours:.0f} / {paper:.0f} ({paper / ours:.0f}x)")
                elif h in per_step:
                    ours = per_step[h] * steps_guess[h] * 1000
                    estimated += ours
                    cells_text.append(f"~{ours:.0f} / {paper:.0f} (~{paper / ours:.0f}x)")
                else:
                    cells_text.append(f"- / {paper:.0f}")
            lines.append(f"| {gamma:g} | " + " | ".join(cells_text) + " |")
    totals = {
        "measured_cells": n_measured,
        "measured_cpu_seconds": measured,
        "estimated_cpu_seconds": estimated,
    }
    return "\n".join(lines), totals


def write_report() -> None:
    kernels = _load("kernels")
    training = _load("training")
    defaults = _load("defaults")
    cold = _load("cold_start")
    profile = _load("profile")
    protocol_meta = _load("protocol_meta")
    service = _load("service")
    figures = _load("figures")
    cost = _load("cost")
    act_batch = _load("act_batch")
    dashboard = _load("dashboard")
    executors = _load("executors")
    evaluation = _load("evaluation")
    cells = _protocol_cells()
    out = [
        "# Performance",
        "",
        f"Measured by `make bench` (`benchmarks/run.py`) on {datetime.now(UTC):%Y-%m-%d}: "
        f"{machine()}. The machine is shared, so every comparison below was measured side "
        "by side in one run; times are medians of repeated calls.",
        "",
    ]
    if kernels:
        out += [
            "## Pareto kernels against moocore",
            "",
            "`mofql.pareto.hypervolume(points, reference)` and `non_dominated(points)` "
            "against `moocore.hypervolume(points, ref, maximise=True)` and "
            "`points[moocore.is_nondominated(points, maximise=True)]`, both through their "
            "public Python functions (input validation included), in one process. "
            "Ratio = moocore time / ours (above 1: ours is faster). Results agree: "
            "hypervolume to 1e-9 relative, identical non-dominated sets.",
            "",
            "| points | n | front | hypervolume ours (us) | moocore (us) | ratio | "
            "non_dominated ours (us) | moocore (us) | ratio | agree |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in kernels:
            out.append(
                f"| {r['distribution']} | {r['n']} | {r['front_size']} | "
                f"{r['hv_ours_us']:.1f} | {r['hv_moocore_us']:.1f} | "
                f"{r['hv_moocore_us'] / r['hv_ours_us']:.2f} | {r['nd_ours_us']:.1f} | "
                f"{r['nd_moocore_us']:.1f} | {r['nd_moocore_us'] / r['nd_ours_us']:.2f} | "
                f"{'yes' if r['hv_agrees'] and r['nd_agrees'] else 'NO'} |"
            )
        out.append("")
    if training:
        out += [
            "## Training throughput",
            "",
            "The paper preset (alpha 0.01, tau 2, gamma 0.9, 7 actions, 1080 rules) at each "
            "H, one process per H on one thread, after one warm-up episode; then the same run "
            f"in another process with `threads={TRAIN_THREADS}` (`run(config, threads=...)`, "
            "`mofql train --threads`: each step's rule updates spread over the threads, the "
            f"same Q-sets exactly); {TRAIN_REPEATS} rounds alternating, medians. Peak memory is "
            "the one-thread processes' largest peak resident set (Python, numpy and numba "
            "included).",
            "",
            f"| H | us / step | us / step, {TRAIN_THREADS} threads | speed-up | s / episode | "
            "steps / episode | episodes timed | peak memory (MB) | policy file (MB) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in training:
            threaded = r.get("us_per_step_threads")
            out.append(
                f"| {r['H']} | {r['us_per_step']:.1f} | "
                + (
                    f"{threaded:.1f} | {r['us_per_step'] / threaded:.2f}x | "
                    if threaded
                    else "- | - | "
                )
                + f"{r['seconds_per_episode']:.4f} | {r['steps_per_episode']:.1f} | "
                f"{r['episodes']} | {r['peak_rss_mb']:.0f} | {r['policy_file_mb']:.2f} |"
            )
        out.append("")
    if defaults:
        out += [
            "## Training throughput: the project's defaults beside the paper preset",
            "",
            "H = 10, one thread, each run in a fresh process after one warm-up episode, "
            f"{TRAIN_REPEATS} rounds alternating, medians. A step is one physics step "
            "(0.1 s of game time); the defaults decide every `decision_interval` steps, and "
            "their rules fire on five inputs instead of four (docs/algorithm.md).",
            "",
            "| preset | rules | decision interval | us / physics step | us / decision | "
            "steps / episode | episodes timed |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in defaults:
            out.append(
                f"| {r['preset']} | {r['rules']} | {r['decision_interval']} | "
                f"{r['us_per_step']:.1f} | {r['us_per_decision']:.1f} | "
                f"{r['steps_per_episode']:.1f} | {r['episodes']} |"
            )
        out.append("")
    if cold:
        out += [
            "## Cold start",
            "",
            "Time from starting a new Python process to the end of its first training step "
            "(imports, kernel compilation or cache load, one step):",
            "",
            f"- empty numba cache (compiles every kernel): {cold['empty_cache_s']:.2f} s",
            f"- warm numba cache (`cache=True`, loads them): {cold['warm_cache_s']:.2f} s",
            "",
        ]
    if profile:
        out += [
            "## Where the time of a step goes",
            "",
            "One rule update (a step updates every fired rule, 16 of them when no input sits "
            "on a membership peak), timed part by part on the largest Q-set of a 30-episode "
            "paper-preset run (`benchmarks/profile.py`), in microseconds; each part is timed "
            "alone (with its own copying), so the parts can add up to more than the update:",
            "",
            "| H | Q-set | candidates | non-dominated | front | update | ND filter | "
            "closest per ray | front refresh | action selection |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in profile:
            out.append(
                f"| {r['H']} | {r['q_set_size']} | {r['candidates']} | {r['non_dominated']} | "
                f"{r['front_size']} | {r['update_us']:.1f} | {r['non_dominated_us']:.1f} | "
                f"{r['closest_per_ray_us']:.1f} | {r['refresh_front_us']:.1f} | "
                f"{r['select_action_us']:.2f} |"
            )
        out.append("")
    if evaluation:
        from benchmarks.evaluation import evaluation_section

        out += evaluation_section(evaluation)
    if service:
        out += service_section(service)
    if figures:
        from benchmarks.figures import figures_section

        out += figures_section(figures)
    if cost:
        from benchmarks.cost import cost_section

        out += cost_section(cost)
    if act_batch:
        from benchmarks.act_batch import act_batch_section

        out += act_batch_section(act_batch)
    if dashboard:
        from benchmarks.dashboard import dashboard_section

        out += dashboard_section(dashboard)
    if executors:
        out += executors_section(executors)
    table, totals = protocol_tables(cells, training)
    out += [
        "## The paper's 125-cell protocol",
        "",
        'The paper\'s table "Simulation time of PEGs": 1000 training episodes for each of '
        "H in {5, 10, 20, 30, 50} x tau in {1, 2, 5, 10, 20} x gamma in "
        "{0.1, 0.3, 0.5, 0.7, 0.9}, summing to 1,069,255 s (12.4 days). Here each cell is "
        "one `mofql.train.run` of the paper preset with that H, tau, gamma "
        "(`benchmarks/protocol.py`, 2 worker processes on the 2 cores).",
        "",
    ]
    if totals["measured_cells"]:
        cpu = totals["measured_cpu_seconds"] + totals["estimated_cpu_seconds"]
        out.append(
            f"- cells measured: {totals['measured_cells']} of 125, "
            f"{totals['measured_cpu_seconds']:.0f} s of process time"
        )
        if totals["estimated_cpu_seconds"]:
            out.append(
                f"- cells estimated from the training throughput above (us/step x "
                f"steps/episode x 1000): {125 - totals['measured_cells']}, "
                f"{totals['estimated_cpu_seconds']:.0f} s"
            )
        out.append(
            f"- all 125 cells: {cpu:.0f} s of process time, {PAPER_TOTAL_SECONDS / cpu:.0f}x "
            f"less than the paper's {PAPER_TOTAL_SECONDS:,.0f} s"
        )
        if protocol_meta and protocol_meta.get("wall_seconds"):
            out.append(
                f"- wall time of the measured run with {protocol_meta['workers']} workers: "
                f"{protocol_meta['wall_seconds']:.0f} s "
                f"({protocol_meta['wall_seconds'] / 3600:.2f} h), "
                f"{PAPER_TOTAL_SECONDS / protocol_meta['wall_seconds']:.0f}x less than the paper"
            )
        out.append("")
    elif training:
        cpu = totals["estimated_cpu_seconds"]
        out.append(
            f"- not run yet; estimated from the training throughput: {cpu:.0f} s of process "
            f"time, about {cpu / 2:.0f} s of wall time on 2 processes, "
            f"{PAPER_TOTAL_SECONDS / cpu:.0f}x less than the paper"
        )
        out.append("")
    out.append(table)
    out.append("")
    notes = RESULTS / "notes.md"
    if notes.exists():
        out += ["", notes.read_text().strip(), ""]
    REPORT.write_text("\n".join(out).rstrip() + "\n")
    print(f"wrote {REPORT.relative_to(ROOT)}")


SECTIONS = (
    "kernels",
    "training",
    "defaults",
    "cold_start",
    "profile",
    "evaluation",
    "service",
    "figures",
    "cost",
    "act_batch",
    "dashboard",
    "executors",
    "report",
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only",
        nargs="+",
        choices=SECTIONS,
        default=SECTIONS,
    )
    args = parser.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    sections = {
        "kernels": bench_kernels,
        "training": bench_training,
        "defaults": bench_defaults,
        "cold_start": bench_cold_start,
        "profile": bench_profile,
        "evaluation": _from("evaluation"),
        "service": _from("service"),
        "figures": _from("figures"),
        "cost": _from("cost"),
        "act_batch": _from("act_batch"),
        "dashboard": _from("dashboard"),
        "executors": _from("executors"),
    }
    for name in args.only:
        if name in sections:
            (RESULTS / f"{name}.json").write_text(json.dumps(sections[name](), indent=1))
    if "report" in args.only:
        write_report()


if __name__ == "__main__":
    main()
