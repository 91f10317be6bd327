"""The generated MPC QP solver against PIQP on the identical problem (``qp_data``)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import piqp
import pytest
from qp_cases import FAMILIES, SQUARE, instance
from reference import assert_matches, objective, solve_piqp

from uavmpc import MpcSolver, QpStatus

N_PER_FAMILY = 250
ACTIVE_TOL = 1e-7
#: groups that must be active somewhere in each family (so the test exercises them)
EXPECTED_ACTIVE = {
    "deploy": (
        "inputs",
        "state_upper",
        "state_lower",
        "state_attitude_upper",
        "state_velocity_upper",
        "workspace",
        "terminal_cell",
    ),
    "barycenter": ("inputs", "state_upper", "state_lower", "workspace", "terminal_cell"),
    "outgoing": ("inputs", "state_upper", "state_lower"),
    "incoming": ("inputs", "state_upper", "state_lower"),
}


@pytest.fixture(scope="module")
def solver() -> MpcSolver:
    return MpcSolver()


def _active_groups(solver: MpcSolver, data, x: np.ndarray) -> set[str]:
    Ax = data.A @ x
    tight = (np.abs(Ax - data.u) <= ACTIVE_TOL * (1 + np.abs(data.u))) | (
        np.abs(Ax - data.l) <= ACTIVE_TOL * (1 + np.abs(data.l))
    )
    groups = solver.library.manifest["row_groups"]
    active = {g["name"] for g in groups if tight[g["start"] : g["start"] + g["count"]].any()}
    # "state_attitude_upper" also counts as "state_upper", and so on
    return active | {n.replace("_attitude", "").replace("_velocity", "") for n in active}


@pytest.mark.parametrize("family", FAMILIES)
def test_soft_qp_matches_piqp(solver: MpcSolver, family: str) -> None:
    rng = np.random.default_rng(FAMILIES.index(family))
    active: Counter[str] = Counter()
    reference_less_accurate = 0
    for k in range(N_PER_FAMILY):
        x0, x_obj, kw = instance(family, rng, solver.design)
        sol = solver.solve(x0, x_obj, **kw)
        data = solver.qp_data(x0, x_obj, form="condensed", **kw)
        status, x, obj = solve_piqp(data)
        assert status == piqp.PIQP_SOLVED, f"{family} #{k}: reference failed"
        assert sol.status == QpStatus.OPTIMAL, f"{family} #{k}: {sol.status!r}"
        eta = kw.get("effectiveness", np.ones(4))
        z = np.concatenate([(sol.inputs * eta).ravel(), sol.slacks])
        reference_less_accurate += assert_matches(data, z, x, f"{family} #{k}")
        active.update(_active_groups(solver, data, x))
    assert reference_less_accurate <= 0.02 * N_PER_FAMILY
    for group in EXPECTED_ACTIVE[family]:
        assert active[group] >= 0.05 * N_PER_FAMILY, f"{family}: {group} active in {active[group]}"


def test_sparse_form_is_the_same_problem(solver: MpcSolver) -> None:
    rng = np.random.default_rng(10)
    for k in range(60):
        x0, x_obj, kw = instance(FAMILIES[k % 4], rng, solver.design)
        sol = solver.solve(x0, x_obj, **kw)
        data = solver.qp_data(x0, x_obj, form="sparse", **kw)
        status, w, obj = solve_piqp(data)
        assert status == piqp.PIQP_SOLVED
        N = solver.horizon
        v = w[: 16 * N].reshape(N, 16)[:, :4]  # w = [v_0, x_1, v_1, x_2, ...]
        states = w[: 16 * N].reshape(N, 16)[:, 4:]
        eta = kw.get("effectiveness", np.ones(4))
        np.testing.assert_allclose(sol.inputs * eta, v, atol=1e-5, err_msg=f"#{k}")
        np.testing.assert_allclose(sol.states, states, atol=1e-4, err_msg=f"#{k}")
        cond = solver.qp_data(x0, x_obj, form="condensed", **kw)
        z = np.concatenate([(sol.inputs * eta).ravel(), sol.slacks])
        assert objective(cond, z) == pytest.approx(obj, rel=1e-6)


def test_hard_qp_status_and_solution_match_piqp(solver: MpcSolver) -> None:
    rng = np.random.default_rng(20)
    outcomes: Counter[str] = Counter()
    for k in range(300):
        x0, x_obj, kw = instance(FAMILIES[k % 4], rng, solver.design)
        sol = solver.solve(x0, x_obj, soft=False, **kw)
        data = solver.qp_data(x0, x_obj, form="condensed", soft=False, **kw)
        status, x, _ = solve_piqp(data)
        if status == piqp.PIQP_PRIMAL_INFEASIBLE:
            assert sol.status == QpStatus.INFEASIBLE, f"#{k}: {sol.status!r}"
            assert np.all(np.isnan(sol.u)), "a failed solve must not return an input"
            outcomes["infeasible"] += 1
            continue
        assert status == piqp.PIQP_SOLVED and sol.ok, f"#{k}: {sol.status!r}"
        eta = kw.get("effectiveness", np.ones(4))
        z = np.concatenate([(sol.inputs * eta).ravel(), sol.slacks])
        outcomes["reference less accurate"] += assert_matches(data, z, x, f"hard #{k}")
        soft = solver.solve(x0, x_obj, soft=True, **kw)  # exact penalty: same solution
        np.testing.assert_allclose(soft.inputs, sol.inputs, atol=1e-7)
        assert np.all(soft.slacks <= 1e-9)
        outcomes["feasible"] += 1
    assert outcomes["infeasible"] >= 30 and outcomes["feasible"] >= 30, outcomes
    assert outcomes["reference less accurate"] <= 0.05 * outcomes["feasible"], outcomes


def test_warm_start_does_not_change_the_answer(solver: MpcSolver) -> None:
    rng = np.random.default_rng(30)
    args = [instance(f, rng, solver.design) for f in FAMILIES * 5]
    first = [solver.solve(x0, xo, **kw).inputs for x0, xo, kw in args]
    cold = MpcSolver()
    for (x0, xo, kw), ref in zip(args, first, strict=True):
        cold.reset()
        np.testing.assert_allclose(cold.solve(x0, xo, **kw).inputs, ref, atol=1e-9)


def test_predicted_states_follow_the_linear_model(solver: MpcSolver) -> None:
    rng = np.random.default_rng(40)
    x0, x_obj, kw = instance("deploy", rng, solver.design)
    sol = solver.solve(x0, x_obj, **kw)
    x = x0
    for l in range(solver.horizon):
        x = solver.F @ x + solver.G @ sol.inputs[l]
        np.testing.assert_allclose(sol.states[l], x, atol=1e-10)


def test_failed_solve_reports_status_not_an_answer(solver: MpcSolver) -> None:
    p = solver.pack(np.zeros(12), np.zeros(12), workspace=SQUARE)
    p[0] = np.nan
    sol = solver.solve_packed(p)
    assert sol.status == QpStatus.INVALID and not sol.ok
    assert np.all(np.isnan(sol.inputs))
    # the next valid solve still works (the failed working set was dropped)
    assert solver.solve(np.zeros(12), np.zeros(12), workspace=SQUARE).ok


def test_solve_packed_copies_its_input_and_refuses_a_wrong_length(solver: MpcSolver) -> None:
    """solve_packed reads a copy of p (the caller's array is neither kept nor changed, and
    the parameters last filled stay the solver's), and a p of another length is refused
    instead of being read past its end."""
    p = solver.pack(np.r_[1.0, -2.0, np.zeros(10)], np.zeros(12), workspace=SQUARE)
    filled = solver.solve_filled()
    other = solver.pack(np.r_[-1.0, 2.0, np.zeros(10)], np.zeros(12), workspace=SQUARE)
    solver.pack(np.r_[1.0, -2.0, np.zeros(10)], np.zeros(12), workspace=SQUARE)
    kept = other.copy()
    assert solver.solve_packed(other).ok
    np.testing.assert_array_equal(other, kept)
    again = solver.solve_filled()  # still the parameters of p, not of other
    np.testing.assert_allclose(again.inputs, filled.inputs, atol=1e-9)
    np.testing.assert_array_equal(
        solver.pack(np.r_[1.0, -2.0, np.zeros(10)], np.zeros(12), workspace=SQUARE), p
    )
    with pytest.raises(ValueError):
        solver.solve_packed(p[:-1])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"lam": 1.0}, "0 <= lam < 1"),
        ({"cell": (np.zeros((17, 2)), np.ones(17)), "cell_center": np.zeros(2)}, "--max-faces 17"),
        ({"workspace": (np.zeros((9, 2)), np.ones(9))}, "--max-workspace-edges 9"),
        ({"cell": SQUARE}, "cell_center"),
        ({"effectiveness": np.array([0.0, 1, 1, 1])}, "effectiveness"),
        ({"u_bounds": (np.ones(4), -np.ones(4))}, "lo <= hi"),
        ({"u_prev": np.zeros(3)}, "u_prev"),
    ],
)
def test_bad_arguments_get_named_errors(solver: MpcSolver, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        solver.solve(np.zeros(12), np.zeros(12), **kwargs)


def test_objective_must_be_an_equilibrium(solver: MpcSolver) -> None:
    x_obj = np.zeros(12)
    x_obj[6] = 1.0  # moving: not a steady state
    with pytest.raises(ValueError, match="23b"):
        solver.solve(np.zeros(12), x_obj)
