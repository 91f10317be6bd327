"""The setpoint design's attitude setpoint (:class:`Setpoint`) as two autopilots take it:
RotorPy 3.0.0's ``cmd_ctatt`` control and cflib's ``Commander.send_setpoint`` (the
Crazyflie's legacy RPYT commander).

Our conventions
---------------
World frame: x, y horizontal, z up. Body frame FLU: x forward, y left, z up. Attitude: ZYX
Euler angles, roll phi about body x, pitch theta about body y, yaw psi about z, rotating
body -> world as ``R = Rz(psi) Ry(theta) Rx(phi)``. The thrust acts along body z, so at
``psi = 0`` its direction is ``(sin theta cos phi, -sin phi, cos theta cos phi)``: in the
linear hover model ``vx' = g theta`` and ``vy' = -g phi`` (positive pitch tilts the nose
down and accelerates +x, positive roll accelerates -y). A positive yaw rate turns
counter-clockwise seen from above.

RotorPy 3.0.0 (``rotorpy/vehicles/multirotor.py``)
--------------------------------------------------
The same frames, read from its code: ``weight = [0, 0, -m g]`` (l. 165) and ``v' = (weight +
R F_B) / m`` (l. 296, 306): world z up; each rotor pushes ``[0, 0, k_eta w^2]`` in the body
frame (l. 341) with ``R = Rotation.from_quat(q)`` body -> world (l. 278): body z up; its
SE(3) laws put the heading on body x (``c1_des = [1, 0, 0]``, l. 425), so y is left.
``cmd_ctatt`` (l. 437-450) takes ``cmd_thrust`` [N] and ``R_des =
Rotation.from_quat(cmd_q)`` (scipy's scalar-last ``[x, y, z, w]``), compared with R as
``e_R = vee(R_des^T R - R^T R_des) / 2``: ``cmd_q`` is body -> world. It has no rate
feed-forward (its D term drives the body rates to 0), so ``yaw_rate`` is not used.

cflib and the Crazyflie firmware
--------------------------------
Read at bitcraze/crazyflie-lib-python 0417fba4c4e5 (2026-07-27) and
bitcraze/crazyflie-firmware 2a18fc299d7b (2026-08-21); firmware paths under ``src/``.

* ``send_setpoint(roll, pitch, yawrate, thrust)`` packs ``<fffH`` of ``(roll, -pitch,
  yawrate, thrust)`` (``cflib/crazyflie/commander.py:96``): deg, deg, deg/s, uint16
  (l. 84-89). Its client x-mode (l. 91-92, off by default, l. 66) is assumed off.
* ``modules/src/crtp_commander_rpyt.c``, default modes (roll, pitch ANGLE, yaw RATE,
  l. 71-73; x-mode, no rotation, ``modules/interface/commander.h:33``): ``attitude.roll =
  roll`` (l. 194), ``attitude.pitch`` = the received pitch, cflib's ``-pitch`` (l. 204),
  ``attitudeRate.yaw = -yawrate``, "legacy rate input is inverted" (l. 215).
* ``modules/src/controller/controller_pid.c`` tracks them (l. 125-131, rate yaw integrated
  into the yaw setpoint, l. 88) against the estimate's legacy attitude, "pitch is inverted"
  (``modules/interface/stabilizer_types.h:178``): the Kalman filter writes our ZYX angles of
  its body -> world quaternion (world z up) as ``roll = phi``, ``pitch = -theta``, ``yaw =
  psi`` in degrees (``modules/src/kalman_core/kalman_core.c:800-808``).

Hence cflib's ``roll = deg(phi)``, ``pitch = deg(theta)`` (cflib's negation and the legacy
inversion cancel: positive pitch flies forward) and ``yawrate = -deg(yaw_rate)`` (a positive
cflib yawrate turns clockwise). The heading ``yaw`` is not sent (rate mode): the caller
closes the yaw loop through ``yaw_rate``.

The thrust: 0 below 1000 (and until a first 0 unlocks it), capped at 60000
(``crtp_commander_rpyt.c:38-39, 128-139``; not enforced here); the controller passes it on
(``controller_pid.c:122``) as every motor's base command before the attitude mix ``m_i =
thrust -+ roll/2 -+ pitch/2 -+ yaw`` (``modules/src/power_distribution_quadrotor.c:86-92``).
The battery compensation then remaps it (``modules/src/stabilizer.c:257``): with
``CONFIG_ENABLE_THRUST_BAT_COMPENSATED`` (``Kconfig:86-89``, default on the CF2) each motor
gives ``cmd / 65535 * THRUST_MAX`` [N] since 2025.09, 0 below ``THRUST_MIN``
(``drivers/src/motors.c:198-202``; 0.12 N and 0.0128 N with the 2.1+ or legacy propellers,
``platform/interface/platform_defaults_cf2.h:67-92``): the curve ``(0, THRUST_MAX / 65535,
0)``. Without it the command is the PWM duty that the ``crazyflie`` airframe's Förster curve
describes. No roll or pitch limit lies on this path (the 20 deg ``rLimit``, ``pLimit`` of
``modules/src/controller/position_controller_pid.c:254-255`` are the velocity modes');
none is enforced here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from numbers import Real
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from uavmpc.airframe import ThrustCurve
from uavmpc.model import NU

_UNITS = {"roll": "rad", "pitch": "rad", "yaw": "rad", "yaw_rate": "rad/s", "thrust": "N"}


def _number(name: str, value: object, unit: str, nonnegative: bool = False) -> float:
    """``value`` as a float, else ValueError naming ``name`` and what is allowed."""
    x = float(value) if isinstance(value, Real) and not isinstance(value, bool) else math.nan
    if not math.isfinite(x) or (nonnegative and x < 0):
        allowed = "a finite number >= 0" if nonnegative else "a finite number"
        raise ValueError(f"{name} must be {allowed} [{unit}], got {value!r}")
    return x


@dataclass(frozen=True)
class Setpoint:
    """One attitude setpoint of the setpoint design, in our conventions (module docstring).

    Attributes
    ----------
    roll : float
        phi [rad], about body x; positive accelerates -y.
    pitch : float
        theta [rad], about body y; positive tilts the nose down and accelerates +x.
    yaw : float
        psi [rad], the heading to hold.
    yaw_rate : float
        [rad/s], positive counter-clockwise seen from above.
    thrust : float
        The collective thrust [N] along body z, >= 0.

    Raises
    ------
    ValueError
        A field that is not a finite number, or a negative thrust; the message names it.
    """

    roll: float
    pitch: float
    yaw: float
    yaw_rate: float
    thrust: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            checked = _number(f"Setpoint.{f.name}", value, _UNITS[f.name], f.name == "thrust")
            object.__setattr__(self, f.name, checked)


def to_rotorpy_ctatt(sp: Setpoint) -> dict[str, Any]:
    """RotorPy 3.0.0's ``cmd_ctatt`` control of ``sp``: ``cmd_thrust`` [N] and ``cmd_q``, the
    body -> world quaternion ``[qx, qy, qz, qw]`` of (roll, pitch, yaw). ``yaw_rate`` is not
    used (``cmd_ctatt`` takes none)."""
    q = Rotation.from_euler("ZYX", [sp.yaw, sp.pitch, sp.roll]).as_quat()
    return {"cmd_thrust": sp.thrust, "cmd_q": np.asarray(q, dtype=float)}


def _rotor_thrust(cmd: float, curve: ThrustCurve) -> float:
    c0, c1, c2 = curve.coefficients
    return c0 + c1 * cmd + c2 * cmd * cmd


def _curve(curve: object) -> ThrustCurve:
    if not isinstance(curve, ThrustCurve):
        raise ValueError(f"curve must be a uavmpc.airframe.ThrustCurve (an airframe's "
                         f"[thrust_curve]), got {curve!r}")  # fmt: skip
    return curve


def thrust_of_command(cmd: float, curve: ThrustCurve) -> float:
    """The collective thrust [N] of the 16-bit command ``cmd`` on all rotors.

    Raises
    ------
    ValueError
        ``cmd`` not a number in ``[0, curve.command_max]``.
    """
    top = _curve(curve).command_max
    value = _number("cmd", cmd, "16-bit command")
    if not 0 <= value <= top:
        raise ValueError(f"cmd must be within [0, {top}], got {cmd!r}")
    return NU * _rotor_thrust(value, curve)


def cflib_thrust_command(thrust: float, curve: ThrustCurve) -> tuple[int, bool]:
    """The 16-bit command for the collective ``thrust`` [N], and whether it was clipped.

    Each rotor's share ``thrust / 4`` inverts ``c0 + c1 cmd + c2 cmd^2`` on its rising
    branch (the positive root, ``2 d / (c1 + sqrt(c1^2 + 4 c2 d))`` with ``d = T_i - c0``,
    also for ``c2 = 0``), rounded to the nearest integer; a thrust beyond what the curve
    gives over ``[0, command_max]`` gets the end command and ``clipped = True``.

    Raises
    ------
    ValueError
        ``thrust`` not a finite number >= 0.
    """
    top = _curve(curve).command_max
    per_rotor = _number("thrust", thrust, "N", nonnegative=True) / NU
    if per_rotor < _rotor_thrust(0, curve):
        return 0, True
    if per_rotor > _rotor_thrust(top, curve):
        return top, True
    c0, c1, c2 = curve.coefficients
    d = per_rotor - c0
    cmd = 2 * d / (c1 + math.sqrt(max(c1 * c1 + 4 * c2 * d, 0.0)))
    return min(max(round(cmd), 0), top), False


def to_cflib_setpoint(sp: Setpoint, curve: ThrustCurve) -> tuple[float, float, float, int]:
    """The arguments of cflib's ``Commander.send_setpoint(roll, pitch, yawrate, thrust)``
    for ``sp`` (module docstring): ``deg(roll)``, ``deg(pitch)``, ``-deg(yaw_rate)`` [deg/s]
    and :func:`cflib_thrust_command` of ``sp.thrust`` (its clipping flag dropped). The
    heading ``sp.yaw`` is not sent."""
    cmd, _ = cflib_thrust_command(sp.thrust, curve)
    return math.degrees(sp.roll), math.degrees(sp.pitch), -math.degrees(sp.yaw_rate), cmd
