"""Repeated timings and how the speed benchmarks report them: median (typical) and min (least disturbed).

The machine is shared, so one figure hides either the typical cost or how fast it can go:
every speed table prints both, over at least :data:`MIN_REPEATS` timed repeats.
"""

from __future__ import annotations

import statistics
import time

MIN_REPEATS = 5


def check_repeats(repeats: int) -> int:
    if repeats < MIN_REPEATS:
        raise SystemExit(f"--repeats must be >= {MIN_REPEATS} (median and min need several timings), got {repeats}.")
    return repeats


def repeat_times(fn, repeats: int, calls: int = 1, warmup: int = 1) -> list[float]:
    """Seconds per call of ``fn(i)``: ``repeats`` timed chunks of ``calls`` calls each, after ``warmup`` calls."""
    for i in range(warmup):
        fn(i)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(calls):
            fn(i)
        times.append((time.perf_counter() - t0) / calls)
    return times


def median_min(times) -> tuple[float, float]:
    return float(statistics.median(times)), float(min(times))
