"""The setpoint design: roll, pitch and thrust setpoints to the vehicle's own attitude loop
(``MpcDesign.setpoint``, ``uavmpc.model.setpoint_linearization``), its onboard C agent
against the Python agent, and its flights on the vehicles' attitude loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal

from uavmpc.agent.onboard import OnboardAgent, OnboardSwarm
from uavmpc.agent.settings import ControllerSettings, Mode
from uavmpc.airframe import AirframeError, builtin_airframe
from uavmpc.design import MpcDesign
from uavmpc.geometry import Workspace
from uavmpc.model import NX, hover_state
from uavmpc.scenarios import PlantSpec, load_scenario
from uavmpc.sim.metrics import check_success
from uavmpc.sim.simulator import simulate
from uavmpc.solvers import QpStatus
from uavmpc.trees import library_for
from uavmpc.tuning import LinearLoop, stability_margins

CRAZYFLIE = builtin_airframe("crazyflie")
SQUARE = Workspace.from_vertices(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]]))


def design() -> MpcDesign:
    return MpcDesign.setpoint(CRAZYFLIE)


def test_the_model_is_the_identified_loop_and_eq_15_s_translation() -> None:
    """Each attitude axis is the identified second order: its discretised DC gain is the
    loop's gain, and its step response is scipy's of ``k / (T^2 s^2 + 2 zeta T s + 1)``; the
    tilt accelerates as eq. (15) (``vx' = g theta``, ``vy' = -g phi``), the thrust as ``T /
    m`` after its lag."""
    d, loop = design(), CRAZYFLIE.attitude_loop
    F, G = d.prediction_model()
    for axis, (angle, rate) in enumerate(((3, 9), (4, 10))):
        sub = [angle, rate]
        Fa, Ga = F[np.ix_(sub, sub)], G[sub, axis]
        dc = np.linalg.solve(np.eye(2) - Fa, Ga)[0]
        assert dc == pytest.approx(loop.gain[axis], rel=1e-9)
        T, zeta, k = loop.time_constant[axis], loop.damping[axis], loop.gain[axis]
        sys = scipy.signal.TransferFunction([k], [T**2, 2 * zeta * T, 1]).to_ss()
        t = np.arange(20) * d.params.Ts
        _, want = scipy.signal.step(sys, T=t)
        got, x = [], np.zeros(2)
        for _ in t:
            got.append(x[0])
            x = Fa @ x + Ga
        np.testing.assert_allclose(got, want, atol=1e-9)
    # the whole model against its continuous form written out here, ZOH by scipy
    p, n = d.params, d.nx
    A, B = np.zeros((n, n)), np.zeros((n, 3))
    A[0:3, 6:9], A[3:6, 9:12] = np.eye(3), np.eye(3)
    A[6, 4], A[7, 3], A[8, 12] = p.g, -p.g, 1 / p.m  # vx' = g theta, vy' = -g phi, vz' = T/m
    A[6:9, 13:16] = np.eye(3)  # the disturbance: accelerations, then setpoint offsets
    for a in range(3):
        T, zeta = loop.time_constant[a], loop.damping[a]
        A[9 + a, 3 + a], A[9 + a, 9 + a] = -1 / T**2, -2 * zeta / T
    B[9, 0] = A[9, 16] = loop.gain[0] / loop.time_constant[0] ** 2
    B[10, 1] = A[10, 17] = loop.gain[1] / loop.time_constant[1] ** 2
    A[12, 12], B[12, 2] = -1 / loop.thrust_time_constant, 1 / loop.thrust_time_constant
    Fd, Gd, *_ = scipy.signal.cont2discrete((A, B, np.eye(n), 0), p.Ts)
    np.testing.assert_allclose(F, Fd, atol=1e-12)
    np.testing.assert_allclose(G, Gd, atol=1e-12)
    assert d.nu == 3 and d.lag_states == (NX,) and d.disturbance_states == (13, 14, 15, 16, 17)


def test_the_objective_is_an_equilibrium_that_cancels_the_disturbance() -> None:
    """For any constant disturbance (accelerations, setpoint offsets) the objective and its
    inputs are an equilibrium of the prediction (23b), tilted against the horizontal
    acceleration, thrusting ``-m az`` against the vertical one, the setpoints less the
    offsets."""
    d = design()
    F, G = d.prediction_model()
    p = d.params
    k = CRAZYFLIE.attitude_loop.gain
    for dist in np.random.default_rng(0).normal(scale=0.5, size=(5, 5)):
        x_obj = d.objective(np.r_[1.0, 2.0, np.zeros(NX - 2)], dist)
        u_obj = d.objective_input(dist)
        np.testing.assert_allclose(F @ x_obj + G @ u_obj, x_obj, atol=1e-12)
        assert p.g * x_obj[4] == pytest.approx(-dist[0]) and p.g * x_obj[3] == pytest.approx(
            dist[1]
        )
        assert u_obj[2] == pytest.approx(-p.m * dist[2])
        assert k[0] * (u_obj[0] + dist[3]) == pytest.approx(x_obj[3])  # the loop's own angle
        assert k[1] * (u_obj[1] + dist[4]) == pytest.approx(x_obj[4])


def test_without_an_identified_loop_the_setpoint_design_names_the_field() -> None:
    bare = dataclasses.replace(CRAZYFLIE, attitude_loop=None)
    with pytest.raises(AirframeError, match="attitude_loop.*identify_attitude_loop"):
        MpcDesign.setpoint(bare)


def test_the_c_agent_commands_setpoints_the_autopilot_record_and_bounds() -> None:
    """The onboard agent's output: roll, pitch and thrust within their bounds about hover,
    the setpoint record equal to them, the yaw held by the documented rule."""
    lib = library_for(design())
    swarm = OnboardSwarm(lib, 2, ControllerSettings(design="setpoint"))
    swarm.init(0, Mode.DEPLOY)
    agent = OnboardAgent(0, Mode.DEPLOY, lib.design.params)
    x = hover_state(np.array([1.0, 1.5]), lib.design.params)
    x[5] = 0.05  # a yaw error
    out = swarm.sample(0.0, x[None], [agent], SQUARE)[1][0]
    d = lib.design
    assert out["qp_status"] == QpStatus.OPTIMAL
    assert np.all(np.abs(out["u_tilde"]) <= d.input_bounds * (1 + 1e-9))
    np.testing.assert_allclose(out["u"] - out["u_tilde"], d.hover_input())
    sp = out["setpoint"]
    np.testing.assert_allclose([sp["roll"], sp["pitch"], sp["thrust"]], out["u"])
    assert sp["yaw"] == 0.0
    assert sp["yaw_rate"] == pytest.approx(-0.05 / CRAZYFLIE.attitude_loop.time_constant[2])
    assert out["u"][0] < 0 and out["u"][1] > 0  # towards the center (2, 2): -y, +x


def crazyflie_deploy(duration: float, **changes) -> object:
    sc = load_scenario("deploy", seed=0)
    return sc.with_overrides(design="setpoint", airframe=CRAZYFLIE, duration=duration, **changes)


def test_c_agent_and_python_agent_fly_the_same_setpoints() -> None:
    sc = crazyflie_deploy(2.0)
    c, py = simulate(sc, onboard=True), simulate(sc, onboard=False)
    np.testing.assert_allclose(c.u, py.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(c.x, py.x, rtol=0, atol=1e-9)


def test_the_crazyflie_deploys_on_its_own_attitude_loop() -> None:
    """The builtin plant with the modelled attitude loop (RotorPy's cmd_ctatt law at 500 Hz,
    the Crazyflie's motors lagging): the paper's deployment succeeds, at its altitude."""
    traj = simulate(crazyflie_deploy(40.0))
    assert check_success(traj) == []
    assert np.nanmax(np.abs(traj.x[-1, :, 2] - traj.params.z_bar)) < 0.01


@pytest.mark.slow  # 30 s: the float build's answers are checked bit for bit in test_mcu_agent
@pytest.mark.parametrize("name", ["crazyflie-incoming", "crazyflie-outgoing"])
def test_the_float_agent_flies_the_crazyflie_scale_and_meets_the_criteria(name: str) -> None:
    """The setpoint design's onboard sources in float (as on the Crazyflie's STM32F405) fly
    the lab-scale built-ins (joining, and the fault with the working regions): every
    criterion, no QP failure, within 5 cm of the double swarm where no agent can take the
    other way round the faulty one (measured: 2.8 cm, in a transient)."""
    sc = load_scenario(name, seed=0)
    single = simulate(sc, library=library_for(sc.mpc_design, "single"), onboard=True)
    assert check_success(single) == []
    assert single.qp_failures.sum() == 0
    if name == "crazyflie-incoming":
        double = simulate(sc, onboard=True)
        assert np.nanmax(np.abs(single.x[..., :2] - double.x[..., :2])) <= 0.05


def test_the_motor_lag_margin_holds_on_the_nonlinear_vehicle() -> None:
    """The Crazyflie's margin on its motors (``stability_margins`` of the linearised loop on
    its own PD attitude loop, 1.33 times its 72 ms) on the builtin plant, nonlinear, its
    loop at 500 Hz: motors 0.9 times the margin as slow fly the lab deploy to rest; 1.2
    times, its agents still tilt by over 0.05 rad back and forth after 12 s (measured 0.006
    and 0.12 rad at 1.25 and 1.6 times their lag)."""
    af = CRAZYFLIE
    margin = stability_margins(LinearLoop(design(), attitude_gains=af.attitude_gains))
    assert 1.2 < margin["lag"] < 1.5
    late = {}
    for f in (0.9, 1.2):
        tau = f * margin["lag"] * af.motor_time_constant
        sc = load_scenario("crazyflie-deploy", seed=0).with_overrides(duration=12.0)
        sc = dataclasses.replace(sc, plant=PlantSpec(changes=(("motor_time_constant", tau),)))
        late[f] = np.abs(simulate(sc).x[-20:, :, 3:5]).max()  # over the last second
    assert late[0.9] < 0.02 < 0.05 < late[1.2]


def test_a_loop_without_the_vehicles_gains_is_refused() -> None:
    af = CRAZYFLIE
    with pytest.raises(ValueError, match=r"give attitude_gains, the airframe's \(kp, kd\)"):
        LinearLoop(MpcDesign.setpoint(af))
    with pytest.raises(ValueError, match="commands rotors: no attitude_gains"):
        LinearLoop(MpcDesign.flight(), attitude_gains=af.attitude_gains)
