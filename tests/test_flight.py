"""The flight design (``design = "flight"``): its prediction model against hand-derived
entries, the estimator, offset-free tracking under a steady wind on the nonlinear plant,
stale broadcasts predicted to the present, its small-signal robustness to the motor lag,
and the ``qball`` built-in."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from uavmpc import MpcSolver, load_library
from uavmpc.agent.checks import MSG_MEMBER
from uavmpc.agent.estimation import KalmanEstimator
from uavmpc.agent.neighbours import MESSAGE, NeighbourTables
from uavmpc.agent.settings import ControllerSettings
from uavmpc.design import MpcDesign
from uavmpc.geometry import Workspace
from uavmpc.model import DISTURBANCE_STATES, NX, ROTOR_STATES
from uavmpc.realism import ROTOR_TAU, Realism
from uavmpc.scenarios import QBALL, AgentSpec, Scenario, builtin, load_realism, load_scenario
from uavmpc.sim.metrics import check_success
from uavmpc.sim.simulator import simulate
from uavmpc.tuning import LinearLoop, spectral_radius, stability_margins, steady_offset

FLIGHT = MpcDesign.flight()


def test_prediction_model_has_the_motor_lag_and_the_disturbance() -> None:
    F, G = FLIGHT.prediction_model()
    Ts, tau = FLIGHT.params.Ts, FLIGHT.params.tau_m
    rotors, dist = list(ROTOR_STATES), list(DISTURBANCE_STATES)
    assert F.shape == (19, 19) and G.shape == (19, 4)
    np.testing.assert_allclose(F[np.ix_(rotors, rotors)], np.exp(-Ts / tau) * np.eye(4))
    np.testing.assert_allclose(G[rotors], (1 - np.exp(-Ts / tau)) * np.eye(4))
    np.testing.assert_allclose(F[np.ix_(dist, dist)], np.eye(3))  # a constant disturbance
    # it accelerates vx, vy and vz, each its own: v += d Ts, position += d Ts^2 / 2
    np.testing.assert_allclose(F[np.ix_([6, 7, 8], dist)], Ts * np.eye(3))
    np.testing.assert_allclose(F[np.ix_([0, 1, 2], dist)], Ts**2 / 2 * np.eye(3))
    assert not F[np.ix_(rotors, dist)].any()


def test_objective_is_the_equilibrium_that_cancels_the_disturbance() -> None:
    F, G = FLIGHT.prediction_model()
    d = np.array([0.3, -0.2, -0.49])  # the last: a plant 5 % heavier than the model
    x_obj = FLIGHT.objective(np.r_[2.0, -1.0, np.zeros(NX - 2)], d)
    u_obj = FLIGHT.objective_input(d)
    np.testing.assert_allclose(F @ x_obj + G @ u_obj, x_obj, atol=1e-15)
    p = FLIGHT.params
    np.testing.assert_allclose(
        x_obj[[3, 4]], [d[1] / p.g, -d[0] / p.g]
    )  # g phi = ay, g theta = -ax
    # the rotors' extra thrust carries the extra weight: 4 K u = -m az
    np.testing.assert_allclose(4 * p.K * u_obj, np.full(4, -p.m * d[2]))
    np.testing.assert_allclose(x_obj[list(ROTOR_STATES)], u_obj)


def test_estimator_finds_a_constant_wind_and_the_rotor_states() -> None:
    F, G = FLIGHT.prediction_model()
    rng = np.random.default_rng(1)
    truth = FLIGHT.prediction_state(np.zeros(NX), disturbance=np.array([0.4, -0.25, 0.3]))
    est = KalmanEstimator(FLIGHT)
    winds, rotor_errors = [], []
    for k in range(200):
        y = truth[:NX] + rng.normal(0, [0.01] * 3 + [1e-3] * 3 + [0.02] * 3 + [1e-2] * 3)
        est.correct(y)
        if k >= 100:  # converged: the estimate is unbiased, its noise averages out
            winds.append(est.disturbance)
            rotor_errors.append(est.x[list(ROTOR_STATES)] - truth[list(ROTOR_STATES)])
        v = rng.uniform(-0.01, 0.01, 4)
        est.predict(v)
        truth = F @ truth + G @ v
    np.testing.assert_allclose(np.mean(winds, axis=0), [0.4, -0.25, 0.3], atol=0.01)
    assert np.abs(rotor_errors).max() < 2e-3  # of commands up to 1e-2


def _one_agent(design: str, realism: Realism) -> Scenario:
    W = Workspace.square(20.0)
    return Scenario(
        "wind", W, (AgentSpec((4.0, -3.0)),), 40.0, (), 0, design=design, realism=realism
    )


def test_a_steady_wind_leaves_no_offset_with_the_flight_design() -> None:
    """Alone in W its cell is W and its center (0, 0). The paper's design (on its ideal
    plant) has no integral action: it settles where the position error pays for the tilt
    that holds it against the wind (the linear loop's steady state, derived independently
    in ``uavmpc.tuning``). The flight design, on the Qball-X4 with its own rotors, estimates
    the wind and settles on the center."""
    wind = (0.5, 0.0)
    paper = simulate(_one_agent("paper", Realism(wind_mean=wind)))
    flight = simulate(_one_agent("flight", Realism(wind_mean=wind, rotor_tau=ROTOR_TAU)))
    expected = steady_offset(MpcDesign(), np.array(wind))[:2]
    assert expected[0] > 0.2  # downwind, 0.45 m per m/s^2
    np.testing.assert_allclose(paper.x[-25:, 0, :2].mean(axis=0), expected, atol=0.01)
    np.testing.assert_allclose(flight.x[-25:, 0, :2].mean(axis=0), [0.0, 0.0], atol=0.005)


def test_stale_broadcasts_are_predicted_at_their_velocity_for_a_bounded_time() -> None:
    """The flight design's table moves a stale message on at its velocity for its age, at
    most ``prediction_limit`` (1 s); the paper design's takes it where it was."""
    msg = np.zeros(1, MESSAGE)
    msg["id"], msg["flags"], msg["position"], msg["velocity"] = 1, MSG_MEMBER, [1, 2], [3, -1]
    flight = NeighbourTables(2, ControllerSettings(design="flight"), 64)
    paper = NeighbourTables(2, ControllerSettings(), 64)
    for tables in (flight, paper):
        assert tables.merge(0.0, np.array([0]), msg).tolist() == [-1]
    sender = np.array([1])
    np.testing.assert_allclose(flight.positions(0, sender, 0.5), [[2.5, 1.5]])
    np.testing.assert_allclose(flight.positions(0, sender, 1.8), [[4.0, 1.0]])  # 1 s at most
    np.testing.assert_allclose(paper.positions(0, sender, 1.8), [[1.0, 2.0]])
    np.testing.assert_allclose(flight.position[0, 1], [1.0, 2.0])  # what was received


@pytest.mark.parametrize("tau", [0.0, 0.005, 0.02, ROTOR_TAU, 0.1, 0.12])
def test_flight_loop_is_stable_for_every_motor_lag(tau: float) -> None:
    assert spectral_radius(FLIGHT, tau) < 0.9


def test_paper_loop_is_unstable_with_the_qball_motor_lag() -> None:
    """What the flight design is for: the paper's MPC on the Qball-X4's own rotors."""
    assert spectral_radius(MpcDesign(), ROTOR_TAU) > 1.0
    assert spectral_radius(MpcDesign(), 0.0) < 0.9


@pytest.mark.parametrize("axis", [0, 2])
def test_disturbance_response_is_the_loops_steady_sinusoid(axis: int) -> None:
    """The frequency response against the loop stepped in time under a sampled cosine push
    (its last period, after 150 s of transient)."""
    loop, f, Ts = LinearLoop(FLIGHT), 0.1, FLIGHT.params.Ts
    M = loop.matrix(FLIGHT.params.tau_m)
    A, _ = loop.vehicle(FLIGHT.params.tau_m, 1.0)
    block = np.zeros((len(A) + 1, len(A) + 1))  # the plant and a constant 1 m/s^2 push
    block[: len(A), : len(A)], block[6 + axis, -1] = A, 1.0
    push = np.zeros(len(M))
    push[: len(A)] = scipy.linalg.expm(block * Ts)[: len(A), -1]  # over one sample
    x, positions = np.zeros(len(M)), []
    for k in range(800):
        x = M @ x + push * np.cos(2 * np.pi * f * k * Ts)
        positions.append(x[axis])
    amplitude = np.ptp(positions[-int(round(1 / (f * Ts))) :]) / 2
    assert loop.disturbance_response(axis, [f])[0] == pytest.approx(amplitude, rel=0.03)


def test_the_altitude_weight_halves_the_gusts_response_and_moves_no_margin() -> None:
    """The flight design's altitude weight (1000, against 100 on x and y): a resting agent
    moves half as much under a slow vertical push, where gusts live, and the margins, the
    horizontal loop's, are the same."""
    weights = list(FLIGHT.q_diag)
    weights[2] = 100.0
    before, now = LinearLoop(replace(FLIGHT, q_diag=tuple(weights))), LinearLoop(FLIGHT)
    slow = [0.02, 0.05, 0.1, 0.2]
    z_now, z_before = (loop.disturbance_response(2, slow) for loop in (now, before))
    assert (z_now < 0.65 * z_before).all()
    x_now, x_before = (loop.disturbance_response(0, slow) for loop in (now, before))
    np.testing.assert_allclose(x_now, x_before)
    assert stability_margins(now) == pytest.approx(stability_margins(before), rel=1e-3)


def test_flight_library_is_the_flight_design() -> None:
    lib = load_library(design="flight")
    assert lib.design == FLIGHT and lib.dims["nx"] == 19
    with pytest.raises(ValueError, match="controller design is 'paper'"):
        simulate(builtin("deploy"), library=lib)
    assert MpcSolver(lib).design.nx == 19


def test_qball_builtin_meets_its_criteria() -> None:
    sc = builtin("qball")
    assert sc.design == "flight" and sc.realism.rotor_tau == ROTOR_TAU
    traj = simulate(sc)
    assert check_success(traj) == []


def test_example_realism_file_is_the_qball_builtins() -> None:
    path = Path(__file__).resolve().parent.parent / "examples" / "qball-realism.toml"
    assert load_realism(path) == QBALL


def test_incoming_on_the_qball_x4_is_at_rest_again_within_twice_its_duration() -> None:
    """``incoming`` seed 14 on the Qball-X4 (flight design) over twice its 50 s, as ``qball``
    runs twice ``deploy``'s 40 s: at rest from 38 s, a near-degenerate cell's Chebyshev
    center moves by 0.13 m at 68 s under the noise, and the swarm is at rest again, every
    criterion met, by 100 s."""
    sc = load_scenario("incoming", seed=14).with_overrides(duration=100.0, design="flight")
    assert check_success(simulate(replace(sc, realism=QBALL))) == []


@pytest.mark.parametrize("avoidance", ["regions", "barycenter"])
def test_the_faulty_agent_leaves_on_motors_slower_than_the_model(avoidance: str) -> None:
    """outgoing on the Qball-X4 realism with its motors 1.5 times slower than the model's
    (rotor_tau 0.1 s), over twice its duration: going straight for its exit target, the
    faulty agent saturated its weakened rotors and fell 10 m (seeds 0-5: 0/6 from 1.25
    times); its objective governed at ``exit_speed``, every criterion holds (6/6 to 1.5
    times, 4/6 at 1.75, 0/6 at twice: docs/results.md)."""
    sc = builtin("outgoing", 1).with_overrides(design="flight", duration=120.0)
    sc = replace(sc, realism=replace(QBALL, rotor_tau=1.5 * QBALL.rotor_tau), avoidance=avoidance)
    assert sc.mpc_design.exit_speed == 2.2
    assert check_success(simulate(sc)) == []
