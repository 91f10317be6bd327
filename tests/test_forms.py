"""``qp_data`` (assembled numerically from tables and the row kernel) against the same
standard forms differentiated symbolically by CasADi and evaluated without any of our C."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from qp_cases import FAMILIES, instance
from uavmpc_codegen.problem import QpProblem

from uavmpc import MpcSolver, load_library
from uavmpc.forms import FORMS

#: relative to the largest entry of each output (the condensed Hessian spans 1e4..1e9)
RTOL = 1e-12


@pytest.fixture(scope="module", params=["paper", "flight"])
def solver(request) -> MpcSolver:
    return MpcSolver(load_library(design=request.param))


def _flight_instance(design, rng, x0, x_obj, kw):
    """The flight design's states around a paper instance: rotors lagging, a wind, a weight
    unlike the model's."""
    eta = kw.get("effectiveness", np.ones(4))
    d = rng.uniform(-1.0, 1.0, 3)
    rotors = eta * rng.uniform(-design.input_bound, design.input_bound, 4)
    kw = {**kw, "u_obj": design.objective_input(d) / eta}  # the thrust that cancels d[2]
    return design.prediction_state(x0, rotors, d), design.objective(x_obj, d), kw


@pytest.fixture(scope="module")
def symbolic(solver: MpcSolver) -> dict[str, ca.Function]:
    """Each form as ``p -> (P, q, A, l, u, offset)`` by CasADi's own differentiation."""
    pb = QpProblem(solver.design)
    functions = {}
    for form in (pb.sparse_form(), pb.condensed_form()):
        w, J = form.w, form.cost
        zero = ca.DM.zeros(w.shape)
        g = ca.vertcat(form.equalities, pb.row_values(form.basis))
        g0 = ca.substitute(g, w, zero)
        n_eq = form.equalities.shape[0]
        lo = ca.vertcat(ca.DM.zeros(n_eq), pb.row_lo) - g0
        hi = ca.vertcat(ca.DM.zeros(n_eq), pb.row_hi) - g0
        outputs = [
            ca.hessian(J, w)[0],
            ca.substitute(ca.gradient(J, w), w, zero),
            ca.jacobian(g, w),
            lo,
            hi,
            ca.substitute(J, w, zero),
        ]
        functions[form.name] = ca.Function(form.name, [pb.p], outputs)
    return functions


def _assert_close(actual: np.ndarray, expected: np.ndarray, what: str) -> None:
    actual, expected = np.atleast_1d(actual), np.atleast_1d(expected)
    finite = np.isfinite(expected)
    np.testing.assert_array_equal(actual[~finite], expected[~finite], err_msg=what)
    scale = np.abs(expected[finite]).max(initial=1.0)
    np.testing.assert_allclose(
        actual[finite], expected[finite], rtol=0, atol=RTOL * scale, err_msg=what
    )


@pytest.mark.parametrize("form", FORMS)
def test_assembled_forms_equal_casadi_differentiation(
    solver: MpcSolver, symbolic: dict[str, ca.Function], form: str
) -> None:
    rng = np.random.default_rng(7)
    for k in range(40):
        x0, x_obj, kw = instance(FAMILIES[k % len(FAMILIES)], rng, solver.design)
        if solver.design.nx > len(x0):
            x0, x_obj, kw = _flight_instance(solver.design, rng, x0, x_obj, kw)
        p = solver.pack(x0, x_obj, soft=bool(k % 3), **kw)
        data = solver.qp_data_packed(p, form)
        P, q, A, lo, hi, offset = symbolic[form](p)
        for name, value, ref in (("P", data.P, P), ("A", data.A, A)):
            ref = ref.sparse()
            assert value.nnz == ref.nnz, f"{form} {name}: pattern differs"
            np.testing.assert_array_equal(value.indices, ref.indices)
            _assert_close(value.toarray(), ref.toarray(), f"{form} #{k} {name}")
        for name, value, ref in (("q", data.q, q), ("l", data.l, lo), ("u", data.u, hi)):
            _assert_close(value, np.array(ref).ravel(), f"{form} #{k} {name}")
        _assert_close(np.array(data.offset), np.array(offset).ravel(), f"{form} #{k} offset")
