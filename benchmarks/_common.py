"""Shared helpers of the benchmarks: machine description, timing statistics, tables."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable

import numpy as np


def machine() -> str:
    """One line describing the machine and the library versions."""
    import casadi
    import pinocchio

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"casadi {casadi.__version__}, pinocchio {pinocchio.__version__}")


def per_call(fn: Callable[[], object], repeat: int = 5, number: int = 2000) -> float:
    """Best-of-`repeat` mean time of one call [s] (the minimum is the least noisy estimate)."""
    fn()
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best


def stats_ms(times: np.ndarray) -> dict[str, float]:
    """Mean, median, p95 of times given in seconds, in milliseconds."""
    t = np.asarray(times) * 1e3
    return {"mean": float(t.mean()), "median": float(np.median(t)),
            "p95": float(np.percentile(t, 95))}


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)
