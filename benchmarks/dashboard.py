"""The dashboard's policy explorer in a real browser (Debian's chromium, driven by
Playwright) against a real `mofql serve`: how long a change of the preference takes to
come back as the drawn rollout path, for an H = 10 policy of the project's defaults.

Each change is one key press on the theta or phi slider, a user's pace apart (0.25 s); the
page itself measures from the slider's input event to the animation frame after the path
it drew from `POST /v1/policies/{id}/rollout` (the act and front answers are drawn after
it), and to the frame after the rules and the 3-D front of the same change are drawn too.
The issue's target: every change within 100 ms.

    .venv/bin/python -m benchmarks.dashboard   # prints the figures; writes results/dashboard.json
"""

from __future__ import annotations

import json
import shutil
import statistics
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx

from benchmarks.service import Service, trained_job

CONFIG = {"episodes": 200, "seed": 3, "probe_every": 0}  # the defaults otherwise: H = 10
CHANGES = 80
WARM = 10
PAUSE = 0.25
TARGET_MS = 100.0
RESULTS = Path(__file__).resolve().parent / "results"


def _percentile(values: list[float], share: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(share * (len(ordered) - 1)))]


def bench_dashboard() -> dict:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    if chromium is None:
        raise SystemExit("no chromium: apt-get install chromium")
    with tempfile.TemporaryDirectory() as folder:
        service = Service(Path(folder), workers=1)
        with service, httpx.Client(base_url=service.url, timeout=120) as client:
            job = trained_job(client, CONFIG, "bench-explorer", timeout=600)
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(
                    executable_path=chromium, args=["--no-sandbox", "--enable-unsafe-swiftshader"]
                )
                page = browser.new_page(viewport={"width": 1360, "height": 900})
                page.goto(f"{service.url}/#/explore/{job['id']}")
                page.wait_for_selector("#arena[data-drawn]", state="attached", timeout=60_000)
                latencies, complete = [], []
                for i in range(WARM + CHANGES):
                    before = page.get_attribute("#arena", "data-drawn")
                    page.focus("#theta" if i % 2 else "#phi")
                    page.keyboard.press("ArrowLeft" if (i // 8) % 2 else "ArrowRight")
                    page.wait_for_function(
                        "(b) => document.getElementById('arena').dataset.drawn !== b", arg=before
                    )
                    if i >= WARM:
                        latencies.append(float(page.get_attribute("#arena", "data-latency")))
                    time.sleep(PAUSE)
                    if i >= WARM:  # by then the rules and the 3-D front are drawn too
                        complete.append(float(page.get_attribute("#arena", "data-complete")))
                steps = page.inner_text("#rollout-steps")
                browser.close()
    return {
        "when": datetime.now(UTC).isoformat(timespec="seconds"),
        "config": CONFIG,
        "changes": CHANGES,
        "last_rollout_steps": int(steps),
        "median_ms": statistics.median(latencies),
        "p95_ms": _percentile(latencies, 0.95),
        "max_ms": max(latencies),
        "within_target": sum(ms <= TARGET_MS for ms in latencies),
        "target_ms": TARGET_MS,
        "latencies_ms": latencies,
        "complete_median_ms": statistics.median(complete),
        "complete_p95_ms": _percentile(complete, 0.95),
        "complete_ms": complete,
    }


def dashboard_section(result: dict) -> list[str]:
    """The report's section (docs/performance.md)."""
    return [
        "## The dashboard's policy explorer",
        "",
        "`benchmarks/dashboard.py`: the explorer page (`GET /#/explore/{id}`) of a default "
        f"H = 10 job ({result['config']}) in Debian's chromium driven by Playwright (headless, "
        f"software WebGL), on the same 2-core machine as the service; {result['changes']} "
        "changes of the theta or phi slider a quarter second apart, each timed by the page "
        "from the input event to the frame after the rollout's path is drawn (the path "
        "first; the fired rules and the 3-D front follow). Measured "
        f"{result['when'][:10]}. Target: {result['target_ms']:.0f} ms a change.",
        "",
        "| | median (ms) | p95 (ms) | max (ms) | within the target |",
        "|---|---:|---:|---:|---:|",
        f"| slider -> path drawn | {result['median_ms']:.1f} | {result['p95_ms']:.1f} | "
        f"{result['max_ms']:.1f} | {result['within_target']} of {result['changes']} |",
        f"| slider -> path, rules and 3-D front drawn | {result['complete_median_ms']:.1f} | "
        f"{result['complete_p95_ms']:.1f} | {max(result['complete_ms']):.1f} | |",
        "",
    ]


def main() -> None:
    result = bench_dashboard()
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "dashboard.json").write_text(json.dumps(result, indent=1))
    print(
        f"explorer, H = 10: slider change -> drawn path: median {result['median_ms']:.1f} ms, "
        f"p95 {result['p95_ms']:.1f} ms, max {result['max_ms']:.1f} ms; "
        f"{result['within_target']} of {result['changes']} within {TARGET_MS:.0f} ms; "
        f"with the rules and the 3-D front drawn too: median {result['complete_median_ms']:.1f} "
        f"ms, p95 {result['complete_p95_ms']:.1f} ms"
    )


if __name__ == "__main__":
    main()
