"""Starts from which the hard MPC QP (23) is infeasible: a speed beyond the 5 m/s bound, a
tilt beyond pi/12 with a large angle rate, a deploying agent outside W or far outside its
cell. The generated solver must say INFEASIBLE for the hard problem (as PIQP does), the
soft problem must relax the violated constraint group, and the closed loop must recover:
slacks active at first, then every state back within its bounds, at rest on the target,
without a single QP failure.

Attitude, velocity, workspace and terminal-cell bounds have one slack each, weighted so
that the terminal cell and W give way first and the attitude last (``MpcDesign.
slack_weights``). With one shared state slack (the first design) an agent starting at
(6, 6) m/s, or 11 m from its cell, relaxed its tilt bound, flipped over and was lost
although every QP was solved to optimality; both starts are flown here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import piqp
import pytest
from reference import assert_matches, solve_piqp

from uavmpc import MpcSolver, QpStatus, chebyshev_center
from uavmpc.agent.controller import AgentController
from uavmpc.agent.settings import SLACK_NAMES, SLACK_TOL, ControllerSettings, Mode
from uavmpc.geometry import Workspace
from uavmpc.model import NX, hover_state
from uavmpc.scenarios import AgentSpec, Scenario
from uavmpc.sim.metrics import (
    ANGLE_TOL,
    CONVERGENCE_TOL,
    FIXED_POINT_SPEED,
    SPEED_TOL,
    distance_to_centers,
)
from uavmpc.sim.plant import Plant
from uavmpc.sim.simulator import simulate
from uavmpc.voronoi import voronoi_cells

W = Workspace.square(20.0)
WORKSPACE = (W.H, W.theta)
#: The north-east cell of four agents on a grid, [0, 10]^2, and its Chebyshev center.
GRID = np.array([[6.0, 6.0], [-6.0, 6.0], [6.0, -6.0], [-6.0, -6.0]])
CELL = voronoi_cells(GRID, W)[0]
CELL_CENTER = np.array([5.0, 5.0])
PI12 = np.pi / 12
ATT, VEL, IN_W, IN_CELL = (
    SLACK_NAMES.index(g) for g in ("attitude", "velocity", "workspace", "terminal_cell")
)


def state(position=(0.0, 0.0), **values: float) -> np.ndarray:
    """A model state (altitude relative to z_bar) at ``position``, with named entries set:
    ``phi``, ``theta``, ``vx``, ``vy``, ``wx``, ``wy``."""
    index = {"phi": 3, "theta": 4, "vx": 6, "vy": 7, "wx": 9, "wy": 10}
    x = np.zeros(NX)
    x[:2] = position
    for name, value in values.items():
        x[index[name]] = value
    return x


def target(position) -> np.ndarray:
    """The hover objective ``x_obj`` at ``position``."""
    return state(position)


DEPLOY = {"cell": (CELL.H, CELL.theta), "cell_center": CELL_CENTER, "workspace": WORKSPACE}
#: id -> (x0, x_obj, kwargs, the slack groups the soft QP must relax, or None: any)
STARTS = {
    # 1 m/s over the bound: braking at the tilt bound takes ~0.4 s, longer than one step
    "speed 6 m/s": (state(vx=6.0), target((0.0, 0.0)), {"workspace": WORKSPACE}, {VEL}),
    # 2 m from the border of W at 5.2 m/s: it cannot stop in W either
    "speed 5.2 m/s, 2 m from the border": (
        state((8.0, 0.0), vx=5.2),
        target((8.0, 0.0)),
        {"workspace": WORKSPACE},
        {VEL, IN_W},
    ),
    # beyond the bound and still tilting further: it overshoots before the torque acts
    "tilt 0.35 rad at 3 rad/s": (
        state((0.0, 15.0), phi=0.35, wx=3.0),
        target((0, 10)),
        {},
        {ATT},
    ),
    "tilt 0.2 rad at 3 rad/s": (
        state((0.0, 15.0), theta=0.2, wy=3.0),
        target((0, 10)),
        {},
        {ATT},
    ),
    "deploying, 3 m outside W": (
        state((13.0, 0.0)),
        target((9.0, 0.0)),
        {"workspace": WORKSPACE},
        {IN_W},
    ),
    # 7 m from its cell [0, 10]^2 and 14 m from the terminal set's center: beyond reach in
    # Np Ts = 2 s at 5 m/s, so the terminal set gives way (not the speed or the tilt).
    "7 m outside its cell": (state((-5.0, -5.0)), target(CELL_CENTER), DEPLOY, {IN_CELL}),
}


@pytest.fixture(scope="module")
def solver() -> MpcSolver:
    return MpcSolver()


@pytest.mark.parametrize("name", STARTS)
def test_hard_qp_is_infeasible_and_piqp_agrees(solver: MpcSolver, name: str) -> None:
    x0, x_obj, kw, _ = STARTS[name]
    solver.reset()
    hard = solver.solve(x0, x_obj, soft=False, **kw)
    assert hard.status == QpStatus.INFEASIBLE, hard.status
    assert np.all(np.isnan(hard.u)) and np.all(np.isnan(hard.states))
    for form in ("condensed", "sparse"):
        status, _, _ = solve_piqp(solver.qp_data(x0, x_obj, form=form, soft=False, **kw))
        assert status == piqp.PIQP_PRIMAL_INFEASIBLE, f"{form}: PIQP says {status}"


@pytest.mark.parametrize("name", STARTS)
def test_soft_qp_relaxes_the_violated_group_as_piqp(solver: MpcSolver, name: str) -> None:
    x0, x_obj, kw, groups = STARTS[name]
    solver.reset()
    sol = solver.solve(x0, x_obj, **kw)
    assert sol.status == QpStatus.OPTIMAL
    active = sol.slacks > SLACK_TOL
    if groups is None:
        assert active.any(), sol.slacks
    else:
        assert active.tolist() == [g in groups for g in range(len(SLACK_NAMES))], sol.slacks
    data = solver.qp_data(x0, x_obj, form="condensed", **kw)
    status, ref, _ = solve_piqp(data)
    assert status == piqp.PIQP_SOLVED
    assert_matches(data, np.concatenate([sol.inputs.ravel(), sol.slacks]), ref, name)


# --- the closed loop -------------------------------------------------------------------------
def fly(
    control: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    steps: int,
    substeps: int = 10,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fly the nonlinear plant under ``control`` for ``steps`` samples (zero-order hold).

    Parameters
    ----------
    control : callable
        ``control(x) -> (u, slacks)``: absolute rotor inputs (4,) for the absolute state x
        (12,), and the slacks of the QP solved for them.
    x0 : (12,) array
        Absolute initial state.
    steps, substeps : int
        Samples, and RK4 steps per sampling period.

    Returns
    -------
    x : (steps + 1, 12) array
        Sampled states.
    peak : (steps, 12) array
        Largest ``|x|`` over the RK4 sub-steps of each sampling period.
    slacks : (steps, 3) array
    """
    plant = Plant()
    h = plant.params.Ts / substeps
    eta = np.ones((1, 4))
    xs, peaks, slacks = [x0], [], []
    for _ in range(steps):
        u, s = control(xs[-1])
        slacks.append(s)
        x, peak = xs[-1][None], np.abs(xs[-1])
        for _ in range(substeps):
            x = plant.rk4_step(x, u[None], eta, h)
            peak = np.fmax(peak, np.abs(x[0]))
        xs.append(x[0])
        peaks.append(peak)
    return np.array(xs), np.array(peaks), np.array(slacks)


def assert_within_bounds(peak: np.ndarray, what: str) -> None:
    """``peak`` (.., 12): tilt within pi/12 + ANGLE_TOL, speeds within 5 + SPEED_TOL."""
    assert peak[..., 3:5].max() <= PI12 + ANGLE_TOL, f"{what}: tilt {peak[..., 3:5].max():.4f}"
    assert peak[..., 6:8].max() <= 5.0 + SPEED_TOL, f"{what}: speed {peak[..., 6:8].max():.4f}"


def test_tilted_incoming_agent_recovers() -> None:
    """An incoming agent (IV-C) starting at 0.35 rad roll and still rolling at 3 rad/s."""
    controller = AgentController(MpcSolver(), W, ControllerSettings(), Mode.INCOMING)
    p = controller.params
    x0 = hover_state(np.array([0.0, 15.0]), p)
    x0[3], x0[9] = 0.35, 3.0
    statuses = []

    def control(x):
        cmd = controller.step(x, None)
        statuses.append((cmd.status, cmd.fallback))
        return controller.hover_input + cmd.u_tilde, cmd.slacks

    x, peak, slacks = fly(control, x0, steps=75)
    assert statuses == [(QpStatus.OPTIMAL, None)] * 75
    active = np.flatnonzero(slacks.max(axis=1) > SLACK_TOL)
    assert active.tolist() == [0] and slacks[0, ATT] > SLACK_TOL
    assert peak[0, 3] > 0.35  # the roll rate carries it further before the torque acts
    assert_within_bounds(peak[2:], "after 0.4 s")
    # it flies to the closest point of W, (0, 10), enters and stops there
    assert np.linalg.norm(x[-1, :2] - [0.0, 10.0]) <= 0.1 and W.contains(x[-1, :2])
    assert np.linalg.norm(x[-1, 6:9]) <= FIXED_POINT_SPEED
    assert np.abs(x[-1, 3:5]).max() <= 1e-3


def test_agent_far_outside_its_cell_reaches_it() -> None:
    """A deploying agent 7 m outside its (fixed) cell, as if its neighbours were static."""
    solver = MpcSolver()
    p = solver.design.params
    u_prev = np.zeros(4)
    statuses = []

    def control(x):
        nonlocal u_prev
        x_model = x - hover_state(np.zeros(2), p)
        sol = solver.solve(x_model, target(CELL_CENTER), u_prev=u_prev, **DEPLOY)
        statuses.append(sol.status)
        u_prev = sol.u
        return p.hover_input() + sol.u, sol.slacks

    x, peak, slacks = fly(control, hover_state(np.array([-5.0, -5.0]), p), steps=150)
    assert statuses == [QpStatus.OPTIMAL] * 150
    active = np.flatnonzero(slacks.max(axis=1) > SLACK_TOL)
    assert active.size and active[0] == 0 and active[-1] < 5, active
    assert_within_bounds(peak[active[-1] + 1 :], "once the slacks are off")
    inside = np.all(x[:, :2] @ CELL.H.T <= CELL.theta, axis=1)
    k_in = int(np.argmax(inside))
    assert inside[k_in:].all() and k_in * p.Ts < 6.0  # ~10 m at <= 5 m/s
    np.testing.assert_allclose(x[-1, :2], CELL_CENTER, atol=CONVERGENCE_TOL)
    assert np.linalg.norm(x[-1, 6:9]) <= FIXED_POINT_SPEED


#: Agent 1 starts at 6 m/s along +x, agent 2 hovers; recovery within RECOVERY seconds.
FAST_START = Scenario(
    "fast-start", W, (AgentSpec((-5.0, -5.0), velocity=(6.0, 0.0)), AgentSpec((5.0, 5.0))), 30.0
)
RECOVERY = 3.0


@pytest.fixture(scope="module")
def fast_run():
    return simulate(FAST_START)


def test_fast_start_makes_the_first_hard_qp_infeasible(solver: MpcSolver) -> None:
    """The first QP agent 1 solves in FAST_START, with its own cell and W, as a hard QP."""
    starts = np.array([a.position for a in FAST_START.agents])
    cell = voronoi_cells(starts, W)[0]
    center, _ = chebyshev_center(cell.H, cell.theta)
    x0 = state(starts[0], vx=6.0)
    kw = {"cell": (cell.H, cell.theta), "cell_center": center, "workspace": WORKSPACE}
    solver.reset()
    assert solver.solve(x0, target(center), soft=False, **kw).status == QpStatus.INFEASIBLE
    status, _, _ = solve_piqp(solver.qp_data(x0, target(center), soft=False, **kw))
    assert status == piqp.PIQP_PRIMAL_INFEASIBLE
    assert solver.solve(x0, target(center), **kw).slacks[VEL] > SLACK_TOL


def test_agent_starting_beyond_the_speed_bound_recovers(fast_run) -> None:
    traj = fast_run
    assert traj.qp_failures.sum() == 0 and traj.fallbacks.sum() == 0 and traj.lp_failures == 0
    # slacks: agent 1's speed bound only, and only while it brakes
    assert traj.slack_counts[0, VEL] > 0
    others = np.ones_like(traj.slack_counts, dtype=bool)
    others[0, VEL] = False
    assert traj.slack_counts[others].sum() == 0
    early = simulate(FAST_START.with_overrides(duration=RECOVERY))
    np.testing.assert_array_equal(early.slack_counts, traj.slack_counts)
    assert traj.x[0, 0, 6] == 6.0 and np.all(np.abs(traj.x[:, 0, 6]) <= 6.0)
    # within bounds from RECOVERY on, between the samples too (the plant re-flown)
    k = int(np.flatnonzero(traj.t >= RECOVERY)[0])
    plant, substeps = Plant(), FAST_START.substeps
    h = traj.params.Ts / substeps
    x, peak = traj.x[k].copy(), np.abs(traj.x[k])
    for j in range(k, len(traj.t) - 1):
        for _ in range(substeps):
            x = plant.rk4_step(x, traj.u[j], np.ones((2, 4)), h)
            peak = np.fmax(peak, np.abs(x))
        np.testing.assert_allclose(x, traj.x[j + 1], atol=1e-9)
    assert_within_bounds(peak, f"from t = {RECOVERY} s")
    # then both converge to their Chebyshev centers, at rest, never closer than 1 m
    assert np.all(traj.mode[-1] == Mode.DEPLOY)
    assert np.nanmax(distance_to_centers(traj)[-1]) <= CONVERGENCE_TOL
    assert np.linalg.norm(traj.x[-1, :, 6:9], axis=1).max() <= FIXED_POINT_SPEED
    assert traj.closest[0] > FAST_START.safety_distance
    assert np.all(W.contains(traj.x[:, 0, :2]))  # it brakes inside W


#: Starts that flipped the quadrotor over when tilt and speed shared one slack.
SEVERE = {
    "velocity (6, 6) m/s": ((-5.0, -5.0), (6.0, 6.0)),
    "9 m/s along x": ((-8.0, 2.0), (9.0, 0.0)),
    "11 m outside its cell": ((-8.0, -8.0), (0.0, 0.0)),
}


@pytest.mark.parametrize("name", SEVERE)
def test_severe_starts_keep_the_tilt_and_reach_the_cell(name: str) -> None:
    """The terminal cell and the speed bound give way and the tilt stays near its bound
    (measured: at most 0.035 rad over it, where it used to reach 3.1 rad), and the agent
    settles at its cell's center."""
    solver = MpcSolver()
    p = solver.design.params
    position, velocity = SEVERE[name]
    x0 = hover_state(np.array(position), p)
    x0[6:8] = velocity
    u_prev, statuses = np.zeros(4), []

    def control(x):
        nonlocal u_prev
        sol = solver.solve(
            x - hover_state(np.zeros(2), p), target(CELL_CENTER), u_prev=u_prev, **DEPLOY
        )
        statuses.append(sol.status)
        u_prev = sol.u
        return p.hover_input() + sol.u, sol.slacks

    x, peak, slacks = fly(control, x0, steps=200)
    assert statuses == [QpStatus.OPTIMAL] * 200
    assert peak[..., 3:5].max() <= PI12 + 0.05, f"tilt {peak[..., 3:5].max():.3f}"
    assert slacks[:, IN_CELL].max() > SLACK_TOL  # the terminal set gave way first
    np.testing.assert_allclose(x[-1, :2], CELL_CENTER, atol=CONVERGENCE_TOL)
    assert np.linalg.norm(x[-1, 6:9]) <= FIXED_POINT_SPEED
