"""The swarm simulator end to end: the paper's three scenarios (Section V) against their
success criteria, with Chebyshev centers recomputed independently (scipy HiGHS), plus the
RK4 plant against solve_ivp, the event log, the fallback and the saved outputs."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import linprog

from uavmpc.agent.controller import AgentController
from uavmpc.agent.settings import ControllerSettings, Fallback, Mode
from uavmpc.geometry import Workspace
from uavmpc.model import QuadrotorParams, dynamics, hover_state
from uavmpc.scenarios import AgentSpec, Scenario, builtin
from uavmpc.sim.metrics import (
    ALTITUDE_TOL,
    ANGLE_TOL,
    CONVERGENCE_TOL,
    FIXED_POINT_SPEED,
    GROUND_CLEARANCE,
    PSI_TOL,
    SPEED_TOL,
    VZ_TOL,
    altitude_error,
    bound_excess,
    check_success,
    convergence_time,
    lowest_height,
    summarize,
)
from uavmpc.sim.plant import Plant
from uavmpc.sim.simulator import SimulationError, simulate
from uavmpc.solvers import MpcSolution, MpcSolver, QpStatus

PI12 = np.pi / 12


@pytest.fixture(scope="module")
def runs() -> dict:
    return {name: simulate(builtin(name)) for name in ("deploy", "outgoing", "incoming")}


# --- independent references ----------------------------------------------------------------
def _edges(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals and offsets of a CCW polygon."""
    e = np.roll(vertices, -1, axis=0) - vertices
    H = np.column_stack([e[:, 1], -e[:, 0]])
    return H, np.einsum("ij,ij->i", H, vertices)


def highs_chebyshev_centers(positions: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Chebyshev centers (21) of the Voronoi cells (19) in W, every bisector kept."""
    HW, tW = _edges(vertices)
    centers = []
    for i, xi in enumerate(positions):
        others = np.delete(positions, i, axis=0)
        H = np.vstack([HW, others - xi])
        theta = np.concatenate([tW, np.einsum("ij,ij->i", others - xi, 0.5 * (others + xi))])
        A = np.column_stack([H, np.linalg.norm(H, axis=1)])
        res = linprog(
            [0, 0, -1], A_ub=A, b_ub=theta, bounds=[(None, None)] * 2 + [(0, None)], method="highs"
        )
        assert res.status == 0
        centers.append(res.x[:2])
    return np.array(centers)


def assert_chebyshev_configuration(traj, agents: list[int]) -> None:
    """The final positions of ``agents`` are a Chebyshev configuration, at rest."""
    p = traj.x[-1, agents, :2]
    centers = highs_chebyshev_centers(p, traj.scenario.workspace.vertices)
    dist = np.linalg.norm(p - centers, axis=1)
    assert dist.max() <= CONVERGENCE_TOL, dist
    np.testing.assert_allclose(traj.cell_center[-1, agents], centers, atol=1e-6)
    assert np.linalg.norm(traj.x[-1, agents, 6:9], axis=1).max() <= FIXED_POINT_SPEED
    assert np.all(traj.mode[-1, agents] == Mode.DEPLOY)


def assert_bounds(traj) -> None:
    """|u_tilde| within input_bound / eta, angles and horizontal speeds within tolerance."""
    u_tilde = np.abs(traj.u - traj.u_bar)
    eta = traj.params.hover_input() / traj.u_bar
    assert np.nanmax(u_tilde - 0.015 / eta) <= 1e-9
    assert np.nanmax(np.abs(traj.x[..., 3:5])) <= PI12 + ANGLE_TOL
    assert np.nanmax(np.abs(traj.x[..., 6:8])) <= 5.0 + SPEED_TOL


def sampled_min_distance(traj, a: list[int], b: list[int]) -> float:
    p = traj.x[..., :2]
    d = np.linalg.norm(p[:, a, None] - p[:, None, b], axis=-1)
    d[:, np.equal.outer(a, b)] = np.inf
    return float(np.nanmin(d))


# --- the three scenarios -------------------------------------------------------------------
def test_deploy_reaches_a_chebyshev_configuration(runs) -> None:
    traj = runs["deploy"]
    assert check_success(traj) == []
    assert_chebyshev_configuration(traj, list(range(7)))
    assert_bounds(traj)
    safety = traj.scenario.safety_distance
    assert traj.closest[0] > safety
    assert sampled_min_distance(traj, list(range(7)), list(range(7))) > safety
    assert traj.qp_failures.sum() == 0


def test_outgoing_agent_leaves_and_the_others_redeploy_as_six(runs) -> None:
    traj = runs["outgoing"]
    sc = traj.scenario
    assert check_success(traj) == []
    t = traj.t
    k_fault = int(np.flatnonzero(t >= 20.0)[0])
    # agent 5 (index 4): its rotor 1 hover input grows by 1/0.6, it leaves W along +x
    np.testing.assert_allclose(traj.u_bar[k_fault:, 4, 0], traj.params.hover_input()[0] / 0.6)
    np.testing.assert_allclose(traj.u_bar[:k_fault, 4, 0], traj.params.hover_input()[0])
    y_fault = traj.x[k_fault, 4, 1]
    np.testing.assert_allclose(
        traj.target[k_fault:, 4], np.tile([40.0, y_fault], (len(t) - k_fault, 1))
    )
    final = traj.x[-1, 4, :2]
    assert np.linalg.norm(final - [40.0, y_fault]) <= sc.exit_radius
    assert traj.mode[-1, 4] == Mode.LEFT
    inside = sc.workspace.contains(traj.x[:, 4, :2], tol=0.0)
    k_exit = int(np.flatnonzero(~inside & (t > 20.0))[0])
    # the others avoid while it is inside W, then deploy again
    others = [0, 1, 2, 3, 5, 6]
    assert np.all(traj.mode[k_fault:k_exit, others] == Mode.AVOID)
    assert np.all(traj.mode[k_exit:, others] == Mode.DEPLOY)
    assert sampled_min_distance(traj, [4], others) > sc.safety_distance
    assert sampled_min_distance(traj, others, others) > sc.safety_distance
    assert traj.closest[0] > sc.safety_distance
    assert_chebyshev_configuration(traj, others)
    assert_bounds(traj)


def test_incoming_agents_enter_and_ten_agents_deploy(runs) -> None:
    traj = runs["incoming"]
    assert check_success(traj) == []
    entries = {e.agent: e.time for e in traj.events if e.kind == "enter_w"}
    assert sorted(entries) == [7, 8, 9]
    # 20 m to W at |v| <= 5 m/s take more than 4 s (the paper reports 3.4 s)
    assert all(4.0 < t < 10.0 for t in entries.values()), entries
    for i, t_in in entries.items():
        k = int(np.flatnonzero(traj.t == t_in)[0])
        assert np.all(traj.mode[:k, i] == Mode.INCOMING)
        assert np.all(np.isnan(traj.cell_center[:k, i]))
        assert traj.mode[k, i] == Mode.DEPLOY
    assert_chebyshev_configuration(traj, list(range(10)))
    assert_bounds(traj)
    assert traj.closest[0] > traj.scenario.safety_distance


def test_log_has_join_fault_and_mode_events(runs) -> None:
    kinds = {(e.kind, e.agent) for e in runs["outgoing"].events}
    assert ("fault", 4) in kinds and ("exit_w", 4) in kinds
    assert {("mode", i) for i in (0, 1, 2, 3, 5, 6)} <= kinds
    joins = [e for e in runs["incoming"].events if e.kind == "join"]
    assert len(joins) == 10 and all(e.time == 0.0 for e in joins)
    assert "outside W" in joins[-1].detail


def test_late_join_is_absent_before(runs) -> None:
    sc = replace(
        builtin("deploy"),
        agents=builtin("deploy").agents + (AgentSpec((0.0, 0.0), join_time=1.1),),
        duration=3.0,
    )
    traj = simulate(sc)
    k = int(np.flatnonzero(traj.t >= 1.1)[0])  # takes effect at the next sample, 1.2 s
    assert traj.t[k] == pytest.approx(1.2)
    assert not traj.active[:k, 7].any() and traj.active[k:, 7].all()
    assert np.isnan(traj.x[:k, 7]).all() and np.isnan(traj.u[:k, 7]).all()
    assert np.all(traj.mode[:k, 7] == -1)
    assert [e.time for e in traj.events if e.kind == "join" and e.agent == 7] == [traj.t[k]]


# --- the plant -----------------------------------------------------------------------------
def _held_flight(x0, u, step) -> np.ndarray:
    """States after the held inputs ``u[k]`` (one per sample), each sample by ``step``."""
    x = x0
    for u_k in u:
        x = step(x, u_k)
    return x


def test_generated_rk4_matches_solve_ivp_on_a_short_flight() -> None:
    """2 s of a healthy and a faulty agent under held, changing inputs (zero-order hold):
    the generated C plant against scipy on ``model.dynamics``, the numpy formula."""
    p = QuadrotorParams()
    plant = Plant()

    def rk4(x, u_k, n):
        for _ in range(n):
            x = plant.rk4_step(x, u_k, eta, p.Ts / n)
        return x

    x0 = np.stack([hover_state([1.0, -2.0], p), hover_state([0.0, 3.0], p)])
    x0[1, 3:12] = [0.05, -0.1, 0.005, 1.0, -0.5, 0.05, 0.3, -0.2, 0.01]
    eta = np.array([[1.0, 1, 1, 1], [0.6, 1, 1, 1]])
    u_bar = np.stack([p.hover_input(e) for e in eta])
    k = np.arange(10)[:, None, None]
    u = u_bar + 0.001 * np.sin(0.7 * k + np.arange(4) + np.arange(2)[:, None])

    def exact(x, u_k):
        return np.stack(
            [
                solve_ivp(
                    lambda t, s, ui, ei: dynamics(s, ui, p, ei),
                    (0, p.Ts),
                    x[i],
                    args=(u_k[i], eta[i]),
                    method="DOP853",
                    rtol=1e-13,
                    atol=1e-13,
                ).y[:, -1]
                for i in range(2)
            ]
        )

    ref = _held_flight(x0, u, exact)
    assert np.abs(ref - x0).max() > 0.5  # it did fly
    err = {
        n: np.abs(_held_flight(x0, u, lambda x, u_k, n=n: rk4(x, u_k, n)) - ref).max()
        for n in (10, 20)
    }
    assert err[10] < 1e-7
    assert 10 < err[10] / err[20] < 24  # fourth order: 16


# --- the fallback --------------------------------------------------------------------------
def test_failed_solve_applies_the_shifted_plan_then_hovers(monkeypatch) -> None:
    solver = MpcSolver()
    p = solver.design.params
    c = AgentController(solver, Workspace.square(20.0), ControllerSettings(), Mode.INCOMING)
    x = hover_state([0.0, 15.0], p)
    real, solutions = solver.solve_filled, []
    monkeypatch.setattr(solver, "solve_filled", lambda: solutions.append(real()) or solutions[-1])
    assert c.step(x, None).fallback is None
    plan = solutions[0].inputs
    nan = np.full
    failed = MpcSolution(
        nan(4, np.nan),
        nan((10, 4), np.nan),
        nan((10, 12), np.nan),
        nan(3, np.nan),
        QpStatus.MAX_ITER,
        0,
        0,
        0.0,
    )
    monkeypatch.setattr(solver, "solve_filled", lambda: failed)
    for step in range(1, 10):
        cmd = c.step(x, None)
        assert cmd.fallback == Fallback.SHIFTED_PLAN and cmd.status == QpStatus.MAX_ITER
        np.testing.assert_array_equal(cmd.u_tilde, plan[step])
    cmd = c.step(x, None)
    assert cmd.fallback == Fallback.HOVER and np.all(cmd.u_tilde == 0)


# --- outputs -------------------------------------------------------------------------------
def test_saved_outputs_reproduce_the_run(runs, tmp_path) -> None:
    traj = runs["incoming"]
    npz_path, summary_path = traj.save(tmp_path, summarize(traj, check_success(traj)))
    with np.load(npz_path) as npz:
        T, N = traj.t.size, 10
        shapes = {
            "t": (T,),
            "x": (T, N, 12),
            "u": (T, N, 4),
            "u_bar": (T, N, 4),
            "target": (T, N, 2),
            "cell_center": (T, N, 2),
            "mode": (T, N),
            "active": (T, N),
            "workspace": (4, 2),
            "safety_distance": (),
        }
        for name, shape in shapes.items():
            assert npz[name].shape == shape, name
        assert npz["mode"].dtype == np.int8
        assert list(npz["mode_names"]) == [m.name for m in Mode]
        np.testing.assert_array_equal(npz["x"], traj.x)
    summary = json.loads(summary_path.read_text())
    assert summary["success"] == {"passed": True, "failures": []}
    assert {e["kind"] for e in summary["events"]} >= {"join", "enter_w", "mode"}
    assert [a["entered_w"] for a in summary["agents"][7:]] == [
        e.time for e in traj.events if e.kind == "enter_w"
    ]
    again = Scenario.from_dict(summary["scenario"], source=str(summary_path))
    assert again.to_dict() == traj.scenario.to_dict()
    short = simulate(again.with_overrides(duration=2.0))
    np.testing.assert_array_equal(short.x, traj.x[: short.t.size])


def test_agents_at_one_point_stop_the_run_with_a_clear_error() -> None:
    sc = replace(builtin("deploy"), agents=(AgentSpec((1.0, 1.0)), AgentSpec((1.0, 1.0))))
    with pytest.raises(SimulationError, match=r"t = 0 s: .*coincide"):
        simulate(sc)


def test_settle_stops_a_run_once_the_swarm_rests_and_keeps_its_prefix(runs) -> None:
    full = runs["incoming"]
    early = simulate(full.scenario.with_overrides(duration=200.0), settle=5.0)
    T = len(early.t)
    assert early.t[-1] < full.t[-1]
    np.testing.assert_array_equal(early.x, full.x[:T])
    assert convergence_time(early) == convergence_time(full)
    assert convergence_time(full) + 5.0 <= early.t[-1] <= convergence_time(full) + 7.0  # at rest
    assert check_success(early) == []
    with pytest.raises(ValueError, match="settle must be a number of seconds >= 0"):
        simulate(full.scenario, settle=-1.0)


def test_rest_of_the_settle_test_is_the_criteria_windowed_rest() -> None:
    """A hand-made record: agent 1 jitters +-0.08 m and +-0.1 m/s about its center at every
    sample (at rest on average), agent 2 has LEFT. The instantaneous test (one sample) sees
    it moving, the 25-sample means (0.0032 m, 0.004 m/s) see it at rest; a constant 0.06 m
    offset fails both; a sample outside DEPLOY in the window, or a window longer than the
    record, is not at rest."""
    from uavmpc.sim.recording import Recorder

    T = 30
    rec = Recorder(np.arange(T) * 0.2, 2, False, 16, None)
    sign = (-1.0) ** np.arange(T)
    center = np.array([3.0, -2.0])
    rec.rec["mode"][:] = [Mode.DEPLOY, Mode.LEFT]
    rec.rec["cell_center"][:, 0] = center
    rec.rec["x"][:, 0] = 0.0
    rec.rec["x"][:, 0, :2] = center + np.outer(0.08 * sign, [1.0, 0.0])
    rec.rec["x"][:, 0, 7] = 0.1 * sign
    rec.rec["x"][:, 1] = 99.0  # LEFT: not looked at
    k = T - 1
    assert not rec.at_rest(k, CONVERGENCE_TOL, FIXED_POINT_SPEED)
    assert rec.at_rest(k, CONVERGENCE_TOL, FIXED_POINT_SPEED, samples=25)
    assert not rec.at_rest(k, CONVERGENCE_TOL, FIXED_POINT_SPEED, samples=T + 1)
    rec.rec["mode"][10, 0] = Mode.AVOID
    assert not rec.at_rest(k, CONVERGENCE_TOL, FIXED_POINT_SPEED, samples=25)  # 5..29
    assert rec.at_rest(k, CONVERGENCE_TOL, FIXED_POINT_SPEED, samples=19)  # 11..29
    rec.rec["x"][:, 0, :2] = center + [0.0, 0.06]
    assert not rec.at_rest(k, CONVERGENCE_TOL, FIXED_POINT_SPEED, samples=19)


def test_criteria_cover_every_bound_of_x_psi_and_vz_included(runs) -> None:
    """psi and vz count too, with the tolerances of sim.metrics (PSI_TOL, VZ_TOL): the
    paper's deploy keeps within them (measured excess 0.052 rad, 0.036 m/s), and a peak
    beyond them fails the run, naming the bound."""
    traj = runs["deploy"]
    excess = bound_excess(traj)
    assert 0 < excess["psi"] <= PSI_TOL and 0 < excess["vz"] <= VZ_TOL
    for k, name, tol in ((5, "psi", PSI_TOL), (8, "vz", VZ_TOL)):
        peak = traj.peak.copy()
        peak[0, k] = traj.state_bounds[k - 3] + 1.01 * tol
        failures = check_success(replace(traj, peak=peak))
        assert failures == [f"|{name}| exceeds its bound by {1.01 * tol:.4g} (> {tol:g})"]


def test_criteria_hold_the_altitude_and_never_let_an_agent_near_the_ground(runs) -> None:
    """The paper's deploy holds z_bar (1 m) to 1e-4 m and never sinks below 0.85 m. A
    formation 6 cm low at the end, or an agent 0.29 m above the ground at one sample, fails
    the run, naming the agent."""
    traj = runs["deploy"]
    assert altitude_error(traj).max() < 1e-4 and lowest_height(traj)[0] > 0.85
    assert check_success(traj) == []
    low = traj.x.copy()
    low[-1, 2, 2] -= ALTITUDE_TOL + 0.01
    assert check_success(replace(traj, x=low)) == [
        f"agent 3 ends {1 - low[-1, 2, 2]:.3f} m off the flight altitude (> {ALTITUDE_TOL} m)"
    ]
    crash = traj.x.copy()
    crash[40, 4, 2] = GROUND_CLEARANCE - 0.01
    assert check_success(replace(traj, x=crash)) == [
        f"agent 5 was 0.290 m above the ground at t = {traj.t[40]:g} s (< 0.3 m: a crash)"
    ]
