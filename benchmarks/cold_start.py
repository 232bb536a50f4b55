"""Cold start: the time from a new process to the end of its first training step, with an
empty and with a warm numba cache.

    .venv/bin/python -m benchmarks.run --only cold_start report
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

_CHILD = """
import time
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
            subprocess.run([sys.executable, "-c", _CHILD], env=env, check=True, capture_output=True)
            return time.perf_counter() - began

        cold = first_step()
        warm = statistics.median(first_step() for _ in range(3))
    row = {"empty_cache_s": cold, "warm_cache_s": warm}
    print(f"first training step of a new process: {cold:.2f} s empty cache, {warm:.2f} s warm")
    return row


def cold_start_section(row: dict) -> list[str]:
    return [
        "## Cold start",
        "",
        "Time from starting a new Python process to the end of its first training step "
        "(imports, kernel compilation or cache load, one step):",
        "",
        f"- empty numba cache (compiles every kernel): {row['empty_cache_s']:.2f} s",
        f"- warm numba cache (`cache=True`, loads them): {row['warm_cache_s']:.2f} s",
        "",
    ]
