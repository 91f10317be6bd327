"""The generated MPC QP solver against PIQP on the identical QPs (``MpcSolver.qp_data``),
on every QP the agents solved in closed-loop runs of the three scenarios, replayed in order
with one solver per agent, so that warm starts act as in control."""

from __future__ import annotations

import itertools

import numpy as np
import piqp
import pytest
from instances import inputs_and_slacks, scenario_qps
from reference import PiqpSession, solve_piqp

from uavmpc import MpcSolver
from uavmpc.native import QpBatch

#: PIQP runs on every PIQP_STRIDE-th instance (an interior-point method has no warm start
#: to lose by skipping); the generated solver replays them all.
PIQP_STRIDE = 6


@pytest.fixture(scope="module")
def qps():
    return scenario_qps()


@pytest.fixture(scope="module")
def references(qps):
    """High-accuracy solutions (PIQP on the sparse form, eps_abs 1e-9, eps_rel down to
    1e-11; on the condensed form PIQP stalls at its iteration limit on most of these
    instances, whose slack weights reach 1e8) of the instances PIQP is timed on."""
    solver = MpcSolver()
    data = [solver.qp_data_packed(p, "sparse") for p in qps.params[::PIQP_STRIDE]]
    return [inputs_and_slacks(solve_piqp(d)[1], "sparse") for d in data]


def _replay(qps):
    """One solver per stream; solve every instance in order; return the solutions."""
    solvers = {s: MpcSolver() for s in np.unique(qps.stream)}
    return [
        solvers[s].solve_packed(p, eta)
        for p, eta, s in zip(qps.params, qps.effectiveness, qps.stream, strict=True)
    ]


def _percentiles(us: np.ndarray) -> dict:
    return {
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
    }


def _tail(c_us: np.ndarray, iters: np.ndarray, keep: np.ndarray) -> dict:
    """What sets a family's tail: its worst solve and the active-set changes."""
    us, it = c_us[keep], iters[keep]
    worst = int(np.argmax(us))
    return {
        "qps": int(keep.sum()),
        "max_us": round(float(us[worst]), 1),
        "changes_at_max": int(it[worst]),
        "changes_median": float(np.median(it)),
        "changes_p99": float(np.percentile(it, 99)),
        "no_change": round(float(np.mean(it == 0)), 3),
    }


def test_qp_generated_ctypes(benchmark, qps, references):
    solvers = {s: MpcSolver() for s in np.unique(qps.stream)}
    cycle = itertools.cycle(zip(qps.params, qps.effectiveness, qps.stream, strict=True))

    def solve_next():
        p, eta, s = next(cycle)
        return solvers[s].solve_packed(p, eta)

    benchmark.group = "qp"
    benchmark.pedantic(solve_next, rounds=len(qps.params), warmup_rounds=len(qps.params))
    sols = _replay(qps)
    c_us = np.array([s.solve_time for s in sols]) * 1e6
    iters = np.array([s.iterations for s in sols])
    z = [
        np.concatenate([(s.inputs * eta).ravel(), s.slacks])
        for s, eta in zip(sols, qps.effectiveness, strict=True)
    ]
    err = max(np.max(np.abs(a - b)) for a, b in zip(z[::PIQP_STRIDE], references, strict=True))
    benchmark.extra_info.update(
        instances=len(sols),
        all_optimal=all(s.ok for s in sols),
        inside_c=_percentiles(c_us),
        inside_c_by_family={
            f: _percentiles(c_us[qps.family == f]) for f in sorted(set(qps.family))
        },
        tail_by_family={f: _tail(c_us, iters, qps.family == f) for f in sorted(set(qps.family))},
        iterations_median=float(np.median(iters)),
        iterations_p99=float(np.percentile(iters, 99)),
        iterations_max=int(iters.max()),
        no_change=round(float(np.mean(iters == 0)), 3),
        us_per_change=round(float(np.polyfit(iters, c_us, 1)[0]), 2),
        max_err=f"{err:.1e}",
    )


def test_qp_generated_batch_per_step(benchmark, qps):
    """All agents of a sampling step in one call (``QpBatch``), timed per QP."""
    streams = np.unique(qps.stream)
    batch = QpBatch(len(streams))
    slot = {s: j for j, s in enumerate(streams)}
    steps, current = [], []
    for p, s in zip(qps.params, qps.stream, strict=True):  # consecutive QPs of distinct agents
        if any(slot[s] == j for j, _ in current):
            steps.append(current)
            current = []
        current.append((slot[s], p))
    steps.append(current)
    packed = [(np.array([j for j, _ in st]), np.array([p for _, p in st])) for st in steps]
    cycle = itertools.cycle(packed)

    def solve_step():
        slots, params = next(cycle)
        batch.params[slots] = params
        return batch.solve(slots)

    benchmark.group = "qp"
    benchmark.pedantic(solve_step, rounds=len(packed), warmup_rounds=len(packed))
    per_qp = len(qps.params) / len(packed)
    benchmark.extra_info.update(qps_per_call=round(per_qp, 1), per_qp=True)
    benchmark.extra_info["divide_by"] = per_qp


def _piqp(benchmark, qps, references, form: str, dense: bool, with_update: bool):
    solver = MpcSolver()
    data = [solver.qp_data_packed(p, form) for p in qps.params[::PIQP_STRIDE]]
    session = PiqpSession(data[0], dense=dense)
    cycle = itertools.cycle(data)
    benchmark.group = "qp"
    if with_update:
        benchmark.pedantic(
            lambda: (session.update(next(cycle)), session.solve()),
            rounds=len(data),
            warmup_rounds=10,
        )
    else:
        benchmark.pedantic(
            session.solve,
            setup=lambda: session.update(next(cycle)),
            rounds=len(data),
            warmup_rounds=10,
        )
    errs, solved = [], 0
    for d, x_ref in zip(data, references, strict=True):
        session.update(d)
        x = inputs_and_slacks(session.solve(), form)
        solved += session.solver.result.info.status == piqp.PIQP_SOLVED
        errs.append(np.max(np.abs(x - x_ref)))
    benchmark.extra_info.update(instances=len(data), solved=solved, max_err=f"{max(errs):.1e}")


def test_qp_piqp_sparse_update_solve(benchmark, qps, references):
    benchmark.extra_info["reference"] = True
    _piqp(benchmark, qps, references, "sparse", dense=False, with_update=True)


def test_qp_piqp_sparse_solve_only(benchmark, qps, references):
    _piqp(benchmark, qps, references, "sparse", dense=False, with_update=False)


def test_qp_piqp_dense_update_solve(benchmark, qps, references):
    _piqp(benchmark, qps, references, "condensed", dense=True, with_update=True)
