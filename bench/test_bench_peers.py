"""The generated QP solver against its peers on the same recorded closed-loop QPs, each
solver's own internal time and the time of its call from Python, accuracy against a tight
reference and failure counts.

Whole streams (one agent's QPs of one scenario, in order) are replayed, so that every
solver's warm or hot start acts as in closed loop. ``PEER_STREAMS`` takes one agent of each
scenario whose QPs cover every family (barycenter, deploying, joining, leaving, left).
"""

from __future__ import annotations

import numpy as np
import osqp
import piqp
import proxsuite
import pytest
import scipy.sparse as sp
from instances import inputs_and_slacks, scenario_qps
from peers import DAQP_CHANGED, DAQP_UPDATE, DaqpStream, LdpArrays, PeerUnavailable, daqp_library
from reference import PiqpSession, solve_piqp

from uavmpc import MpcSolver

#: Outgoing scenario agents 0 (barycenter) and 4 (leaving, left), incoming scenario agent 7
#: (joining); all three also deploy. 853 QPs.
PEER_STREAMS = (100, 104, 207)
#: Errors against the reference above this count as wrong answers.
WRONG = 1e-6
PROXQP_INF = 1e20
PROXQP_MAX_ITER = 1000
PROXQP_DEFAULTS_QPS = 60


class Stream:
    """The recorded QPs of ``PEER_STREAMS`` in order, in both standard forms."""

    def __init__(self) -> None:
        qps = scenario_qps()
        keep = np.isin(qps.stream, PEER_STREAMS)
        self.params = qps.params[keep]
        self.effectiveness = qps.effectiveness[keep]
        self.stream = qps.stream[keep]
        self.family = qps.family[keep]
        solver = MpcSolver()
        self.condensed = [solver.qp_data_packed(p, "condensed") for p in self.params]
        self.sparse = [solver.qp_data_packed(p, "sparse") for p in self.params]
        self.ldp = [LdpArrays.from_qp(d) for d in self.condensed]
        # the tight reference: PIQP on the sparse form (see test_bench_qp.references)
        self.reference = np.array(
            [inputs_and_slacks(solve_piqp(d)[1], "sparse") for d in self.sparse]
        )

    def __len__(self) -> int:
        return len(self.params)


@pytest.fixture(scope="module")
def stream():
    return Stream()


def _percentiles(us) -> dict:
    us = np.asarray(us, dtype=float)
    return {
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
    }


def _replay(benchmark, stream: Stream, make, call, result, count: int | None = None, **info):
    """Replay the first ``count`` QPs (default all) in order with one solver per stream
    (``make(k)`` sets one up on the stream's first QP ``k``, untimed), timing
    ``call(solver, k)`` from Python (one round each, no warm-up: the order is the closed
    loop's). ``result(out)`` of the call's output gives ``(solved, [v, s], internal
    seconds)``: the solver's own time."""
    count = len(stream) if count is None else count
    solvers = {}
    for k, s in enumerate(stream.stream[:count]):
        if s not in solvers:
            solvers[s] = make(k)
    out = []
    index = iter(range(count))

    def step():
        k = next(index)
        out.append(call(solvers[stream.stream[k]], k))

    benchmark.group = "peers"
    benchmark.pedantic(step, rounds=count, iterations=1)
    res = [result(o) for o in out]
    solved = np.array([r[0] for r in res])
    ref = stream.reference[:count]
    err = np.array([np.max(np.abs(r[1] - z)) for r, z in zip(res, ref, strict=True)])
    internal = np.array([r[2] for r in res]) * 1e6
    benchmark.extra_info.update(
        instances=count,
        internal=_percentiles(internal),
        failed=int(np.sum(~solved)),
        wrong=int(np.sum(solved & (err > WRONG))),
        max_err=f"{np.max(err[solved]) if solved.any() else np.nan:.1e}",
        **info,
    )
    return out, internal, solvers


def test_peer_generated(benchmark, stream):
    """The generated solver (``MpcSolver.solve_packed``); internal: inside uavmpc_qp_solve."""

    def result(out):
        sol, k = out
        z = np.concatenate([(sol.inputs * stream.effectiveness[k]).ravel(), sol.slacks])
        return sol.ok, z, sol.solve_time

    _, internal, _ = _replay(
        benchmark,
        stream,
        lambda k: MpcSolver(),
        lambda solver, k: (solver.solve_packed(stream.params[k], stream.effectiveness[k]), k),
        result,
    )
    benchmark.extra_info["internal_by_family"] = {
        f: _percentiles(internal[stream.family == f]) for f in sorted(set(stream.family))
    }


def _daqp(benchmark, stream: Stream, wiring: int):
    try:
        lib = daqp_library()
    except PeerUnavailable as e:
        pytest.skip(str(e))

    def call(solver, k):
        return (*solver.step(stream.ldp[k], wiring), solver.x.copy())

    out, _, solvers = _replay(
        benchmark,
        stream,
        lambda k: DaqpStream(lib, stream.ldp[k]),
        call,
        lambda o: (o[0] > 0, o[5], o[1] + o[2]),
    )
    benchmark.extra_info.update(
        daqp_solve_alone=_percentiles([o[2] * 1e6 for o in out]),
        iterations_median=float(np.median([o[3] for o in out])),
        iterations_max=int(np.max([o[3] for o in out])),
    )
    if wiring == DAQP_CHANGED:
        benchmark.extra_info["changed_rows_median"] = float(np.median([o[4] for o in out]))
    for solver in solvers.values():
        solver.close()


def test_peer_generated_and_daqp_in_turn(benchmark, stream):
    """The generated solver and DAQP hot-started in both wirings (``daqp_update_ldp`` +
    ``daqp_solve``, whose solve alone is timed too, and only the changed rows of M), each
    replaying the whole stream (one solver per agent's stream, made anew each round), in
    rotated rounds: each QP's time is its least over the rounds (noise only adds), as
    bench/qp_ab.py takes it. The machine's drift over minutes (20-30 % here) then falls on
    all alike, which the separate runs above cannot give, and no solver runs between
    another's solves (which would evict its caches). The targets take their ratios here."""
    try:
        lib = daqp_library()
    except PeerUnavailable as e:
        pytest.skip(str(e))
    rounds, n = 6, len(stream)
    # per round and QP: generated; DAQP solve alone, update + solve; changed rows, both
    times = np.zeros((4, rounds, n))

    def generated(r: int) -> None:
        solvers: dict[int, MpcSolver] = {}
        for k, s in enumerate(stream.stream):
            if s not in solvers:
                solvers[s] = MpcSolver()
            sol = solvers[s].solve_packed(stream.params[k], stream.effectiveness[k])
            assert sol.ok, k
            times[0, r, k] = sol.solve_time

    def daqp(wiring: int):
        def replay(r: int) -> None:
            solvers: dict[int, DaqpStream] = {}
            for k, s in enumerate(stream.stream):
                if s not in solvers:
                    solvers[s] = DaqpStream(lib, stream.ldp[k])
                flag, update, solve, *_ = solvers[s].step(stream.ldp[k], wiring)
                assert flag > 0, k
                if wiring == DAQP_UPDATE:
                    times[1, r, k], times[2, r, k] = solve, update + solve
                else:
                    times[3, r, k] = update + solve
            for d in solvers.values():
                d.close()

        return replay

    replays = [generated, daqp(DAQP_UPDATE), daqp(DAQP_CHANGED)]

    def rotated() -> None:
        for r in range(rounds):
            for j in range(3):
                replays[(r + j) % 3](r)

    benchmark.group = "peers"
    benchmark.pedantic(rotated, rounds=1, iterations=1)
    gen, alone, update, changed = (_percentiles(times[j].min(axis=0) * 1e6) for j in range(4))
    best = min(update["median_us"], changed["median_us"])
    benchmark.extra_info.update(
        instances=n,
        rounds=rounds,
        generated=gen,
        daqp_solve_alone=alone,
        daqp_update_solve=update,
        daqp_changed_rows=changed,
        ratio=round(gen["median_us"] / alone["median_us"], 3),
        ratio_best=round(gen["median_us"] / best, 3),
    )


def test_peer_daqp_update_solve(benchmark, stream):
    """DAQP's public API, hot-started: ``daqp_update_ldp(M|v|d)`` + ``daqp_solve``."""
    _daqp(benchmark, stream, DAQP_UPDATE)


def test_peer_daqp_changed_rows(benchmark, stream):
    """DAQP, hot-started, only the changed rows of M = A R^-1 recomputed (harness)."""
    _daqp(benchmark, stream, DAQP_CHANGED)


def _piqp(benchmark, stream: Stream, dense: bool):
    form = "condensed" if dense else "sparse"
    data = stream.condensed if dense else stream.sparse

    def make(k):
        session = PiqpSession(data[k], dense=dense)
        session.solver.settings.compute_timings = True
        return session

    def call(session, k):
        session.update(data[k])
        x = session.solve()
        info = session.solver.result.info
        return info.status == piqp.PIQP_SOLVED, x, info.run_time, info.solve_time

    out, _, _ = _replay(
        benchmark,
        stream,
        make,
        call,
        lambda o: (o[0], inputs_and_slacks(o[1], form), o[2]),
        settings="eps_abs 1e-9, eps_rel 1e-10 (tests/reference.py)",
    )
    benchmark.extra_info["solve_time_alone"] = _percentiles([o[3] * 1e6 for o in out])


def test_peer_piqp_dense(benchmark, stream):
    _piqp(benchmark, stream, dense=True)


def test_peer_piqp_sparse(benchmark, stream):
    _piqp(benchmark, stream, dense=False)


#: OSQP: its defaults (eps 1e-3) are far from 1e-6 accuracy; tuned once: eps 1e-6, more
#: iterations, polishing.
OSQP_SETTINGS = {
    "defaults": {},
    "tuned": {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iter": 20000, "polishing": True},
}


@pytest.mark.parametrize("settings", sorted(OSQP_SETTINGS))
def test_peer_osqp(benchmark, stream, settings):
    """OSQP on the sparse form (its natural form), warm-started from the previous solution."""
    data = stream.sparse
    pattern = data[0].A.indices

    def make(k):
        d, solver = data[k], osqp.OSQP()
        P = sp.triu(d.P, format="csc")
        solver.setup(
            P, d.q, d.A, d.l, d.u, verbose=False, warm_starting=True, **OSQP_SETTINGS[settings]
        )
        return solver

    def call(solver, k):
        d = data[k]
        solver.update(q=d.q, l=d.l, u=d.u, Ax=d.A.data)
        return solver.solve()

    if any(not np.array_equal(d.A.indices, pattern) for d in data):
        raise ValueError("the sparse form's pattern changed between QPs")
    _replay(
        benchmark,
        stream,
        make,
        call,
        lambda r: (r.info.status == "solved", inputs_and_slacks(r.x, "sparse"), r.info.run_time),
        settings=settings,
        **OSQP_SETTINGS[settings],
    )


#: ProxQP: its defaults call feasible QPs primal infeasible; tuned once: tighter eps and
#: a much stricter infeasibility test. Both capped at PROXQP_MAX_ITER (outer) iterations;
#: QPs that reach it count as failed. With its defaults ProxQP takes about 0.5 s per QP here
#: (minutes for all), so they run on the first PROXQP_DEFAULTS_QPS QPs only.
PROXQP_SETTINGS = {
    "defaults": {"max_iter": PROXQP_MAX_ITER},
    "tuned": {
        "eps_abs": 1e-7,
        "eps_rel": 0.0,
        "eps_primal_inf": 1e-12,
        "max_iter": PROXQP_MAX_ITER,
    },
}


@pytest.mark.parametrize("settings", sorted(PROXQP_SETTINGS))
def test_peer_proxqp_dense(benchmark, stream, settings):
    """ProxQP (proxsuite, dense backend) on the condensed form, warm-started with the
    previous result."""
    data = stream.condensed
    C = [d.A.toarray() for d in data]
    lu = [tuple(np.clip(b, -PROXQP_INF, PROXQP_INF) for b in (d.l, d.u)) for d in data]
    solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED

    def make(k):
        d = data[k]
        qp = proxsuite.proxqp.dense.QP(d.A.shape[1], 0, d.A.shape[0])
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.settings.compute_timings = True
        qp.settings.verbose = False
        for key, value in PROXQP_SETTINGS[settings].items():
            setattr(qp.settings, key, value)
        qp.init(d.P.toarray(), d.q, None, None, C[k], *lu[k])
        return qp

    def call(qp, k):
        qp.update(g=data[k].q, C=C[k], l=lu[k][0], u=lu[k][1])
        qp.solve()
        info = qp.results.info
        # run_time: the update (ProxQP's "setup") and the solve, in microseconds
        return info.status == solved, np.array(qp.results.x), info.run_time * 1e-6, info.iter

    out, _, _ = _replay(
        benchmark,
        stream,
        make,
        call,
        lambda o: o[:3],
        count=PROXQP_DEFAULTS_QPS if settings == "defaults" else None,
        settings=settings,
        **PROXQP_SETTINGS[settings],
    )
    benchmark.extra_info["iterations_max"] = int(max(o[3] for o in out))
