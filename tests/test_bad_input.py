"""Bad input gets a named error at every public entry point: the message says what was
wrong and what is allowed, and no call crashes deep inside numpy or the C code.

One test per case. The cases already covered elsewhere are not repeated here: the TOML
key errors (test_scenarios), the polygon limits of ``MpcSolver.solve`` (test_qp), the
Chebyshev LP's C-level statuses (test_chebyshev_lp), ``QuadrotorParams`` fields
(test_model) and the edited or missing manifest (test_codegen).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from uavmpc import (
    LpStatus,
    MpcSolver,
    QuadrotorParams,
    SolverError,
    StaleSolverError,
    _build,
    chebyshev_center,
    cli,
    load_library,
    solve_chebyshev,
)
from uavmpc.geometry import Workspace
from uavmpc.scenarios import (
    AgentSpec,
    FaultSpec,
    Scenario,
    ScenarioError,
    builtin,
    load_scenario,
)
from uavmpc.sim.simulator import SimulationError, simulate
from uavmpc.voronoi import barycenter_target, contract_cell, voronoi_cells

W = Workspace.square(20.0)
SQUARE = (W.H, W.theta)
Z12, Z4 = np.zeros(12), np.zeros(4)


def assert_message(err: BaseException, *fragments: str) -> None:
    """``str(err)`` contains every fragment (what was wrong, what is allowed)."""
    text = str(err)
    for fragment in fragments:
        assert fragment in text, f"{fragment!r} not in {text!r}"


def with_nan(a, index: int = 0) -> np.ndarray:
    """A float copy of ``a`` with ``a.flat[index]`` replaced by NaN."""
    out = np.array(a, dtype=float)
    out.flat[index] = np.nan
    return out


def stacked(m: int) -> tuple[np.ndarray, np.ndarray]:
    """A polygon of ``m`` rows: the square's rows repeated."""
    return np.tile(W.H, (m // 4 + 1, 1))[:m], np.tile(W.theta, m // 4 + 1)[:m]


# --- MpcSolver.solve / pack / qp_data -------------------------------------------------------
#: id -> (x0, x_obj, keyword arguments, fragments of the ValueError)
QP_CASES = {
    "x0 short": (np.zeros(11), Z12, {}, ["x0 must be 12 finite numbers"]),
    "x0 column": (np.zeros((12, 1)), Z12, {}, ["x0 must be 12 finite numbers"]),
    "x0 None": (None, Z12, {}, ["x0 must be 12 finite numbers, got None"]),
    "x0 NaN": (with_nan(Z12), Z12, {}, ["x0 must be 12 finite numbers", "nan"]),
    "x0 inf": (np.r_[np.inf, np.zeros(11)], Z12, {}, ["x0 must be 12 finite numbers", "inf"]),
    "x_obj NaN": (Z12, with_nan(Z12, 5), {}, ["x_obj must be 12 finite numbers"]),
    "x_obj 2-D": (Z12, np.zeros(2), {}, ["x_obj must be 12 finite numbers"]),
    "x_obj moving": (Z12, np.r_[np.zeros(6), 1.0, np.zeros(5)], {}, ["equilibrium", "(23b)"]),
    "u_prev NaN": (Z12, Z12, {"u_prev": with_nan(Z4)}, ["u_prev must be 4 finite numbers"]),
    "u_prev inf": (Z12, Z12, {"u_prev": np.r_[0, 0, -np.inf, 0]}, ["u_prev must be 4 finite"]),
    "u_prev short": (Z12, Z12, {"u_prev": np.zeros(3)}, ["u_prev must be 4 finite numbers"]),
    "u_obj not hover": (Z12, Z12, {"u_obj": np.r_[0.01, 0, 0, 0]}, ["u_obj must be an equi"]),
    "u_obj long": (Z12, Z12, {"u_obj": np.zeros(5)}, ["u_obj must be 4 finite numbers"]),
    "u_bounds lo > hi": (
        Z12,
        Z12,
        {"u_bounds": (np.full(4, 0.01), np.full(4, -0.01))},
        ["u_bounds must be two finite (4,) arrays with lo <= hi"],
    ),
    "u_bounds infinite": (
        Z12,
        Z12,
        {"u_bounds": (np.full(4, -np.inf), np.full(4, 0.01))},
        ["u_bounds must be two finite (4,) arrays"],
    ),
    "u_bounds NaN": (
        Z12,
        Z12,
        {"u_bounds": (with_nan(np.full(4, -0.01)), np.full(4, 0.01))},
        ["u_bounds must be two finite (4,) arrays"],
    ),
    "u_bounds of 3": (
        Z12,
        Z12,
        {"u_bounds": (-np.ones(3), np.ones(3))},
        ["u_bounds must be two finite (4,) arrays"],
    ),
    "x_bounds lo > hi": (
        Z12,
        Z12,
        {"x_bounds": (np.ones(6), -np.ones(6))},
        ["x_bounds (phi, theta, psi, vx, vy, vz) must be two (6,) arrays with lo <= hi"],
    ),
    "x_bounds NaN": (
        Z12,
        Z12,
        {"x_bounds": (with_nan(-np.ones(6)), np.ones(6))},
        ["x_bounds (phi, theta, psi, vx, vy, vz) must be two (6,) arrays"],
    ),
    "x_bounds of 12": (
        Z12,
        Z12,
        {"x_bounds": (-np.ones(12), np.ones(12))},
        ["x_bounds (phi, theta, psi, vx, vy, vz) must be two (6,) arrays"],
    ),
    "lam 1": (Z12, Z12, {"lam": 1.0}, ["lam must satisfy 0 <= lam < 1, got 1.0"]),
    "lam negative": (Z12, Z12, {"lam": -0.1}, ["lam must satisfy 0 <= lam < 1, got -0.1"]),
    "lam NaN": (Z12, Z12, {"lam": np.nan}, ["lam must satisfy 0 <= lam < 1, got nan"]),
    "lam inf": (Z12, Z12, {"lam": np.inf}, ["lam must satisfy 0 <= lam < 1, got inf"]),
    "lam string": (Z12, Z12, {"lam": "0.5"}, ["lam must satisfy 0 <= lam < 1, got '0.5'"]),
    "x0 strings": (["a"] * 12, Z12, {}, ["x0 must be numbers, got ['a', 'a', 'a', "]),
    "x0 complex": (Z12 + 1j, Z12, {}, ["x0 must be real numbers, got complex values"]),
    "u_bounds not a pair": (
        Z12,
        Z12,
        {"u_bounds": np.ones(4)},
        ["u_bounds must be a pair (lo, hi), got array("],
    ),
    "cell not a pair": (
        Z12,
        Z12,
        {"cell": np.ones((4, 2)), "cell_center": np.zeros(2)},
        ["cell must be a pair (H, theta), got array("],
    ),
    "soft a string": (Z12, Z12, {"soft": "no"}, ["soft must be True or False, got 'no'"]),
    "effectiveness 0": (
        Z12,
        Z12,
        {"effectiveness": np.r_[0.0, 1, 1, 1]},
        ["effectiveness must be 4 values in [0.01, 1]"],
    ),
    "effectiveness 1.1": (
        Z12,
        Z12,
        {"effectiveness": np.r_[1.0, 1.1, 1, 1]},
        ["effectiveness must be 4 values in [0.01, 1]"],
    ),
    "effectiveness subnormal": (
        Z12,
        Z12,
        {"effectiveness": np.r_[1.0, 1, 1, 1e-320]},
        ["effectiveness must be 4 values in [0.01, 1]"],
    ),
    "effectiveness negative": (
        Z12,
        Z12,
        {"effectiveness": np.r_[1.0, 1, -0.5, 1]},
        ["effectiveness must be 4 values in [0.01, 1]"],
    ),
    "effectiveness NaN": (
        Z12,
        Z12,
        {"effectiveness": with_nan(np.ones(4))},
        ["effectiveness must be 4 finite numbers"],
    ),
    "effectiveness of 3": (
        Z12,
        Z12,
        {"effectiveness": np.ones(3)},
        ["effectiveness must be 4 finite numbers"],
    ),
    "cell of 17 rows": (
        Z12,
        Z12,
        {"cell": stacked(17), "cell_center": np.zeros(2)},
        ["the cell has 17 rows", "at most 16", "`uavmpc-codegen --max-faces 17`"],
    ),
    "workspace of 9 rows": (
        Z12,
        Z12,
        {"workspace": stacked(9)},
        ["the workspace has 9 rows", "at most 8", "`uavmpc-codegen --max-workspace-edges 9`"],
    ),
    "cell without cell_center": (
        Z12,
        Z12,
        {"cell": SQUARE},
        ["cell_center (the cell's Chebyshev center) is required with cell"],
    ),
    "cell_center NaN": (
        Z12,
        Z12,
        {"cell": SQUARE, "cell_center": [np.nan, 0.0]},
        ["cell_center must be 2 finite numbers"],
    ),
    "cell_center of 3": (
        Z12,
        Z12,
        {"cell": SQUARE, "cell_center": np.zeros(3)},
        ["cell_center must be 2 finite numbers"],
    ),
    "cell H NaN": (
        Z12,
        Z12,
        {"cell": (with_nan(W.H), W.theta), "cell_center": np.zeros(2)},
        ["the cell: H must be finite"],
    ),
    "cell theta inf": (
        Z12,
        Z12,
        {"cell": (W.H, np.r_[np.inf, W.theta[1:]]), "cell_center": np.zeros(2)},
        ["the cell: theta must be finite"],
    ),
    "cell H of 3 columns": (
        Z12,
        Z12,
        {"cell": (np.ones((4, 3)), W.theta), "cell_center": np.zeros(2)},
        ["the cell: H must have shape (m, 2) and theta shape (m,), got (4, 3) and (4,)"],
    ),
    "cell theta short": (
        Z12,
        Z12,
        {"cell": (W.H, W.theta[:3]), "cell_center": np.zeros(2)},
        ["the cell: H must have shape (m, 2) and theta shape (m,), got (4, 2) and (3,)"],
    ),
    "workspace H NaN": (Z12, Z12, {"workspace": (with_nan(W.H), W.theta)}, ["the workspace: H"]),
    "workspace theta inf": (
        Z12,
        Z12,
        {"workspace": (W.H, np.r_[W.theta[:3], np.inf])},
        ["the workspace: theta must be finite"],
    ),
}


@pytest.fixture(scope="module")
def solver() -> MpcSolver:
    return MpcSolver()


@pytest.mark.parametrize("entry", ["solve", "pack", "qp_data"])
@pytest.mark.parametrize("case", QP_CASES)
def test_qp_arguments_get_named_errors(solver: MpcSolver, entry: str, case: str) -> None:
    x0, x_obj, kwargs, fragments = QP_CASES[case]
    with pytest.raises(ValueError) as info:
        getattr(solver, entry)(x0, x_obj, **kwargs)
    assert_message(info.value, *fragments)


def test_qp_data_form_must_be_sparse_or_condensed(solver: MpcSolver) -> None:
    with pytest.raises(ValueError) as info:
        solver.qp_data(Z12, Z12, form="dense")
    assert_message(info.value, "form must be 'sparse' or 'condensed', got 'dense'")


def test_a_rejected_call_leaves_the_solver_working(solver: MpcSolver) -> None:
    x0 = np.r_[1.0, -2.0, np.zeros(4), 1.0, np.zeros(5)]
    expected = MpcSolver().solve(x0, Z12, workspace=SQUARE)
    for x0_bad, x_obj, kwargs, _ in QP_CASES.values():
        with pytest.raises(ValueError):
            solver.solve(x0_bad, x_obj, **kwargs)
        solver.reset()
        again = solver.solve(x0, Z12, workspace=SQUARE)
        assert again.ok
        np.testing.assert_allclose(again.inputs, expected.inputs, atol=1e-9)


# --- the Chebyshev LP ------------------------------------------------------------------------
#: id -> (H, theta, fragments of the ValueError)
LP_VALUE_ERRORS = {
    "H of 3 columns": (np.ones((3, 3)), np.ones(3), ["H must have shape (m, 2)", "got (3, 3)"]),
    "theta longer than H": (np.ones((3, 2)), np.ones(4), ["theta shape (m,)", "and (4,)"]),
    "H one row flat": (np.ones(2), np.ones(1), ["H must have shape (m, 2)", "got (2,)"]),
    "H NaN": (with_nan(W.H, 3), W.theta, ["H must be finite and theta finite or +inf"]),
    "H inf": (np.r_[[[np.inf, 0.0]], W.H[1:]], W.theta, ["H must be finite"]),
    "theta -inf": (W.H, np.r_[-np.inf, W.theta[1:]], ["theta finite or +inf"]),
    "17 rows": (*stacked(17), ["17 rows", "at most 16", "`uavmpc-codegen --max-faces 17`"]),
}


@pytest.mark.parametrize("function", [solve_chebyshev, chebyshev_center])
@pytest.mark.parametrize("case", LP_VALUE_ERRORS)
def test_chebyshev_input_gets_named_errors(function, case: str) -> None:
    H, theta, fragments = LP_VALUE_ERRORS[case]
    with pytest.raises(ValueError) as info:
        function(H, theta)
    assert_message(info.value, "the polygon", *fragments)


#: id -> (H, theta, status, fragment of chebyshev_center's SolverError)
LP_NO_BALL = {
    "empty": (W.H, np.array([10.0, 10.0, -11.0, 10.0]), LpStatus.INFEASIBLE, "is empty"),
    "unbounded": (W.H[:3], W.theta[:3], LpStatus.UNBOUNDED, "is unbounded"),
    "no rows": (np.zeros((0, 2)), np.zeros(0), LpStatus.UNBOUNDED, "is unbounded"),
    "a row disabled by +inf": (
        W.H,
        np.r_[np.inf, W.theta[1:]],
        LpStatus.UNBOUNDED,
        "unbounded, so it has no largest ball",
    ),
}


@pytest.mark.parametrize("case", LP_NO_BALL)
def test_polygon_without_a_largest_ball(case: str) -> None:
    H, theta, status, fragment = LP_NO_BALL[case]
    res = solve_chebyshev(H, theta)
    assert res.status == status and not res.ok
    assert np.all(np.isnan(res.center)) and np.isnan(res.radius)
    with pytest.raises(SolverError) as info:
        chebyshev_center(H, theta)
    assert_message(info.value, "Chebyshev LP: the polygon {w : H w <= theta}", fragment)


# --- the workspace ---------------------------------------------------------------------------
#: id -> (vertices, fragments of the ValueError of Workspace.from_vertices)
VERTEX_ERRORS = {
    "one vertex": ([[1.0, 2.0]], ["at least 3 distinct vertices, got 1"]),
    "one point three times": ([[1.0, 2.0]] * 3, ["at least 3 distinct vertices, got 1"]),
    "none": (np.zeros((0, 2)), ["at least 3 distinct vertices, got 0"]),
    "inf": ([[0, 0], [1, np.inf], [0, 1]], ["vertices must be finite (no NaN or inf)"]),
    "strings": ([["a", "b"], [1, 0], [0, 1]], ["vertices must be an array of real numbers"]),
    "ragged": ([[0, 0], [1], [0, 1]], ["vertices must be an array of real numbers"]),
    "complex": (np.array([[0, 0], [1, 0], [0, 1]]) + 1j, ["vertices must be real numbers"]),
    "flat": ([0.0, 0.0], ["vertices must have shape (n, 2), got (2,)"]),
    "star": (
        [[np.cos(a), np.sin(a)] for a in 4 * np.pi * np.arange(5) / 5],
        ["not convex (it self-intersects)", "clockwise or counter-clockwise"],
    ),
    "twice around": (
        [[np.cos(a), np.sin(a)] for a in np.pi * np.arange(8) / 2],
        ["not convex (it self-intersects)"],
    ),
}


@pytest.mark.parametrize("case", VERTEX_ERRORS)
def test_from_vertices_rejects(case: str) -> None:
    vertices, fragments = VERTEX_ERRORS[case]
    with pytest.raises(ValueError) as info:
        Workspace.from_vertices(vertices)
    assert_message(info.value, "Workspace.from_vertices: ", *fragments)


@pytest.mark.parametrize("order", [1, -1], ids=["counter-clockwise", "clockwise"])
def test_from_vertices_accepts_either_orientation(order: int) -> None:
    """As documented ("in order, CW or CCW"): both give the CCW square."""
    corners = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])[::order]
    got = Workspace.from_vertices(corners)
    assert got.area == 400.0
    assert {tuple(v) for v in got.vertices.tolist()} == {tuple(v) for v in W.vertices.tolist()}
    np.testing.assert_allclose(np.einsum("ij,ij->i", got.H, got.vertices), got.theta)


#: id -> (H, theta, fragments of the ValueError of Workspace.from_halfspaces)
HALFSPACE_ERRORS = {
    "no rows": (np.zeros((0, 2)), np.zeros(0), ["0 half-planes are unbounded", "at least 3"]),
    "one row": ([[1.0, 0.0]], [1.0], ["1 half-planes are unbounded", "at least 3 rows"]),
    "inf theta": ([[1, 0], [0, 1], [-1, -1]], [1, np.inf, 1], ["must be finite"]),
    "strings": ([["a", 0], [0, 1], [-1, -1]], [1, 1, 1], ["H must be an array of real numbers"]),
    "theta strings": ([[1, 0], [0, 1], [-1, -1]], ["1", "x", "1"], ["theta must be an array"]),
    "normals in a half-plane": (
        [[1, 0], [0, 1], [1, 1], [1, -0.5]],
        [1, 1, 1, 1],
        ["unbounded", "must not all lie in one half-plane"],
    ),
}


@pytest.mark.parametrize("case", HALFSPACE_ERRORS)
def test_from_halfspaces_rejects(case: str) -> None:
    H, theta, fragments = HALFSPACE_ERRORS[case]
    with pytest.raises(ValueError) as info:
        Workspace.from_halfspaces(H, theta)
    assert_message(info.value, "Workspace.from_halfspaces: ", *fragments)


@pytest.mark.parametrize("side", [0.0, np.nan, np.inf, "20", None])
def test_square_side_must_be_a_positive_number(side) -> None:
    with pytest.raises(ValueError) as info:
        Workspace.square(side)
    assert_message(info.value, "Workspace.square: side must be positive and finite", repr(side))


# --- Voronoi cells and the helpers of Section IV ---------------------------------------------
@pytest.mark.parametrize(
    ("positions", "fragments"),
    [
        ([[0.0, 0.0], [np.inf, 1.0]], ["positions must be finite (no NaN or inf)"]),
        ([["a", "b"]], ["positions must be an array of real numbers"]),
        (np.zeros((2, 2, 2)), ["positions must have shape (N, 2), N >= 1, got (2, 2, 2)"]),
        ([[0.0, 0.0], [0.0, 10.5]], ["agents [1] lie outside W", "steer incoming ones"]),
        ([[3.0, 3.0], [3.0, 3.0]], ["agents [(0, 1)] coincide", "distinct positions"]),
    ],
    ids=["inf", "strings", "3-D", "outside W", "at one point"],
)
def test_voronoi_cells_rejects(positions, fragments) -> None:
    with pytest.raises(ValueError) as info:
        voronoi_cells(positions, W)
    assert_message(info.value, "voronoi_cells: ", *fragments)


@pytest.mark.parametrize("workspace", [SQUARE, W.vertices, None], ids=["tuple", "array", "None"])
def test_voronoi_cells_needs_a_workspace(workspace) -> None:
    with pytest.raises(TypeError) as info:
        voronoi_cells([[0.0, 0.0]], workspace)
    assert_message(info.value, "voronoi_cells: workspace must be a Workspace", "from_vertices")


#: id -> (keyword overrides of contract_cell(W.H, W.theta, (0, 0), 0.5), fragments)
CONTRACT_ERRORS = {
    "lam string": ({"lam": "0.5"}, ["lam must satisfy 0 <= lam < 1, got '0.5'"]),
    "lam None": ({"lam": None}, ["lam must satisfy 0 <= lam < 1, got None"]),
    "H NaN": ({"H": with_nan(W.H)}, ["H and theta must be finite (no NaN or inf)"]),
    "theta inf": ({"theta": np.r_[np.inf, W.theta[1:]]}, ["H and theta must be finite"]),
    "H of 3 columns": ({"H": np.ones((4, 3))}, ["H must be (k, 2) and theta (k,), got (4, 3)"]),
    "theta short": ({"theta": W.theta[:2]}, ["got (4, 2) and (2,)"]),
    "H strings": ({"H": [["a", "b"]] * 4}, ["H must be an array of real numbers"]),
    "center of 3": ({"center": np.zeros(3)}, ["center must have shape (..., 2)"]),
    "center NaN": ({"center": [np.nan, 0.0]}, ["center must be finite"]),
}


@pytest.mark.parametrize("case", CONTRACT_ERRORS)
def test_contract_cell_rejects(case: str) -> None:
    overrides, fragments = CONTRACT_ERRORS[case]
    args = {"H": W.H, "theta": W.theta, "center": np.zeros(2), "lam": 0.5, **overrides}
    with pytest.raises(ValueError) as info:
        contract_cell(**args)
    assert_message(info.value, "contract_cell: ", *fragments)


GRID = np.array([[-5.0, -5.0], [5.0, -5.0], [-5.0, 5.0], [5.0, 5.0]])
GRID_CELLS = voronoi_cells(GRID, W)
#: id -> (keyword overrides of barycenter_target for agent 0, agent 3 leaving, fragments)
BARYCENTER_ERRORS = {
    "i out of range": ({"i": 4}, ["an integer 0 <= i < N, got i = 4"]),
    "i negative": ({"i": -1}, ["an integer 0 <= i < N, got i = -1"]),
    "i not an integer": ({"i": 0.0}, ["an integer 0 <= i < N, got i = 0.0"]),
    "leaving index out of range": ({"leaving_index": 4}, ["leaving_index must be an integer"]),
    "leaving index negative": ({"leaving_index": -1}, ["0 <= leaving_index < N = 4", "-1"]),
    "w inf": ({"w": np.inf}, ["need finite w > 0 and kappa > 1, got w=inf"]),
    "kappa inf": ({"kappa": np.inf}, ["need finite w > 0 and kappa > 1", "kappa=inf"]),
    "kappa string": ({"kappa": "3"}, ["need finite w > 0 and kappa > 1", "kappa='3'"]),
    "positions of 2": ({"positions": GRID[:2]}, ["leaving_index must be", "N = 2"]),
    "positions fewer than the cell's neighbours": (
        {"positions": GRID[:2], "leaving_index": 1},
        ["cell has agent 2 as a neighbour but positions has only 2 rows"],
    ),
    "target of 3": ({"leaving_target": [1.0, 2.0, 3.0]}, ["leaving_target must have shape"]),
    "position inf": ({"leaving_position": [np.inf, 0.0]}, ["leaving_position must be finite"]),
}


@pytest.mark.parametrize("case", BARYCENTER_ERRORS)
def test_barycenter_target_rejects(case: str) -> None:
    overrides, fragments = BARYCENTER_ERRORS[case]
    args = {
        "i": 0,
        "positions": GRID,
        "cell": GRID_CELLS[0],
        "leaving_position": GRID[3],
        "leaving_target": [20.0, 20.0],
        "leaving_index": 3,
        **overrides,
    }
    with pytest.raises(ValueError) as info:
        barycenter_target(**args)
    assert_message(info.value, "barycenter_target: ", *fragments)


def test_barycenter_target_needs_a_voronoi_cell() -> None:
    with pytest.raises(TypeError) as info:
        barycenter_target(0, GRID, (W.H, W.theta), GRID[3], [20.0, 20.0], 3)
    assert_message(info.value, "cell must be agent i's VoronoiCell", "got tuple")


# --- scenarios -------------------------------------------------------------------------------
AGENTS = (AgentSpec((0.0, 0.0)), AgentSpec((5.0, 0.0)), AgentSpec((0.0, 30.0), join_time=5.0))


def fault(**changes) -> FaultSpec:
    """A valid fault of agent 1 (index 0) at t = 1 s, with ``changes``."""
    spec = {"agent": 0, "rotor": 0, "effectiveness": 0.6, "time": 1.0, "exit_target": (40, None)}
    return FaultSpec(**{**spec, **changes})


def scenario(**changes) -> Scenario:
    """A valid 10 s scenario of AGENTS in W with one fault, with ``changes``."""
    fields = {"name": "s", "workspace": W, "agents": AGENTS, "duration": 10.0}
    return Scenario(**{**fields, "faults": (fault(),), **changes})


NONAGON = Workspace.from_vertices([[12 * np.cos(a), 12 * np.sin(a)] for a in np.arange(9) * 0.7])
#: id -> (Scenario fields changed, key, fragments of the problem)
SCENARIO_ERRORS = {
    "duration inf": ({"duration": np.inf}, "duration", ["got inf", "a finite number > 0"]),
    "duration string": ({"duration": "10"}, "duration", ["got '10'", "finite number > 0"]),
    "duration 0": ({"duration": 0.0}, "duration", ["got 0.0", "> 0"]),
    "workspace tuple": ({"workspace": SQUARE}, "workspace", ["got tuple", "a Workspace"]),
    "workspace of 9 edges": (
        {"workspace": NONAGON},
        "workspace",
        ["W has 9 edges", "at most 8", "`uavmpc-codegen --max-workspace-edges 9`"],
    ),
    "no agents": ({"agents": (), "faults": ()}, "agents", ["none given", "at least one"]),
    "agent a tuple": ({"agents": ((0.0, 0.0),), "faults": ()}, "agents[1]", ["an AgentSpec"]),
    "position NaN": (
        {"agents": (AgentSpec((np.nan, 0.0)),)},
        "agents[1].position",
        ["got (nan, 0.0)", "two finite numbers"],
    ),
    "position of 3": (
        {"agents": (AgentSpec((0.0, 0.0, 0.0)),)},
        "agents[1].position",
        ["(x, y), two finite numbers"],
    ),
    "velocity inf": (
        {"agents": (AgentSpec((0.0, 0.0), (np.inf, 0.0)),)},
        "agents[1].velocity",
        ["two finite numbers"],
    ),
    "join time negative": (
        {"agents": (*AGENTS[:2], AgentSpec((0.0, 30.0), join_time=-1.0))},
        "agents[3].join_time",
        ["got -1.0", "[0, duration)"],
    ),
    "join time string": (
        {"agents": (*AGENTS[:2], AgentSpec((0.0, 30.0), join_time="5"))},
        "agents[3].join_time",
        ["got '5'", "[0, duration)"],
    ),
    "fault on an agent not in the scenario": (
        {"faults": (fault(agent=3),)},
        "faults[1].agent",
        ["got 4", "allowed: 1..3"],
    ),
    "fault before the agent joins": (
        {"faults": (fault(agent=2, time=2.0),)},
        "faults[1].time",
        ["got 2.0", "the agent's join_time"],
    ),
    "fault after the end": ({"faults": (fault(time=10.0),)}, "faults[1].time", ["duration)"]),
    "fault time NaN": ({"faults": (fault(time=np.nan),)}, "faults[1].time", ["finite number"]),
    "rotor 5": ({"faults": (fault(rotor=4),)}, "faults[1].rotor", ["got 5", "1..4"]),
    "rotor 1.0": ({"faults": (fault(rotor=1.0),)}, "faults[1].rotor", ["a rotor index"]),
    "effectiveness 1": (
        {"faults": (fault(effectiveness=1.0),)},
        "faults[1].effectiveness",
        ["got 1.0", "[0.01, 1)"],
    ),
    "effectiveness NaN": (
        {"faults": (fault(effectiveness=np.nan),)},
        "faults[1].effectiveness",
        ["[0.01, 1)"],
    ),
    "exit target inside W": (
        {"faults": (fault(exit_target=(0.0, 5.0)),)},
        "faults[1].exit_target",
        ["got [0.0, 5.0]", "a point outside W"],
    ),
    "exit target on the border": (
        {"faults": (fault(exit_target=(10.0, 0.0)),)},
        "faults[1].exit_target",
        ["a point outside W"],
    ),
    "exit x within W's extent": (
        {"faults": (fault(exit_target=(5.0, None)),)},
        "faults[1].exit_target",
        ["outside W's extent along its axis"],
    ),
    "exit target all current": (
        {"faults": (fault(exit_target=(None, None)),)},
        "faults[1].exit_target",
        ["at most one None"],
    ),
    "exit target NaN": (
        {"faults": (fault(exit_target=(np.nan, 0.0)),)},
        "faults[1].exit_target",
        ["finite numbers"],
    ),
    "lam 1": ({"lam": 1.0}, "controller.lam", ["got 1.0", "[0, 1)"]),
    "lam string": ({"lam": "0.9"}, "controller.lam", ["got '0.9'", "[0, 1)"]),
    "w inf": ({"w": np.inf}, "controller.w", ["got inf", "a positive number"]),
    "kappa None": ({"kappa": None}, "controller.kappa", ["got None", "> 1"]),
    "exit radius 0": ({"exit_radius": 0.0}, "controller.exit_radius", ["positive"]),
    "safety distance inf": (
        {"safety_distance": np.inf},
        "controller.safety_distance",
        ["got inf", "a finite number > 0"],
    ),
    "substeps True": ({"substeps": True}, "controller.substeps", ["integer >= 1"]),
    "substeps 2.5": ({"substeps": 2.5}, "controller.substeps", ["got 2.5", "integer >= 1"]),
    "seed negative": ({"seed": -1}, "seed", ["got -1", "an integer >= 0"]),
}


@pytest.mark.parametrize("case", SCENARIO_ERRORS)
def test_scenario_fields_get_named_errors(case: str) -> None:
    changes, key, fragments = SCENARIO_ERRORS[case]
    with pytest.raises(ScenarioError) as info:
        scenario(**changes)
    err = info.value
    assert (err.source, err.key) == ("scenario 's'", key)
    assert_message(err, f"scenario 's': {key}: ", *fragments)


def test_a_valid_scenario_is_accepted() -> None:
    """The base of SCENARIO_ERRORS is valid (so each error comes from its change)."""
    sc = scenario()
    assert len(sc.agents) == 3 and sc.faults[0].exit_target == (40, None)


def scenario_dict(**changes) -> dict:
    """A valid scenario in the TOML schema, with top-level ``changes``."""
    data = {
        "duration": 5.0,
        "workspace": {"vertices": W.vertices.tolist()},
        "agents": [{"position": [0.0, 0.0]}, {"position": [0.0, 30.0], "join_time": 1.0}],
    }
    return {**data, **changes}


#: id -> (top-level changes of scenario_dict, key, fragments of the problem)
DICT_ERRORS = {
    "not a table": ({"controller": 3}, "controller", ["must be a table"]),
    "name empty": ({"name": ""}, "name", ["a non-empty string"]),
    "seed negative": ({"seed": -1}, "seed", ["got -1", "an integer >= 0"]),
    "seed a bool": ({"seed": True}, "seed", ["got True", "an integer"]),
    "workspace missing": ({"workspace": None}, "workspace", ["missing (required)"]),
    "two vertices": ({"workspace": {"vertices": [[0, 0], [1, 1]]}}, "workspace.vertices", ["3"]),
    "agents a table": ({"agents": {"position": [0, 0]}}, "agents", ["array of tables"]),
    "position a string": ({"agents": [{"position": "here"}]}, "agents[1].position", ["[x, y]"]),
    "position NaN": ({"agents": [{"position": [np.nan, 0.0]}]}, "agents[1].position", ["x, y"]),
    "velocity of 3": (
        {"agents": [{"position": [0, 0], "velocity": [1, 2, 3]}]},
        "agents[1].velocity",
        ["[x, y], numbers"],
    ),
    "count 1.5": ({"random_agents": {"count": 1.5}}, "random_agents.count", ["an integer >= 1"]),
    "margin negative": (
        {"random_agents": {"count": 2, "margin": -1.0}},
        "random_agents.margin",
        ["a number >= 0"],
    ),
    "fault effectiveness a string": (
        {
            "faults": [
                {"agent": 1, "rotor": 1, "effectiveness": "x", "time": 0.0, "exit_target": [40, 0]}
            ]
        },
        "faults[1].effectiveness",
        ["got 'x'", "a number in [0.01, 1)"],
    ),
    "fault exit target all current": (
        {
            "faults": [
                {
                    "agent": 1,
                    "rotor": 1,
                    "effectiveness": 0.5,
                    "time": 0.0,
                    "exit_target": ["current", "current"],
                }
            ]
        },
        "faults[1].exit_target",
        ['at most one coordinate may be "current"'],
    ),
    "unknown design": (
        {"controller": {"design": "fast"}},
        "controller.design",
        ["got 'fast'", "'paper' or 'flight'"],
    ),
    "realism not a table": ({"realism": 0.1}, "realism", ["must be a table"]),
    "negative rotor_tau": (
        {"realism": {"rotor_tau": -0.05}},
        "realism.rotor_tau",
        ["got -0.05", "allowed"],
    ),
    "fault on agent 2 before it joins": (
        {
            "faults": [
                {"agent": 2, "rotor": 1, "effectiveness": 0.5, "time": 0.5, "exit_target": [40, 0]}
            ]
        },
        "faults[1].time",
        ["the agent's join_time"],
    ),
}


@pytest.mark.parametrize("case", DICT_ERRORS)
def test_scenario_dict_errors_name_the_key(case: str) -> None:
    changes, key, fragments = DICT_ERRORS[case]
    data = scenario_dict(**changes)
    data = {k: v for k, v in data.items() if v is not None}
    with pytest.raises(ScenarioError) as info:
        Scenario.from_dict(data, source="my.toml")
    assert info.value.key == key
    assert_message(info.value, f"my.toml: {key}: ", *fragments)


def test_scenario_dict_base_is_valid() -> None:
    assert len(Scenario.from_dict(scenario_dict()).agents) == 2


def test_toml_file_that_is_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    with pytest.raises(ScenarioError) as info:
        Scenario.from_toml(path)
    assert info.value.key == "(file)"
    assert_message(info.value, str(path), "not UTF-8 text", "a TOML file is UTF-8")


def test_toml_path_that_is_a_directory(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as info:
        Scenario.from_toml(tmp_path)
    assert_message(info.value, f"{tmp_path}: (file): cannot read it")


@pytest.mark.parametrize(
    ("name", "seed", "key", "fragment"),
    [
        ("cruise", None, "--scenario", "unknown scenario 'cruise'; allowed: deploy, outgoing"),
        ("deploy.yaml", None, "--scenario", "or a FILE.toml"),
        ("deploy", -1, "--seed", "got -1; allowed: an integer >= 0"),
        ("deploy", 2.5, "--seed", "got 2.5; allowed: an integer >= 0"),
    ],
)
def test_load_scenario_names_the_option(name, seed, key, fragment) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(name, seed=seed)
    assert (info.value.source, info.value.key) == ("command line", key)
    assert_message(info.value, fragment)


def test_builtin_seed_must_be_a_non_negative_integer() -> None:
    with pytest.raises(ScenarioError, match="--seed: got -3"):
        builtin("deploy", seed=-3)


def test_more_neighbours_than_max_faces_stop_the_run_naming_the_option() -> None:
    """No limit on the number of agents, but a cell of more than max_faces faces (here an
    agent ringed by 18 others) cannot be solved: the run stops at once and says how to
    regenerate."""
    ring = [(5 * np.cos(a), 5 * np.sin(a)) for a in 2 * np.pi * np.arange(18) / 18]
    agents = tuple(AgentSpec((float(x), float(y))) for x, y in [(0.0, 0.0), *ring])
    with pytest.raises(SimulationError) as info:
        simulate(Scenario("crowd", W, agents, 1.0))
    assert_message(info.value, "at t = 0 s", "18 faces", "at most 16", "uavmpc-codegen --max-faces")


# --- stale generated solvers -----------------------------------------------------------------
@pytest.fixture
def stale_copy(tmp_path: Path, monkeypatch):
    """``stale_copy(edit)``: a copy of generated/ whose manifest ``edit`` changed, with the
    packaged library put in the cache entry of the copy's hash, as if the copy had been
    compiled (so no test here waits for a compiler)."""
    built = load_library().path
    monkeypatch.setenv("UAVMPC_CACHE_DIR", str(tmp_path / "cache"))

    def make(edit) -> Path:
        src = tmp_path / f"generated-{len(list(tmp_path.iterdir()))}"
        shutil.copytree(_build.generated_dir(), src)
        manifest = json.loads((src / "manifest.json").read_text())
        edit(manifest)
        (src / "manifest.json").write_text(json.dumps(manifest))
        cached = _build.cache_root() / _build.source_digest(src)
        cached.mkdir(parents=True)
        shutil.copy(built, cached / _build.LIBRARY_NAME)
        return src

    return make


def test_library_built_for_another_design_is_refused(stale_copy) -> None:
    src = stale_copy(lambda m: m.update(design_digest="0" * 64))
    with pytest.raises(StaleSolverError) as info:
        load_library(src)
    assert_message(info.value, "was built for design", "describes 000000000000", "`uavmpc-codegen`")


def test_manifest_of_another_horizon_is_refused(stale_copy) -> None:
    src = stale_copy(lambda m: m["design"].update(horizon=20))
    with pytest.raises(StaleSolverError) as info:
        load_library(src)
    assert_message(info.value, "written by another version of uavmpc", "run `uavmpc-codegen`")


def test_manifest_of_another_model_is_refused_by_the_solver(stale_copy) -> None:
    lib = load_library(stale_copy(lambda m: m.update(model_digest="0" * 64)))
    with pytest.raises(StaleSolverError) as info:
        MpcSolver(lib, params=QuadrotorParams())
    assert_message(info.value, "was built for another model", "run `uavmpc-codegen`")


def test_solver_for_another_model_names_every_changed_parameter() -> None:
    with pytest.raises(StaleSolverError) as info:
        MpcSolver(params=QuadrotorParams(m=2.0, K=100.0))
    assert_message(
        info.value, "m: built 1.4, wanted 2.0", "K: built 120.0, wanted 100.0", "uavmpc-codegen"
    )


# --- the command line ------------------------------------------------------------------------
BASE_TOML = f"""duration = 2.0
[workspace]
vertices = {W.vertices.tolist()}
[[agents]]
position = [0.0, 0.0]
"""
#: id -> (argv before --quiet --out, a TOML file's text or bytes or None, exit code, fragment)
CLI_ERRORS = {
    "no arguments": ([], None, 2, "the following arguments are required: --scenario"),
    "seed negative": (["--scenario", "deploy", "--seed", "-1"], None, 2, "--seed: got -1"),
    "seed not an integer": (["--scenario", "deploy", "--seed", "x"], None, 2, "invalid int"),
    "duration inf": (["--scenario", "deploy", "--duration", "inf"], None, 2, "a finite number"),
    "duration NaN": (["--scenario", "deploy", "--duration", "nan"], None, 2, "duration: got nan"),
    "duration a word": (["--scenario", "deploy", "--duration", "long"], None, 2, "invalid float"),
    "lam NaN": (["--scenario", "deploy", "--lam", "nan"], None, 2, "controller.lam: got nan"),
    "ts a word": (["--scenario", "deploy", "--ts", "fast"], None, 2, "invalid float value"),
    "empty scenario name": (["--scenario", ""], None, 2, "unknown scenario ''"),
    "file not UTF-8": (["--scenario", "{file}"], b"name = '\xe9'\n", 2, "not UTF-8 text"),
    "file with an unknown key": (
        ["--scenario", "{file}"],
        "speed = 3\n" + BASE_TOML,
        2,
        "speed: unknown key; allowed: name, duration",
    ),
    "file with agents at one point": (
        ["--scenario", "{file}"],
        BASE_TOML + "[[agents]]\nposition = [0.0, 0.0]\n",
        1,
        "the simulation stopped: at t = 0 s: voronoi_cells: agents [(0, 1)] coincide",
    ),
    "unknown design": (
        ["--scenario", "deploy", "--design", "fast"],
        None,
        2,
        "--design: got 'fast'; allowed: paper or flight",
    ),
    "file too wide for the solver": (
        ["--scenario", "{file}"],
        BASE_TOML.replace(str(W.vertices.tolist()), str(NONAGON.vertices.tolist())),
        2,
        "`uavmpc-codegen --max-workspace-edges 9`",
    ),
}


@pytest.mark.parametrize("case", CLI_ERRORS)
def test_cli_user_mistake_prints_one_line(case: str, tmp_path: Path, capsys) -> None:
    argv, content, code, fragment = CLI_ERRORS[case]
    file = tmp_path / "user.toml"
    if content is not None:
        file.write_bytes(content if isinstance(content, bytes) else content.encode())
    argv = [a.replace("{file}", str(file)) for a in argv]
    assert cli.main([*argv, "--quiet", "--out", str(tmp_path / "run")]) == code
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("uavmpc-sim: ") and fragment in lines[0], lines[0]
    assert "Traceback" not in captured.err and captured.out == ""
    assert not (tmp_path / "run").exists()  # nothing written


@pytest.mark.parametrize("where", ["file", "under a file"])
def test_cli_out_that_cannot_be_a_directory(where: str, tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    out = blocker if where == "file" else blocker / "run"
    assert cli.main(["--scenario", "deploy", "--quiet", "--out", str(out)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavmpc-sim: --out: ")
    assert str(blocker) in lines[0] and "is not a" in lines[0] and "directory" in lines[0]
