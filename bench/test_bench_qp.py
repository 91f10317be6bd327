"""The generated MPC QP solver against PIQP on the identical QPs (``MpcSolver.qp_data``),
on every QP the agents solved in closed-loop runs of the three scenarios, replayed in order
with one solver per agent, so that warm starts act as in control."""

from __future__ import annotations

import itertools

import numpy as np
import piqp
import pytest
from instances import inputs_and_slacks, scenario_qps, scenario_replay_qps
from reference import PiqpSession, solve_piqp

from uavmpc import MpcSolver, mcu
from uavmpc._build import generated_dir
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


#: runs of the C replay for the solver's own tail (each QP's least time over them)
TAIL_ROUNDS = 5


def test_qp_replay_tail(benchmark, tmp_path):
    """The solver's own tail: every recorded QP replayed in order by the C replay
    (``mcu/replay.c``: one hot-started workspace per stream, built with the library's
    flags), TAIL_ROUNDS times. The solve is deterministic, so a QP's least time over the
    rounds is its cost and the rest is the machine's noise (preemption, a Python harness
    evicting the caches between calls); the tail targets take these."""
    inst, family = scenario_replay_qps()
    prog = mcu.build(mcu.host_target("gcc", optimized=True), tmp_path, generated_dir())
    runs: list[mcu.ReplayResult] = []

    def replay_rounds() -> None:
        runs.extend(mcu.run(prog, inst, timeout=600) for _ in range(TAIL_ROUNDS))

    benchmark.group = "qp-tail"
    benchmark.pedantic(replay_rounds, rounds=1, iterations=1)
    us = np.min([r.qp["ticks"] for r in runs], axis=0) / 1e3
    changes = runs[0].qp["iterations"]
    deterministic = all(np.array_equal(r.qp["z"], runs[0].qp["z"]) for r in runs)
    benchmark.extra_info.update(
        qps=len(us),
        rounds=TAIL_ROUNDS,
        deterministic=deterministic,
        failed=int((runs[0].qp["status"] != 0).sum()),
        all={**_percentiles(us), **_tail(us, changes, np.ones(len(us), bool))},
        fixed_us=round(float(np.median(us[changes == 0])), 2),
        us_per_change=round(float(np.polyfit(changes, us, 1)[0]), 2),
        by_family={
            f: {**_percentiles(us[family == f]), **_tail(us, changes, family == f)}
            for f in sorted(set(family))
        },
    )
