"""The vehicle's own attitude loop (``uavmpc.sim.attitude_loop``): RotorPy's cmd_ctatt law
in our coordinates, checked against RotorPy's own ``get_cmd_motor_speeds``, hand-derived
values, and the linearised closed loop on the builtin plant."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from uavmpc.airframe import builtin_airframe
from uavmpc.model import attitude_loop_linearization, dynamics, mixer
from uavmpc.sim.attitude_loop import (
    H_INNER,
    AttitudeController,
    attitude_error,
    damped_gains,
    fly,
    rotor_inputs,
)
from uavmpc.sim.plant import Plant

QBALL = builtin_airframe("qball-x4")


@pytest.fixture(scope="module")
def plant() -> Plant:
    """The packaged plant: the Qball-X4's (checked)."""
    p = Plant()
    assert p.params == QBALL.params(p.params.Ts, p.params.z_bar)
    return p


def hover(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n Qball-X4s hovering at z = 1, and their rotor states."""
    x = np.zeros((n, 12))
    x[:, 0], x[:, 2] = np.arange(n), 1.0
    return x, np.full((n, 4), QBALL.hover_input)


def random_cases(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States with tilts to 0.6 rad, any yaw and rates to 3 rad/s, and setpoints alike."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 12))
    x[:, 3:5], x[:, 5] = rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(-3, 3, n)
    x[:, 9:12] = rng.uniform(-3, 3, (n, 3))
    sp = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(-3, 3, n)])
    return x, sp


@pytest.mark.parametrize("name", ["crazyflie", "hummingbird"])
def test_the_commands_are_rotorpys_cmd_ctatt(name: str) -> None:
    """For random states and setpoints, the rotor thrusts (K u before clipping) are RotorPy's
    ``get_cmd_motor_speeds`` of cmd_ctatt as thrusts ``k_eta w |w|``, and the clipped inputs
    its speeds clipped as ``Multirotor.step`` clips them, ``u = (w / w_max)^2``; RotorPy's
    own parameter file, with its own gains, is the vehicle."""
    pytest.importorskip("rotorpy", reason="RotorPy (the rotorpy extra) is the reference")
    from importlib import import_module

    from rotorpy.vehicles.multirotor import Multirotor

    from uavmpc.sim.rotorpy_plant import euler_to_quat

    qp = import_module(f"rotorpy.vehicles.{name}_params").quad_params
    vehicle = Multirotor(qp, control_abstraction="cmd_ctatt", aero=False)
    af = builtin_airframe(name)
    ctl = AttitudeController(af.params(), (qp["kp_att"], qp["kd_att"]), af.rotor_limits)
    x, sp = random_cases(200, seed=1)
    thrust = af.mass * 9.81 * np.random.default_rng(2).uniform(0.3, 1.5, len(x))
    wrench = ctl.wrench(x, sp, thrust)
    ours = wrench @ np.linalg.inv(mixer(ctl.params)).T * ctl.params.K
    u = ctl.rotor_inputs(x, sp, thrust)
    theirs, clipped = np.empty_like(ours), np.empty_like(u)
    for i in range(len(x)):
        state = {"x": np.zeros(3), "v": np.zeros(3), "q": euler_to_quat(x[i, 3:6]),
                 "w": x[i, 9:12]}  # fmt: skip
        control = {"cmd_thrust": thrust[i], "cmd_q": euler_to_quat(sp[i])}
        w = vehicle.get_cmd_motor_speeds(state, control)
        theirs[i] = vehicle.k_eta * w * np.abs(w)
        w = np.clip(w, qp["rotor_speed_min"], qp["rotor_speed_max"])
        clipped[i] = (w / qp["rotor_speed_max"]) ** 2
    scale = np.abs(theirs).max()
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(u, clipped, rtol=0, atol=1e-12)
    assert 0 < (u == 0).mean() < 0.5 and (u == 1).any()  # both limits were exercised
    np.testing.assert_allclose(wrench[:, 1:], (vehicle.f_to_TM @ theirs.T).T[:, 1:],
                               rtol=0, atol=1e-12 * scale)  # fmt: skip


def test_the_attitude_error_by_hand() -> None:
    """About one axis ``e = sin(a - a_sp)`` on that axis (the rotation between them is about
    it); equal attitudes give 0; the error does not see a yaw of 2 pi."""
    a = np.array([0.3, -0.2, 1.0])
    for axis in range(3):
        angles, sp = np.zeros((1, 3)), np.zeros((1, 3))
        angles[0, axis], sp[0, axis] = 0.25, -0.15
        want = np.zeros(3)
        want[axis] = np.sin(0.4)
        np.testing.assert_allclose(attitude_error(angles, sp)[0], want, atol=1e-15)
    np.testing.assert_allclose(attitude_error(a[None], a[None]), 0.0, atol=1e-15)
    wrapped = a + [0.0, 0.0, 2 * np.pi]
    np.testing.assert_allclose(attitude_error(wrapped[None], a[None]), 0.0, atol=1e-15)


def test_a_rate_is_damped_and_the_hover_thrust_shared() -> None:
    """At the setpoint with a body rate ``w`` the moment is ``I (-kd w) + w x I w`` (by hand
    for ``w = (1, 2, 0)``: the gyroscopic term ``(0, 0, (Iy - Ix) 2)``); level at the
    hover thrust every rotor gets ``u_bar``."""
    ctl = AttitudeController.for_airframe(QBALL)
    p, (_, kd) = ctl.params, ctl.gains
    x = np.zeros((1, 12))
    x[0, 9:12] = [1.0, 2.0, 0.0]
    M = ctl.wrench(x, np.zeros((1, 3)), [p.m * p.g])[0, 1:]
    np.testing.assert_allclose(M, [-kd * p.Ix, -2 * kd * p.Iy, 2 * (p.Iy - p.Ix)], atol=1e-15)
    u = rotor_inputs(hover(1)[0], np.zeros((1, 3)), [p.m * p.g], p, ctl.gains, (0.0, 1.0))
    np.testing.assert_allclose(u, QBALL.hover_input, rtol=1e-14)


def test_a_held_roll_setpoint_is_reached_and_held(plant: Plant) -> None:
    """Roll 0.1 rad held (15 samples of 0.2 s at 500 Hz) on the builtin plant with the
    Qball-X4's rotor lag: within 1 % of it from 2 s on, pitch and yaw left alone; the
    other agent, level at the hover thrust, holds its altitude and position."""
    ctl = AttitudeController.for_airframe(QBALL)
    x, rotor = hover(2)
    x0 = x.copy()
    sp = np.array([[0.1, 0.0, 0.0], [0.0, 0.0, 0.0]])
    thrust = np.full(2, QBALL.mass * 9.81)
    roll = []
    for _ in range(15):
        x, rotor = fly(plant, ctl, x, rotor, sp, thrust, np.ones((2, 4)), 100,
                       rotor_tau=QBALL.motor_time_constant)  # fmt: skip
        roll.append(x[0, 3])
    assert np.abs(np.array(roll[10:]) - 0.1).max() < 1e-3
    assert np.abs(x[0, 4:6]).max() < 1e-9
    np.testing.assert_allclose(x[1], x0[1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rotor[1], QBALL.hover_input, rtol=1e-12)


@pytest.mark.parametrize("axis", [0, 2])
def test_a_small_step_follows_the_linearised_loop(plant: Plant, axis: int) -> None:
    """A 0.01 rad roll or yaw step answers as ``kp / (tau_m s^3 + s^2 + kd s + kp)`` (the PD
    loop through the rotors' lag, by hand), within 1 % of the step: the difference is the
    loop's sampling at 500 Hz (0.37 %) and the nonlinearity."""
    ctl = AttitudeController.for_airframe(QBALL)
    (kp, kd), tau = ctl.gains, QBALL.motor_time_constant
    x, rotor = hover(1)
    sp = np.zeros((1, 3))
    sp[0, axis] = 0.01
    t = np.arange(601) * H_INNER  # scipy's step starts at t[0]
    got = [x[0, 3 + axis]]
    for _ in t[1:]:
        x, rotor = fly(plant, ctl, x, rotor, sp, [QBALL.mass * 9.81], np.ones((1, 4)), 1,
                       rotor_tau=tau)  # fmt: skip
        got.append(x[0, 3 + axis])
    want = scipy.signal.step(([kp], [tau, 1.0, kd, kp]), T=t)[1]
    err = np.abs(np.array(got) / 0.01 - want).max()
    assert 1e-4 < err < 0.01  # some difference (sampled), small


@pytest.mark.parametrize("tau", [0.005, 0.072, 1.0 / 15.0, 0.5])
def test_the_damped_gains_rule(tau: float) -> None:
    """The closed loop's poles (np.roots) all have real part ``-1 / (3 tau)``, damping at
    least 0.5 and exactly 0.5 for the pair; random gains with all poles damped at 0.5 or
    more never decay faster (their poles sum to ``-1 / tau``)."""
    kp, kd = damped_gains(tau)
    r = np.roots([tau, 1.0, kd, kp])
    np.testing.assert_allclose(r.real, -1.0 / (3.0 * tau), rtol=1e-6)
    zeta = -r.real / np.abs(r)
    assert zeta.min() == pytest.approx(0.5, rel=1e-9) and zeta.max() == pytest.approx(1.0)
    rng = np.random.default_rng(3)
    for kp2, kd2 in zip(kp * 10 ** rng.uniform(-2, 2, 500), kd * 10 ** rng.uniform(-2, 2, 500),
                        strict=True):  # fmt: skip
        r2 = np.roots([tau, 1.0, kd2, kp2])
        if (r2.real < 0).all() and (-r2.real / np.abs(r2) >= 0.5).all():
            assert -r2.real.max() <= 1.0 / (3.0 * tau) * (1 + 1e-9)
    assert damped_gains(1.0 / 15.0) == pytest.approx((100.0 / 3.0, 10.0))


def test_the_built_in_airframes_carry_their_loops() -> None:
    """RotorPy's published gains for the Crazyflie and the Hummingbird, the rule's for the
    Qball-X4; each an identified [attitude_loop] that parses."""
    assert builtin_airframe("crazyflie").attitude_gains == (310.0, 57.0)
    assert builtin_airframe("hummingbird").attitude_gains == (544.0, 46.64)
    assert QBALL.attitude_gains == pytest.approx(damped_gains(QBALL.motor_time_constant))
    for name in ("qball-x4", "hummingbird", "crazyflie"):
        loop = builtin_airframe(name).attitude_loop
        assert loop is not None and "identify_attitude_loop.py" in loop.source
        assert all(0.5 < k < 1.5 for k in loop.gain)


CASES = [("crazyflie", 1.0, 1.0), ("crazyflie", 1.5, 0.8), ("hummingbird", 1.0, 1.2),
         ("qball-x4", 0.0, 1.1)]  # fmt: skip


@pytest.mark.parametrize(("name", "lag", "gain"), CASES)
def test_the_linearisation_is_the_jacobian_of_the_plant_under_the_loop(
    name: str, lag: float, gain: float
) -> None:
    """``attitude_loop_linearization``'s transfer functions from the setpoints and the
    thrust to the 12 states equal those of the central-difference Jacobian of eqs. (3)-(14)
    (``dynamics``, the rotors ``gain`` times as strong as believed) under the controller,
    with the rotors lagging by ``lag`` times the airframe's (0: none), at 6 frequencies."""
    af = builtin_airframe(name)
    p, tau = af.params(0.05, 1.0), lag * af.motor_time_constant
    ctl = AttitudeController.for_airframe(af, 0.05)
    hover_u = np.full(4, af.hover_input)
    eta = np.full(4, gain)

    def rates(s: np.ndarray, v: np.ndarray) -> np.ndarray:
        x, sp, ft = s[:12], np.array([v[0], v[1], 0.0]), p.m * p.g + v[2]
        u = ctl.rotor_inputs(x[None], sp[None], np.array([ft]))[0]
        if tau == 0:
            return dynamics(x, u, p, eta)
        return np.concatenate([dynamics(x, s[12:], p, eta), (u - s[12:]) / tau])

    s0 = np.concatenate([[0, 0, 1.0], np.zeros(9)] + ([hover_u / gain] if tau else []))
    n, h = len(s0), 1e-6
    v0 = np.array([0.0, 0.0, p.m * p.g / gain - p.m * p.g])  # the thrust of the plant's hover
    A = np.column_stack(
        [(rates(s0 + h * e, v0) - rates(s0 - h * e, v0)) / (2 * h) for e in np.eye(n)]
    )
    B = np.column_stack(
        [(rates(s0, v0 + h * e) - rates(s0, v0 - h * e)) / (2 * h) for e in np.eye(3)]
    )
    A_lin, B_lin = attitude_loop_linearization(p, af.attitude_gains, tau, gain)
    for s in (0.3j, 1j, 3j, 10j, 30j, 2 + 5j):
        want = np.linalg.solve(s * np.eye(n) - A, B)[:12]
        got = np.linalg.solve(s * np.eye(len(A_lin)) - A_lin, B_lin)[:12]
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-7 * np.abs(want).max())


def test_bad_arguments_are_named(plant: Plant) -> None:
    ctl = AttitudeController.for_airframe(QBALL)
    x, rotor = hover(2)
    sp, ft, eta = np.zeros((2, 3)), np.ones(2), np.ones((2, 4))
    for args, name in (
        ((x[:, :11], sp, ft), "x"),
        ((x, sp[:, :2], ft), "attitude_sp"),
        ((x, sp[:1], ft), "attitude_sp"),
        ((x, sp, np.ones(3)), "thrust"),
        ((x, sp, [1.0, np.nan]), "thrust"),
        ((x[0], sp, ft), "x"),
    ):
        with pytest.raises(ValueError, match=f"^{name} must be"):
            ctl.rotor_inputs(*args)
    for kwargs, name in (
        ({"rotor": rotor[:, :3]}, "rotor"),
        ({"effectiveness": eta[:1]}, "effectiveness"),
        ({"n_inner": -1}, "n_inner"),
        ({"n_inner": 1.5}, "n_inner"),
        ({"h_inner": 0.0}, "h_inner"),
        ({"accel": np.zeros((2, 3))}, "accel"),
    ):
        args = {"rotor": rotor, "effectiveness": eta, "n_inner": 1} | kwargs
        with pytest.raises(ValueError, match=f"^{name} must be"):
            fly(plant, ctl, x, args.pop("rotor"), sp, ft, args.pop("effectiveness"), **args)
    for gains, limits, name in (((-1.0, 1.0), (0, 1), "gains"), ((1.0, 1.0), (1, 0), "rotor_")):
        with pytest.raises(ValueError, match=f"^{name}"):
            AttitudeController(QBALL.params(), gains, limits)
    with pytest.raises(ValueError, match="^tau_m"):
        damped_gains(0.0)
