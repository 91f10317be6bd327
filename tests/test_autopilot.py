"""uavmpc.autopilot against the conventions as their sources state them: RotorPy 3.0.0's own
``Multirotor`` (run, not re-implemented) and, for cflib, the chain of sign changes that
crazyflie-lib-python and crazyflie-firmware apply (each step cited; see the module's
docstring for the commits). No hardware."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from uavmpc.airframe import ThrustCurve, builtin_airframe
from uavmpc.autopilot import (
    Setpoint,
    cflib_thrust_command,
    thrust_of_command,
    to_cflib_setpoint,
    to_rotorpy_ctatt,
)

AIRFRAME = builtin_airframe("crazyflie")
CURVE = AIRFRAME.thrust_curve
#: Förster 2015's per-motor fit [N] (c0, c1, c2), typed here, not read from the TOML.
FORSTER = (5.484560e-4, 1.032633e-6, 2.130295e-11)
G = 9.81
#: Hover command of the 0.03 kg airframe, worked out by hand from FORSTER (0.073575 N a motor).
HOVER_PWM = 39131
LEVEL = dict(roll=0.0, pitch=0.0, yaw=0.0, yaw_rate=0.0, thrust=AIRFRAME.mass * G)


def sp(**kw: float) -> Setpoint:
    return Setpoint(**(LEVEL | kw))


def rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def our_rotation(s: Setpoint) -> np.ndarray:
    """Body -> world, ``Rz(psi) Ry(theta) Rx(phi)``, built by hand."""
    return rz(s.yaw) @ ry(s.pitch) @ rx(s.roll)


# --- the setpoint record --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [("roll", math.nan), ("pitch", math.inf), ("yaw", "0.1"), ("yaw_rate", -math.inf),
     ("thrust", -0.01), ("thrust", True)],
)  # fmt: skip
def test_a_bad_field_is_named_with_what_is_allowed(field, value):
    with pytest.raises(ValueError, match=rf"Setpoint\.{field} must be a finite number"):
        sp(**{field: value})


def test_a_setpoint_keeps_its_values_as_floats():
    s = sp(roll=np.float32(0.25), thrust=1)
    assert (s.roll, s.thrust) == (0.25, 1.0) and type(s.thrust) is float


# --- RotorPy cmd_ctatt ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def vehicle():
    pytest.importorskip("rotorpy", reason="RotorPy: pip install 'uavmpc[rotorpy]'")
    from rotorpy.vehicles.multirotor import Multirotor

    from uavmpc.sim.rotorpy_plant import quad_params

    return Multirotor(quad_params(AIRFRAME), control_abstraction="cmd_ctatt")


def state_at(rotation: np.ndarray) -> dict[str, np.ndarray]:
    q = Rotation.from_matrix(rotation).as_quat()  # scipy: [x, y, z, w], as RotorPy reads it
    zero = np.zeros(3)
    return {"x": zero, "v": zero, "q": q, "w": zero, "wind": zero, "rotor_speeds": np.zeros(4)}


@pytest.mark.parametrize("angles", [(0.1, -0.2, 0.7), (-0.3, 0.15, -2.5), (0.0, 0.0, 0.0)])
def test_the_quaternion_is_our_zyx_rotation_scalar_last(angles):
    s = sp(roll=angles[0], pitch=angles[1], yaw=angles[2])
    q = to_rotorpy_ctatt(s)["cmd_q"]
    assert q.shape == (4,) and math.isclose(np.linalg.norm(q), 1.0)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), our_rotation(s), atol=1e-12)
    if angles == (0.0, 0.0, 0.0):
        np.testing.assert_allclose(q, [0, 0, 0, 1])


def test_the_thrust_direction_has_our_models_signs():
    """Positive pitch -> +x (``vx' = g theta``), positive roll -> -y (``vy' = -g phi``)."""
    a = 0.05
    for kw, axis, sign in (({"pitch": a}, 0, 1), ({"roll": a}, 1, -1)):
        ctl = to_rotorpy_ctatt(sp(**kw))
        thrust_dir = Rotation.from_quat(ctl["cmd_q"]).as_matrix() @ [0, 0, 1]
        acc = ctl["cmd_thrust"] * thrust_dir / AIRFRAME.mass
        assert acc[axis] == pytest.approx(sign * G * a, rel=1e-2)
        assert abs(acc[1 - axis]) < 1e-12


@pytest.mark.parametrize("angles", [(0.1, -0.2, 0.7), (-0.25, 0.1, -2.0)])
def test_rotorpy_at_the_commanded_attitude_mixes_no_moment(vehicle, angles):
    s = sp(roll=angles[0], pitch=angles[1], yaw=angles[2], thrust=0.35)
    ctl = to_rotorpy_ctatt(s)
    w = vehicle.get_cmd_motor_speeds(state_at(our_rotation(s)), ctl)
    np.testing.assert_allclose(w, np.full(4, w.mean()), rtol=1e-9)  # no differential part
    assert vehicle.k_eta * np.sum(w**2) == pytest.approx(0.35)
    off = vehicle.get_cmd_motor_speeds(state_at(our_rotation(sp(roll=angles[0] + 0.05))), ctl)
    assert np.ptp(off) > 1.0  # the check sees an attitude error when there is one


@pytest.mark.parametrize(("kw", "axis"), [({"roll": 0.05}, 0), ({"pitch": 0.05}, 1)])
def test_rotorpy_turns_toward_a_small_command_from_level(vehicle, kw, axis):
    w = vehicle.get_cmd_motor_speeds(state_at(np.eye(3)), to_rotorpy_ctatt(sp(**kw)))
    _, moment = vehicle.compute_body_wrench(np.zeros(3), w, np.zeros(3))
    assert moment[axis] > 0  # about +x: roll grows; about +y: pitch grows
    assert abs(moment[1 - axis]) < 1e-9 * abs(moment[axis]) + 1e-15
    y = np.array([r[1] for r in AIRFRAME.rotor_positions])  # and by hand: sum y_i T_i
    if axis == 0:
        assert float(y @ (vehicle.k_eta * w**2)) == pytest.approx(moment[0])


# --- cflib send_setpoint --------------------------------------------------------------------
def firmware_tracks(roll: float, pitch: float, yawrate: float) -> tuple[float, float, float]:
    """The (phi, theta, psi') in our ZYX angles [deg] that the Crazyflie tracks for cflib's
    ``send_setpoint(roll, pitch, yawrate, _)``, step by step."""
    wire = (roll, -pitch, yawrate)  # cflib/crazyflie/commander.py:96 packs -pitch
    legacy = (wire[0], wire[1], -wire[2])  # crtp_commander_rpyt.c:194, 204, 215 (yaw inverted)
    # the PID controller tracks these against kalman_core.c:806-808 (roll, -pitch, yaw) of our
    # angles and integrates the yaw rate into the yaw setpoint (controller_pid.c:88):
    return legacy[0], -legacy[1], legacy[2]


def test_the_angles_go_in_degrees():
    roll, pitch, yawrate, _ = to_cflib_setpoint(sp(roll=0.1, pitch=-0.2, yaw_rate=0.3), CURVE)
    assert (roll, pitch, yawrate) == pytest.approx((5.729578, -11.459156, -17.188734))


def test_cflib_roll_keeps_its_sign():
    """commander.py:96 sends roll as is; rpyt.c:194; kalman_core.c:806 roll = phi."""
    args = to_cflib_setpoint(sp(roll=0.1), CURVE)
    assert args[0] > 0 and firmware_tracks(*args[:3])[0] == pytest.approx(math.degrees(0.1))


def test_cflib_pitch_keeps_its_sign():
    """commander.py:96 sends -pitch; rpyt.c:204 keeps it; kalman_core.c:807 pitch = -theta."""
    args = to_cflib_setpoint(sp(pitch=0.1), CURVE)
    assert args[1] > 0 and firmware_tracks(*args[:3])[1] == pytest.approx(math.degrees(0.1))


def test_cflib_yaw_rate_is_inverted():
    """rpyt.c:215 attitudeRate.yaw = -yawrate; kalman_core.c:808 yaw = psi, counter-clockwise."""
    args = to_cflib_setpoint(sp(yaw_rate=0.3), CURVE)
    assert args[2] < 0 and firmware_tracks(*args[:3])[2] == pytest.approx(math.degrees(0.3))


def test_cflib_does_not_send_the_heading():
    assert to_cflib_setpoint(sp(yaw=1.2), CURVE) == to_cflib_setpoint(sp(yaw=0.0), CURVE)


# --- the thrust command ---------------------------------------------------------------------
def test_the_crazyflie_airframe_carries_forsters_curve():
    assert CURVE.coefficients == FORSTER and CURVE.command_max == 65535
    assert "Förster" in CURVE.source


def test_forsters_curve_matches_bitcrazes_own_table():
    """crazyflie-firmware docs/functional-areas/pwm-to-thrust.md (2015): collective grams at
    PWM %; a curve in grams or of the whole vehicle would be off by far more than 10 %."""
    for percent, grams in ((37.5, 17.3), (50, 24.4), (62.5, 32.8), (75, 41.7), (93.75, 57.9)):
        got = thrust_of_command(percent / 100 * 65535, CURVE) / G * 1000
        assert got == pytest.approx(grams, rel=0.1)


def test_hover_thrust_maps_to_the_hover_pwm_found_by_hand():
    c0, c1, c2 = FORSTER
    lo, hi, target = 0.0, 65535.0, AIRFRAME.mass * G / 4
    for _ in range(60):  # bisection on the per-motor curve, not the module's root
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if c0 + c1 * mid + c2 * mid * mid < target else (lo, mid)
    assert round(lo) == HOVER_PWM
    assert cflib_thrust_command(AIRFRAME.mass * G, CURVE) == (HOVER_PWM, False)
    assert to_cflib_setpoint(sp(), CURVE)[3] == HOVER_PWM


@pytest.mark.parametrize("curve", [CURVE, ThrustCurve((0.0, 0.12 / 65535, 0.0))])
def test_the_command_round_trips_within_one_pwm_step(curve):
    lo, hi = thrust_of_command(0, curve), thrust_of_command(65535, curve)
    for thrust in np.linspace(lo, hi, 201):
        cmd, clipped = cflib_thrust_command(float(thrust), curve)
        step = thrust_of_command(min(cmd + 1, 65535), curve) - thrust_of_command(cmd, curve)
        assert not clipped and abs(thrust_of_command(cmd, curve) - thrust) <= 0.5 * step + 1e-12


def test_the_battery_compensated_firmwares_linear_curve():
    """motors.c:198 since 2025.09: each motor cmd / 65535 * 0.12 N."""
    linear = ThrustCurve((0.0, 0.12 / 65535, 0.0))
    assert cflib_thrust_command(AIRFRAME.mass * G, linear) == (40181, False)
    assert cflib_thrust_command(0.0, linear) == (0, False)


def test_the_ends_clip_and_say_so():
    at_zero, at_top = thrust_of_command(0, CURVE), thrust_of_command(65535, CURVE)
    assert at_zero == pytest.approx(4 * FORSTER[0]) and at_top == pytest.approx(0.638859)
    assert cflib_thrust_command(0.0, CURVE) == (0, True)  # below c0: the curve's floor
    assert cflib_thrust_command(at_zero, CURVE) == (0, False)
    assert cflib_thrust_command(at_top, CURVE) == (65535, False)
    assert cflib_thrust_command(1.0, CURVE) == (65535, True)
    assert to_cflib_setpoint(sp(thrust=1.0), CURVE)[3] == 65535


@pytest.mark.parametrize(
    ("call", "name"),
    [(lambda: cflib_thrust_command(math.nan, CURVE), "thrust"),
     (lambda: cflib_thrust_command(-1.0, CURVE), "thrust"),
     (lambda: thrust_of_command(65536, CURVE), "cmd"),
     (lambda: thrust_of_command(-1, CURVE), "cmd"),
     (lambda: to_cflib_setpoint(sp(), None), "curve")],
)  # fmt: skip
def test_bad_thrust_input_is_named(call, name):
    with pytest.raises(ValueError, match=rf"^{name} must be"):
        call()
