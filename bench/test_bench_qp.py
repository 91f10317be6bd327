"""The generated MPC QP solver against PIQP on the identical QPs (``MpcSolver.qp_data``),
instances from a closed loop, solved in sequence so that warm starts act as in control."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from reference import PiqpSession, solve_piqp

from uavmpc import MpcSolver


@pytest.fixture(scope="module")
def solver_and_params(qp_cases):
    solver = MpcSolver()
    return solver, [solver.pack(c["x0"], c["x_obj"], **_kw(c)) for c in qp_cases]


def _kw(case: dict) -> dict:
    return {k: v for k, v in case.items() if k not in ("x0", "x_obj")}


@pytest.fixture(scope="module")
def references(qp_cases):
    """High-accuracy solutions (PIQP, tight tolerance) of every instance, condensed form."""
    solver = MpcSolver()
    data = [solver.qp_data(c["x0"], c["x_obj"], form="condensed", **_kw(c)) for c in qp_cases]
    return data, [solve_piqp(d)[1] for d in data]


def test_qp_generated_ctypes(benchmark, solver_and_params, references):
    solver, params = solver_and_params
    benchmark.group = "qp"
    cycle = itertools.cycle(params)
    benchmark.pedantic(
        lambda: solver.solve_packed(next(cycle)), rounds=3 * len(params), warmup_rounds=len(params)
    )
    sols = [solver.solve_packed(p) for p in params]
    c_times = np.array([s.solve_time for s in sols]) * 1e6
    err = max(
        np.max(np.abs(np.concatenate([s.inputs.ravel(), s.slacks]) - x))
        for s, x in zip(sols, references[1], strict=True)
    )
    benchmark.extra_info.update(
        c_median_us=round(float(np.median(c_times)), 2),
        c_p99_us=round(float(np.percentile(c_times, 99)), 2),
        max_err=f"{err:.1e}",
        iterations_max=max(s.iterations for s in sols),
    )


def _piqp(benchmark, qp_cases, references, form: str, dense: bool, with_update: bool):
    solver = MpcSolver()
    data = [solver.qp_data(c["x0"], c["x_obj"], form=form, **_kw(c)) for c in qp_cases]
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
    errs = []
    for d, x_ref in zip(data[:200], references[1][:200], strict=True):
        session.update(d)
        x = session.solve()
        z = (
            x
            if form == "condensed"
            else np.concatenate([x[: 16 * 10].reshape(10, 16)[:, :4].ravel(), x[-3:]])
        )
        errs.append(np.max(np.abs(z - x_ref)))
    benchmark.extra_info["max_err"] = f"{max(errs):.1e}"


def test_qp_piqp_sparse_update_solve(benchmark, qp_cases, references):
    benchmark.extra_info["reference"] = True
    _piqp(benchmark, qp_cases, references, "sparse", dense=False, with_update=True)


def test_qp_piqp_sparse_solve_only(benchmark, qp_cases, references):
    _piqp(benchmark, qp_cases, references, "sparse", dense=False, with_update=False)


def test_qp_piqp_dense_update_solve(benchmark, qp_cases, references):
    _piqp(benchmark, qp_cases, references, "condensed", dense=True, with_update=True)
