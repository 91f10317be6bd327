"""The generated Chebyshev LP (21) against PIQP (dense) and scipy's HiGHS on Voronoi cells."""

from __future__ import annotations

import ctypes
import itertools

import numpy as np
import piqp
from scipy.optimize import linprog

from uavmpc import load_library, solve_chebyshev

_dbl = ctypes.POINTER(ctypes.c_double)


def _lp_rows(H, theta):
    return np.column_stack([H, np.linalg.norm(H, axis=1)]), theta


def test_lp_generated_ctypes_raw(benchmark, lp_cases):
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
        for H, t in ((np.ascontiguousarray(H), np.ascontiguousarray(t)) for H, t in lp_cases)
    ]
    cycle = itertools.cycle(args)
    benchmark.group = "lp"
    benchmark.pedantic(lambda: fn(*next(cycle)), rounds=3 * len(args), warmup_rounds=100)


def test_lp_generated_python_api(benchmark, lp_cases):
    cycle = itertools.cycle(lp_cases)
    benchmark.group = "lp"
    benchmark.pedantic(
        lambda: solve_chebyshev(*next(cycle)), rounds=len(lp_cases), warmup_rounds=100
    )


def test_lp_piqp_dense(benchmark, lp_cases):
    solver = piqp.DenseSolver()
    cycle = itertools.cycle(lp_cases)

    def solve():
        G, h = _lp_rows(*next(cycle))
        solver.setup(
            np.zeros((3, 3)),
            np.array([0.0, 0, -1]),
            G=G,
            h_u=h,
            x_l=np.array([-np.inf, -np.inf, 0]),
        )
        solver.solve()

    benchmark.group = "lp"
    benchmark.pedantic(solve, rounds=len(lp_cases) // 2, warmup_rounds=20)


def test_lp_scipy_highs(benchmark, lp_cases):
    cycle = itertools.cycle(lp_cases)

    def solve():
        G, h = _lp_rows(*next(cycle))
        linprog(
            [0, 0, -1],
            A_ub=G,
            b_ub=h,
            bounds=[(None, None), (None, None), (0, None)],
            method="highs",
        )

    benchmark.group = "lp"
    benchmark.extra_info["reference"] = True
    benchmark.pedantic(solve, rounds=200, warmup_rounds=10)
