"""The performance harness: prints each table and writes docs/performance.md.

    make bench                      # kernels, training throughput, cold start, report
    .venv/bin/python -m benchmarks.run --only report   # the report from saved results

Each section is a module of its own that measures (its results saved under
benchmarks/results/, so the report can be rebuilt) and renders its part of the report from
those results; this harness runs them and lays the parts out in this order:
1. kernels (`benchmarks/kernels.py`): `mofql.pareto.hypervolume` / `non_dominated` against
   moocore's public functions, side by side in one process, medians of repeated calls;
2. training (`benchmarks/training.py`): microseconds per step, seconds per episode, steps
   per episode, peak memory and policy file size at H in {5, 10, 20, 30, 50} (the paper
   preset otherwise), each H in a fresh process;
   defaults (`benchmarks/defaults.py`): the project's defaults beside the paper preset at
   H = 10;
3. cold start (`benchmarks/cold_start.py`): time from a new process to its first training
   step, with an empty and with a warm numba cache;
4. profile (`benchmarks/profile.py`): the parts of one rule update at H = 5 and H = 50;
5. evaluation (`benchmarks/evaluation.py`): the harness's measurement of one policy, and
   the cost of training-time probes;
   planner (`benchmarks/planner.py`): the yardstick's seconds per plan by scenario and beam;
6. service: a real `mofql serve` under load (`benchmarks/service.py`): act latency and
   throughput beside /healthz at several concurrencies, and 100 concurrent job submissions;
7. figures: /healthz and GET /v1/jobs/{id} while 45 clients ask for figures
   (`benchmarks/figures.py`);
   big_policy: /healthz and GET /v1/jobs while 20 clients query the largest admissible
   policy, cold then warm, and the API's peak memory (`benchmarks/big_policy.py`);
8. cost: `mofql.cost.estimate` beside measured runs of the same configs
   (`benchmarks/cost.py`);
9. act_batch: `POST /v1/policies/{id}/act-batch` end to end (`benchmarks/act_batch.py`);
10. dashboard: the policy explorer's slider-to-path latency in chromium
   (`benchmarks/dashboard.py`; needs Debian's chromium);
11. executors: one sweep on the local executor and on Ray (`benchmarks/executors.py`);
12. the paper's 125-cell protocol: `benchmarks/protocol.py` runs it (`make protocol`); the
   report puts each measured cell beside the paper's table, and estimates cells not yet run.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
from datetime import UTC, datetime
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from benchmarks import protocol

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"
REPORT = ROOT / "docs" / "performance.md"
# in the report's order; the paper's protocol comes after them
SECTIONS = (
    "kernels",
    "training",
    "defaults",
    "cold_start",
    "profile",
    "evaluation",
    "planner",
    "service",
    "figures",
    "big_policy",
    "cost",
    "act_batch",
    "dashboard",
    "executors",
)


# the date and machine of the last run of every section (results/full_run.json)
FULL_RUN = "full_run"


def _module(name: str) -> ModuleType:
    """`benchmarks/<name>.py`, which measures the section (`bench_<name>`, its results saved
    as results/<name>.json) and renders its part of the report from them (`<name>_section`);
    imported only when needed (some start services, Ray, a browser)."""
    return importlib.import_module(f"benchmarks.{name}")


def _load(name: str) -> Any:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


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


def write_report() -> None:
    """docs/performance.md from the saved results: the part of every section that has
    results, the paper's protocol, and the notes."""
    results = {name: _load(name) for name in SECTIONS}
    full = _load(FULL_RUN)
    out = [
        "# Performance",
        "",
        "Measured by `make bench` (`benchmarks/run.py`): "
        + (
            f"its last full run on {full['date']} ({full['machine']}); a section that gives "
            "a date of its own was measured then instead"
            if full
            else "each section when its results were saved"
        )
        + ". The machine is shared, so every comparison below was measured side by side in "
        "one run; times are medians of repeated calls.",
        "",
    ]
    for name, result in results.items():
        if result:
            out += getattr(_module(name), f"{name}_section")(result)
    cells = protocol.finished_cells(RESULTS / "protocol.jsonl")
    out += protocol.protocol_section(cells, _load("protocol_meta"), results["training"])
    notes = RESULTS / "notes.md"
    if notes.exists():
        out += ["", notes.read_text().strip(), ""]
    REPORT.write_text("\n".join(out).rstrip() + "\n")
    print(f"wrote {REPORT.relative_to(ROOT)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    choices = (*SECTIONS, "report")
    parser.add_argument("--only", nargs="+", choices=choices, default=choices)
    args = parser.parse_args()
    RESULTS.mkdir(parents=True, exist_ok=True)
    for name in args.only:
        if name in SECTIONS:
            result = getattr(_module(name), f"bench_{name}")()
            (RESULTS / f"{name}.json").write_text(json.dumps(result, indent=1))
    if set(SECTIONS) <= set(args.only):
        run = {"date": f"{datetime.now(UTC):%Y-%m-%d}", "machine": machine()}
        (RESULTS / f"{FULL_RUN}.json").write_text(json.dumps(run, indent=1))
    if "report" in args.only:
        write_report()


if __name__ == "__main__":
    main()
