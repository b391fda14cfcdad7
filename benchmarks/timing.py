"""Shared by the benchmark scripts."""

import time

import numpy as np


def median_time(fn, repeats: int, warmup: bool = False) -> float:
    """Median wall time (s) of ``repeats`` calls of ``fn`` (after one uncounted call if ``warmup``)."""
    if warmup:
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))
