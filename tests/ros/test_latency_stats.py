"""Run-long latency quantiles stay accurate with constant memory (soak runs must not grow)."""

from __future__ import annotations

import numpy as np
from isp_ros_common.diagnostics import LatencyStats


def test_run_quantiles_match_exact_within_bin_width() -> None:
    rng = np.random.default_rng(7)
    samples = rng.lognormal(mean=-7.0, sigma=1.0, size=50_000)
    stats = LatencyStats()
    for x in samples:
        stats.add(float(x))
    p50, p99 = stats.run_quantiles()
    exact50, exact99 = np.quantile(samples, [0.5, 0.99])
    assert abs(p50 / exact50 - 1.0) < 0.02
    assert abs(p99 / exact99 - 1.0) < 0.02
    assert stats.total == samples.size and stats.worst_s == samples.max()


def test_memory_does_not_grow_with_the_run() -> None:
    stats = LatencyStats()
    size = len(stats.histogram)
    for i in range(100_000):
        stats.add(1e-4 * (1 + i % 7))
        if i % 1000 == 0:
            stats.summary()  # the diagnostics period clears the window
    assert len(stats.histogram) == size
    assert len(stats.window) < 1000
    assert stats.run_quantiles()[1] <= stats.worst_s


def test_empty_and_extreme_values() -> None:
    stats = LatencyStats()
    assert all(np.isnan(stats.run_quantiles()))
    stats.add(0.0)  # below the first bin
    stats.add(1e6)  # beyond the last bin
    p50, p99 = stats.run_quantiles()
    assert 0.0 <= p50 <= p99 <= 1e6
