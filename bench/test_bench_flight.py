"""The flight design's cost beside the paper's, in one run: the QPs an agent solves in
closed loop (recorded from ``deploy`` with each design; the flight design's on the
Qball-X4 as it is, the ``qball`` built-in), replayed in order with one solver per agent and
timed inside C, and the ``incoming`` scenario end to end on the Qball-X4."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavmpc import MpcSolver, load_library
from uavmpc.scenarios import QBALL, builtin
from uavmpc.sim.simulator import simulate

RUNS = {"paper": builtin("deploy"), "flight": builtin("qball")}


def _replay(design: str) -> np.ndarray:
    """Times inside C [us] of every QP of the design's recorded run, replayed in order."""
    rec = simulate(RUNS[design], record=True).recorded
    lib = load_library(design=design)
    solvers = {a: MpcSolver(lib) for a in np.unique(rec.qp_agent)}
    sols = [
        solvers[a].solve_packed(p, eta)
        for p, eta, a in zip(rec.qp_params, rec.qp_effectiveness, rec.qp_agent, strict=True)
    ]
    assert all(s.ok for s in sols)
    return np.array([s.solve_time for s in sols]) * 1e6


@pytest.mark.parametrize("design", list(RUNS))
def test_qp_inside_c_by_design(benchmark, design: str) -> None:
    benchmark.group = "flight"
    us = benchmark.pedantic(_replay, args=(design,), rounds=1, iterations=1)
    benchmark.extra_info.update(
        design=design,
        qps=len(us),
        inside_c_median_us=round(float(np.median(us)), 2),
        inside_c_p99_us=round(float(np.percentile(us, 99)), 2),
    )


def test_incoming_on_the_qball(benchmark) -> None:
    sc = dataclasses.replace(builtin("incoming").with_overrides(design="flight"), realism=QBALL)
    benchmark.group = "flight"
    traj = benchmark.pedantic(simulate, args=(sc,), rounds=3, warmup_rounds=1)
    wall = benchmark.stats.stats.median
    benchmark.extra_info.update(
        design="flight",
        steps=len(traj.t),
        real_time_factor=round(sc.duration / wall, 1),
        phases_s={k: round(v, 3) for k, v in traj.phase_times.items()},
    )
