"""Timing that tolerates a shared, noisy machine."""

from __future__ import annotations

import statistics
import time


def median_seconds(call, batches: int = 9, batch_seconds: float = 0.02) -> float:
    """Median over `batches` of the mean time of one call, each batch long enough to time."""
    call()
    repeat = 1
    while True:
        began = time.perf_counter()
        for _ in range(repeat):
            call()
        if time.perf_counter() - began >= batch_seconds or repeat >= 1 << 20:
            break
        repeat *= 2
    samples = []
    for _ in range(batches):
        began = time.perf_counter()
        for _ in range(repeat):
            call()
        samples.append((time.perf_counter() - began) / repeat)
    return statistics.median(samples)
