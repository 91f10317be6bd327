"""Independent reference solvers for the generated QP and LP (PIQP, scipy HiGHS)."""

from __future__ import annotations

import numpy as np
import piqp
import scipy.sparse as sp

from uavmpc.forms import QpData


def piqp_problem(data: QpData, keep_disabled: bool = False) -> dict[str, object]:
    """Split ``l <= Az <= u`` into PIQP's equalities ``Ax = b`` and ``h_l <= Gx <= h_u``.

    Disabled (padded) rows, with both bounds infinite, are dropped, or with ``keep_disabled``
    kept as ``-1 <= 0 x <= 1`` (so that the rows, and PIQP's ``update``, stay the same for
    every instance)."""
    eq = data.l == data.u
    off = ~(np.isfinite(data.l) | np.isfinite(data.u))
    ineq = ~eq & (keep_disabled | ~off)
    A = sp.csr_matrix(data.A)
    G = sp.csr_matrix(A[ineq])
    h_l, h_u = data.l[ineq].copy(), data.u[ineq].copy()
    for r in np.flatnonzero(off[ineq]):
        G.data[G.indptr[r] : G.indptr[r + 1]] = 0.0
        h_l[r], h_u[r] = -1.0, 1.0
    return {
        "P": sp.csc_matrix(data.P),
        "c": data.q,
        "A": sp.csc_matrix(A[eq]),
        "b": data.l[eq],
        "G": sp.csc_matrix(G),
        "h_l": np.where(np.isfinite(h_l), h_l, -np.inf),
        "h_u": np.where(np.isfinite(h_u), h_u, np.inf),
    }


def solve_piqp(data: QpData, dense: bool = False):
    """Solve with PIQP at tight tolerance, loosening the relative one only if PIQP cannot
    reach it; returns (status, x, objective)."""
    prob = piqp_problem(data)
    if dense:
        prob = {k: (v.toarray() if sp.issparse(v) else v) for k, v in prob.items()}
    for eps_rel in (1e-11, 1e-10, 1e-9):
        solver = piqp.DenseSolver() if dense else piqp.SparseSolver()
        solver.settings.eps_abs = 1e-9
        solver.settings.eps_rel = eps_rel
        solver.settings.max_iter = 5000  # the 1e8 attitude weight can need ~1100 steps
        solver.settings.preconditioner_iter = 20  # the default 10 stalls on large slack costs
        solver.settings.preconditioner_scale_cost = True
        solver.setup(**prob)
        status = solver.solve()
        if status != piqp.PIQP_MAX_ITER_REACHED:
            break
    x = np.array(solver.result.x)
    return status, x, objective(data, x)


def objective(data: QpData, x: np.ndarray) -> float:
    return 0.5 * x @ (data.P @ x) + data.q @ x + data.offset


def max_violation(data: QpData, x: np.ndarray) -> float:
    Ax = data.A @ x
    return float(max(np.max(Ax - data.u), np.max(data.l - Ax)))


def assert_matches(
    data: QpData, z: np.ndarray, ref: np.ndarray, what: str, atol: float = 1e-5
) -> bool:
    """``z`` solves ``data`` if it is feasible and either no worse than the reference
    solution (the optimum is unique, P > 0, so then the reference is the less accurate of
    the two) or within ``atol`` of it with an objective within 1e-6 relative. Returns True
    when ``z`` is farther than ``atol`` from a less accurate reference."""
    obj, obj_ref = objective(data, z), objective(data, ref)
    assert max_violation(data, z) <= 1e-8, f"{what}: infeasible by {max_violation(data, z)}"
    distance = np.max(np.abs(z - ref))
    if obj <= obj_ref + 1e-12 * abs(obj_ref):
        return bool(distance > atol)
    assert abs(obj - obj_ref) <= 1e-6 * max(1.0, abs(obj_ref)), (
        f"{what}: objective {obj} vs {obj_ref}"
    )
    assert distance <= atol, f"{what}: |z - ref| = {distance}"
    return False


class PiqpSession:
    """PIQP set up once on the first instance, then ``update`` + ``solve`` per instance,
    as one would run it in a control loop (the matrices' patterns stay fixed)."""

    def __init__(self, data: QpData, dense: bool = False) -> None:
        self.dense = dense
        self.solver = piqp.DenseSolver() if dense else piqp.SparseSolver()
        self.solver.settings.eps_abs = 1e-9
        self.solver.settings.eps_rel = 1e-10
        self.solver.settings.preconditioner_iter = 20
        self.solver.setup(**self._problem(data))

    def _problem(self, data: QpData) -> dict[str, object]:
        prob = piqp_problem(data, keep_disabled=True)
        if self.dense:
            prob = {k: (v.toarray() if sp.issparse(v) else v) for k, v in prob.items()}
        return prob

    def update(self, data: QpData) -> None:
        prob = self._problem(data)
        del prob["P"]  # constant
        self.solver.update(**prob)

    def solve(self) -> np.ndarray:
        self.solver.solve()
        return np.array(self.solver.result.x)
