"""The generated Chebyshev LP (21) against PIQP (dense) and scipy's HiGHS, on every Voronoi
cell of closed-loop runs of the three scenarios."""

from __future__ import annotations

import ctypes
import itertools
import time

import numpy as np
import piqp
import pytest
from instances import scenario_cells
from peers import PeerUnavailable, lp_timing_library
from scipy.optimize import linprog

from uavmpc import load_library, solve_chebyshev
from uavmpc.solvers import chebyshev_centers

_dbl = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def cells():
    return scenario_cells()


@pytest.fixture(scope="module")
def lp_cases(cells):
    H, theta, nfaces = cells
    return [
        (np.ascontiguousarray(H[i, :k]), np.ascontiguousarray(theta[i, :k]))
        for i, k in enumerate(nfaces)
    ]


@pytest.fixture(scope="module")
def highs_centers(lp_cases):
    """Reference centers and radii (HiGHS)."""
    out = []
    for H, t in lp_cases:
        res = linprog(
            [0, 0, -1],
            A_ub=_lp_rows(H),
            b_ub=t,
            bounds=[(None, None)] * 2 + [(0, None)],
            method="highs",
        )
        out.append(res.x)
    return np.array(out)


def _lp_rows(H):
    return np.column_stack([H, np.linalg.norm(H, axis=1)])


def _radius_error(radii: np.ndarray, ref: np.ndarray) -> str:
    """Largest radius error against HiGHS (the center need not be unique; the radius is)."""
    return f"{np.max(np.abs(radii - ref[:, 2])):.1e}"


def test_lp_generated_ctypes_raw(benchmark, lp_cases, highs_centers):
    """The C function through ctypes with prepared pointers: the solver plus ~1 us of ctypes."""
    fn = load_library().lib.uavmpc_chebyshev_center
    center, radius, iters = np.zeros(2), ctypes.c_double(), ctypes.c_int()
    args = [
        (
            H.ctypes.data_as(_dbl),
            t.ctypes.data_as(_dbl),
            len(t),
            center.ctypes.data_as(_dbl),
            ctypes.byref(radius),
            ctypes.byref(iters),
        )
        for H, t in lp_cases
    ]
    cycle = itertools.cycle(args)
    benchmark.group = "lp"
    benchmark.pedantic(lambda: fn(*next(cycle)), rounds=len(args), warmup_rounds=100)
    radii = np.array([solve_chebyshev(H, t).radius for H, t in lp_cases])
    benchmark.extra_info.update(instances=len(args), max_err=_radius_error(radii, highs_centers))


def test_lp_generated_inside_c(benchmark, cells, highs_centers):
    """The C function timed inside C, one LP at a time (``bench/lp_timing.c``): every cell
    once per round; the row is the mean per LP, ``inside_c`` the distribution per LP."""
    try:
        timing = lp_timing_library()
    except PeerUnavailable as e:
        pytest.skip(str(e))
    H, theta, nfaces = (np.ascontiguousarray(a) for a in cells)
    nfaces = nfaces.astype(np.intc)
    n, t, radii = len(nfaces), np.zeros(len(nfaces)), np.zeros(len(nfaces))
    fn = ctypes.cast(load_library().lib.uavmpc_chebyshev_center, ctypes.c_void_p)
    args = (fn, n, H.shape[1], *(a.ctypes.data_as(_dbl) for a in (H, theta)))
    args += (nfaces.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), _ptr(t), _ptr(radii))
    per_round = []

    def solve_all():
        failed = timing.time_lps(*args)
        per_round.append(t.copy())
        return failed

    benchmark.group = "lp"
    benchmark.pedantic(solve_all, rounds=5, warmup_rounds=1)
    us = np.concatenate(per_round) * 1e6
    benchmark.extra_info.update(
        divide_by=n,
        inside_c={
            "median_us": round(float(np.median(us)), 3),
            "p99_us": round(float(np.percentile(us, 99)), 3),
        },
        max_err=_radius_error(radii, highs_centers),
    )


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_dbl)


def test_lp_generated_batch(benchmark, cells, highs_centers):
    """All cells of one sampling step in one call (``chebyshev_centers``), timed per LP."""
    H, theta, nfaces = cells
    per_call = 10
    chunks = [slice(a, a + per_call) for a in range(0, len(nfaces), per_call)]
    cycle = itertools.cycle(chunks)

    def solve():
        s = next(cycle)
        return chebyshev_centers(H[s], theta[s], nfaces[s])

    benchmark.group = "lp"
    benchmark.pedantic(solve, rounds=len(chunks), warmup_rounds=20)
    _, radii, _ = chebyshev_centers(H, theta, nfaces)
    benchmark.extra_info.update(divide_by=per_call, max_err=_radius_error(radii, highs_centers))


def test_lp_python_api_and_raw_in_turn(benchmark, lp_cases):
    """``solve_chebyshev`` and the raw ctypes call in turn, LP by LP, each timed from Python
    by ``perf_counter_ns`` (the same timer overhead on both): the machine's drift over the
    minutes between the separate runs falls on both alike. The target takes this ratio."""
    fn = load_library().lib.uavmpc_chebyshev_center
    center, radius, iters = np.zeros(2), ctypes.c_double(), ctypes.c_int()
    out = (center.ctypes.data_as(_dbl), ctypes.byref(radius), ctypes.byref(iters))
    raw_args = [(H.ctypes.data_as(_dbl), t.ctypes.data_as(_dbl), len(t), *out) for H, t in lp_cases]
    clock = time.perf_counter_ns
    times = np.zeros((2, len(lp_cases)))

    def in_turn() -> None:
        for k, ((H, t), args) in enumerate(zip(lp_cases, raw_args, strict=True)):
            t0 = clock()
            fn(*args)
            t1 = clock()
            solve_chebyshev(H, t)
            times[:, k] = t1 - t0, clock() - t1

    benchmark.group = "lp"
    in_turn()  # warm-up
    benchmark.pedantic(in_turn, rounds=1, iterations=1)
    raw, api = (float(np.median(times[j])) / 1e3 for j in (0, 1))
    benchmark.extra_info.update(
        instances=len(lp_cases),
        raw_us=round(raw, 2),
        api_us=round(api, 2),
        ratio=round(api / raw, 2),
    )


def test_lp_generated_python_api(benchmark, lp_cases):
    cycle = itertools.cycle(lp_cases)
    benchmark.group = "lp"
    benchmark.pedantic(
        lambda: solve_chebyshev(*next(cycle)), rounds=len(lp_cases) // 2, warmup_rounds=100
    )


def _piqp_radius(solver, H: np.ndarray, t: np.ndarray) -> float:
    G = _lp_rows(H)
    solver.setup(
        np.zeros((3, 3)), np.array([0.0, 0, -1]), G=G, h_u=t, x_l=np.array([-np.inf, -np.inf, 0])
    )
    solver.solve()
    return solver.result.x[2]


def test_lp_piqp_dense(benchmark, lp_cases, highs_centers):
    solver = piqp.DenseSolver()
    cycle = itertools.cycle(lp_cases)
    benchmark.group = "lp"
    benchmark.extra_info["reference"] = True
    benchmark.pedantic(
        lambda: _piqp_radius(solver, *next(cycle)), rounds=len(lp_cases) // 4, warmup_rounds=20
    )
    sample = list(range(0, len(lp_cases), 10))
    radii = np.array([_piqp_radius(solver, *lp_cases[i]) for i in sample])
    benchmark.extra_info.update(max_err=_radius_error(radii, highs_centers[sample]))


def test_lp_scipy_highs(benchmark, lp_cases):
    cycle = itertools.cycle(lp_cases)

    def solve():
        H, t = next(cycle)
        linprog(
            [0, 0, -1],
            A_ub=_lp_rows(H),
            b_ub=t,
            bounds=[(None, None)] * 2 + [(0, None)],
            method="highs",
        )

    benchmark.group = "lp"
    benchmark.extra_info["reference"] = True
    benchmark.pedantic(solve, rounds=300, warmup_rounds=10)
