"""Benchmark fixtures and a same-run ratio table (these machines are noisy: compare only
timings taken together)."""

from __future__ import annotations

import numpy as np
import pytest
from instances import single_agent_loop, voronoi_polygons


@pytest.fixture(scope="session")
def qp_cases() -> list[dict]:
    return single_agent_loop()


@pytest.fixture(scope="session")
def lp_cases() -> list[tuple[np.ndarray, np.ndarray]]:
    return voronoi_polygons()


def pytest_terminal_summary(terminalreporter, config) -> None:
    session = getattr(config, "_benchmarksession", None)
    if session is None or not session.benchmarks:
        return
    groups: dict[str, list] = {}
    for bench in session.benchmarks:
        groups.setdefault(bench.group, []).append(bench)
    terminalreporter.section("medians and ratios to the reference, same run")
    for group, benches in groups.items():
        ref = [b for b in benches if b.extra_info.get("reference")]
        ref_median = ref[0].stats.median if ref else None
        for b in sorted(benches, key=lambda b: b.stats.median):
            ratio = f"{ref_median / b.stats.median:8.1f}x faster" if ref_median else ""
            extra = ", ".join(f"{k}={v}" for k, v in b.extra_info.items() if k != "reference")
            terminalreporter.write_line(
                f"{group:4s} {b.name:40s} median {b.stats.median * 1e6:9.2f} us {ratio}  {extra}"
            )
