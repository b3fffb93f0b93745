"""Shared helpers of the benchmarks (the library's own, so `optarm bench` uses the same)."""

from __future__ import annotations

import numpy as np

from optarm.benchmark import machine, markdown_table, per_call

__all__ = ["machine", "markdown_table", "per_call", "stats_ms"]


def stats_ms(times: np.ndarray) -> dict[str, float]:
    """Mean, median, p95 of times given in seconds, in milliseconds."""
    t = np.asarray(times) * 1e3
    return {"mean": float(t.mean()), "median": float(np.median(t)),
            "p95": float(np.percentile(t, 95))}
