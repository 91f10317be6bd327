"""Airframes as data: a quadrotor's mass, inertia, rotor layout, coefficients, motor time
constant, rotor limits and the bounds of X (16)-(17), from which the model of Section II
(eq. 13's mixer, the hover input, eq. 15) and the MPC design's bounds follow.

An airframe is a TOML table (``[airframe]`` of a scenario, or a file of its own named by
``airframe = "FILE.toml"``) or a built-in name (:data:`BUILTIN_AIRFRAMES`):

``qball-x4`` (the default)
    The paper's Quanser Qball-X4, Table I as reconstructed (``shared/paper/
    RECONSTRUCTION.md``), on its plus configuration: the paper exactly reproduced.
``hummingbird``, ``crazyflie``
    The AscTec Hummingbird and the Bitcraze Crazyflie 2.0 with RotorPy 3.0.0's published
    values (``rotorpy/vehicles/hummingbird_params.py`` and ``crazyflie_params.py``, MIT;
    their own sources are cited there), on RotorPy's x layout.

The rotors are described one of two ways:

* as the model sees them: ``thrust_coefficient`` K and ``moment_coefficient`` K_psi per unit
  input (``T_i = K u_i``, yaw moment ``d_i K_psi u_i``) and ``rotor_limits`` on u;
* as a thrust stand or RotorPy sees them: ``thrust_per_speed2`` k_eta and
  ``moment_per_speed2`` k_m (``T = k_eta w^2``, ``M = k_m w^2``) and ``rotor_speed_limits``
  [rad/s]; the input is then ``u = (w / w_max)^2``, so ``K = k_eta w_max^2``, ``K_psi = k_m
  w_max^2`` and the limits on u are ``(w_min / w_max)^2`` and 1.

``input_bound`` is the band ``|u - u_bar|`` the QP allows; without it, the widest band
about the hover input that the rotor limits leave. ``aero`` holds RotorPy's drag and lift
coefficients, which only the RotorPy plant reads (the model has none).

Three tables describe the vehicle's own attitude loop, for the setpoint design:

* ``attitude_gains = [kp, kd]``: the vehicle's attitude controller, RotorPy's ``cmd_ctatt``
  law ``M = I (-kp e_R - kd w) + w x I w`` (``kp_att``, ``kd_att``): the truth that the
  simulated vehicles fly (default RotorPy's, 3000 and 360);
* ``[attitude_loop]``: the closed loop as the setpoint design predicts it, identified from
  step responses (``docs/identify_attitude_loop.py``): per axis (roll, pitch, yaw) the
  ``time_constant`` [s], ``damping`` and ``gain`` of ``a'' + 2 zeta a' / T + a / T^2 = k
  a_sp / T^2``, and the collective thrust's first-order ``thrust_time_constant`` [s];
* ``[thrust_curve]``: the 16-bit thrust command of a Crazyflie-like autopilot, each rotor's
  thrust ``c0 + c1 cmd + c2 cmd^2`` [N] for ``cmd`` in ``[0, command_max]``.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from uavmpc.model import NU, QuadrotorParams

#: RotorPy's aerodynamic coefficients (``rotorpy/vehicles/multirotor.py``): parasitic drag
#: per body axis, rotor drag, induced inflow, translational lift and flapping.
AERO_KEYS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")
#: The airframes shipped with the package (``uavmpc/airframes/NAME.toml``).
BUILTIN_AIRFRAMES = ("qball-x4", "hummingbird", "crazyflie")
DEFAULT_AIRFRAME = "qball-x4"
#: The rotor speed at u = 1 of an airframe given by its model coefficients alone [rad/s]:
#: only RotorPy reads it, and only as the unit of its rotor speeds (the thrust is K u).
NOMINAL_ROTOR_SPEED = 1000.0


class FieldError(ValueError):
    """A file or table has a wrong field: the base of :class:`AirframeError` and
    ``scenarios.ScenarioError``.

    Attributes
    ----------
    source : str
        The file (or table) it came from.
    key : str
        The field (a dotted key in a scenario).
    problem : str
        What is wrong and what is allowed.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        super().__init__(f"{source}: {key}: {problem}")
        self.source, self.key, self.problem = source, key, problem

    def __reduce__(self) -> tuple[type, tuple[str, str, str]]:
        return type(self), (self.source, self.key, self.problem)  # across processes


class AirframeError(FieldError):
    """An airframe (file or table) has a missing, unknown or invalid field
    (:class:`FieldError`'s attributes)."""


#: RotorPy's default attitude gains ``kp_att``, ``kd_att`` (``rotorpy/vehicles/multirotor.py``)
ROTORPY_ATTITUDE_GAINS = (3000.0, 360.0)
#: The axes of :class:`AttitudeLoop`.
ATTITUDE_AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class AttitudeLoop:
    """The vehicle's closed attitude loop as a second-order response per axis, ``a'' + 2
    zeta a' / T + a / T^2 = k a_sp / T^2``, and its thrust as a first-order lag.

    Attributes
    ----------
    time_constant, damping, gain : 3 floats each
        ``T`` [s], ``zeta`` and ``k`` of roll, pitch and yaw (:data:`ATTITUDE_AXES`).
    thrust_time_constant : float
        The collective thrust's lag behind its command [s].
    source : str
        How they were obtained.
    """

    time_constant: tuple[float, float, float]
    damping: tuple[float, float, float]
    gain: tuple[float, float, float]
    thrust_time_constant: float
    source: str = ""


@dataclass(frozen=True)
class ThrustCurve:
    """An autopilot's integer thrust command: each rotor's thrust ``c0 + c1 cmd + c2 cmd^2``
    [N] at command ``cmd`` in ``[0, command_max]`` (the Crazyflie's 16-bit PWM).

    Attributes
    ----------
    coefficients : (c0, c1, c2)
    command_max : int
    source : str
    """

    coefficients: tuple[float, float, float]
    command_max: int = 65535
    source: str = ""


@dataclass(frozen=True)
class Airframe:
    """One quadrotor airframe (the module docstring says how a file describes it).

    Attributes
    ----------
    name, source : str
        Its name and where its values come from.
    mass : float
        [kg].
    inertia : (Ixx, Iyy, Izz)
        Principal moments of inertia about the body axes [kg m^2].
    rotor_positions : 4 pairs
        Each rotor's body ``(x, y)`` [m] (x forward, y left); the centre of mass at their
        centroid.
    rotor_directions : 4 of +1 / -1
        The sign of each rotor's reaction moment about body z.
    thrust_coefficient, moment_coefficient : float
        K [N] and K_psi [N m] per unit input.
    motor_time_constant : float
        [s] (eq. 14).
    rotor_limits : (u_min, u_max)
        The rotors' input range.
    rotor_speed_max : float
        The rotor speed at u = 1 [rad/s] (``u = (w / w_max)^2``).
    input_bound : float or None
        ``|u - u_bar|`` the QP allows; None: the widest band the rotor limits leave.
    tilt_bound : float
        ``|phi|, |theta|`` [rad] (16).
    speed_bounds : (horizontal, vertical)
        ``|vx|, |vy|`` and ``|vz|`` [m/s] (17).
    aero : 7 floats
        RotorPy's coefficients, :data:`AERO_KEYS` (the RotorPy plant only).
    attitude_gains : (kp, kd)
        The vehicle's attitude controller [1/s^2, 1/s] (the module docstring).
    attitude_loop : AttitudeLoop or None
        Its closed loop as identified; None: not identified (no setpoint design).
    thrust_curve : ThrustCurve or None
        The autopilot's thrust command; None: it takes newtons.
    """

    name: str
    mass: float
    inertia: tuple[float, float, float]
    rotor_positions: tuple[tuple[float, float], ...]
    rotor_directions: tuple[int, ...]
    thrust_coefficient: float
    moment_coefficient: float
    motor_time_constant: float
    rotor_limits: tuple[float, float]
    tilt_bound: float
    speed_bounds: tuple[float, float]
    rotor_speed_max: float = NOMINAL_ROTOR_SPEED
    input_bound: float | None = None
    aero: tuple[float, ...] = (0.0,) * len(AERO_KEYS)
    attitude_gains: tuple[float, float] = ROTORPY_ATTITUDE_GAINS
    attitude_loop: AttitudeLoop | None = None
    thrust_curve: ThrustCurve | None = None
    source: str = ""
    origin: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        where = self.origin or f"airframe {self.name!r}"
        for key in ("mass", "thrust_coefficient", "moment_coefficient", "motor_time_constant",
                    "tilt_bound", "rotor_speed_max"):  # fmt: skip
            _positive(where, key, getattr(self, key))
        for key, n in (("inertia", 3), ("speed_bounds", 2)):
            _positives(where, key, getattr(self, key), n)
        lo, hi = _numbers(where, "rotor_limits", self.rotor_limits, 2)
        if not 0 <= lo < hi:
            _fail(where, "rotor_limits", f"got {[lo, hi]}; allowed: 0 <= u_min < u_max")
        if not self.tilt_bound < np.pi / 2:
            _fail(where, "tilt_bound", f"got {self.tilt_bound!r}; allowed: (0, pi/2) rad")
        _positives(where, "attitude_gains", self.attitude_gains, 2)
        aero = _numbers(where, "aero", self.aero, len(AERO_KEYS))
        if min(aero) < 0:
            _fail(where, "aero", f"got {aero}; allowed: coefficients >= 0")
        try:
            self.params()
        except ValueError as err:
            _fail(where, "rotor_positions", str(err).removeprefix("QuadrotorParams: "))
        u_bar = self.hover_input
        if not lo < u_bar < hi:
            _fail(where, "rotor_limits", f"the hover input {u_bar:.4g} is not within {[lo, hi]}")
        if self.input_bound is not None:
            _positive(where, "input_bound", self.input_bound)
            if not (lo <= u_bar - self.input_bound and u_bar + self.input_bound <= hi):
                _fail(where, "input_bound", f"hover {u_bar:.4g} +- {self.input_bound:g} leaves "
                      f"the rotor limits {[lo, hi]}")  # fmt: skip

    @property
    def hover_input(self) -> float:
        """Each rotor's input at hover, ``m g / (4 K)``."""
        return float(self.params().hover_input()[0])

    @property
    def qp_input_bound(self) -> float:
        """The QP's ``|u - u_bar|`` bound: ``input_bound``, else the widest band about the
        hover input within the rotor limits."""
        if self.input_bound is not None:
            return self.input_bound
        lo, hi = self.rotor_limits
        return min(self.hover_input - lo, hi - self.hover_input)

    def state_bounds(self, yaw_bound: float) -> tuple[float, ...]:
        """The bounds of X (16)-(17) on phi, theta, psi, vx, vy, vz, with the design's yaw
        bound (the paper's 0.01 rad, the flight design's 0.1)."""
        vxy, vz = self.speed_bounds
        return (self.tilt_bound, self.tilt_bound, yaw_bound, vxy, vxy, vz)

    def params(
        self, Ts: float = QuadrotorParams.Ts, z_bar: float = QuadrotorParams.z_bar
    ) -> QuadrotorParams:
        """The model's :class:`~uavmpc.model.QuadrotorParams` at sampling time ``Ts`` and
        flight altitude ``z_bar``."""
        Ix, Iy, Iz = self.inertia
        return QuadrotorParams(
            m=self.mass, Ix=Ix, Iy=Iy, Iz=Iz, K=self.thrust_coefficient,
            K_psi=self.moment_coefficient, tau_m=self.motor_time_constant, Ts=Ts, z_bar=z_bar,
            rotor_positions=self.rotor_positions, rotor_directions=self.rotor_directions,
        )  # fmt: skip

    def with_changes(self, changes: dict[str, Any], origin: str = "") -> Airframe:
        """A copy with the fields of ``changes`` (TOML names, :func:`airframe_from_dict`'s),
        e.g. the truth of a ``[plant]`` table against the belief of the generated one."""
        data = self.to_dict()
        if any(k in changes for k in _SPEED_FORM):  # the rotors given anew, the other way
            data = {k: v for k, v in data.items() if k not in _MODEL_FORM}
        return airframe_from_dict({**data, **changes}, origin or self.origin)

    def to_dict(self) -> dict[str, Any]:
        """The airframe as a TOML table (the model's form of the rotors)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "origin"}
        d["aero"] = dict(zip(AERO_KEYS, self.aero, strict=True))
        for k in ("attitude_loop", "thrust_curve"):
            if d[k] is not None:
                d[k] = {f: v for f, v in dataclasses.asdict(d[k]).items() if v != ""}
        d = {k: _plain(v) for k, v in d.items() if v is not None}
        return d


# --- reading ---------------------------------------------------------------------------------
_REQUIRED = ("name", "mass", "inertia", "rotor_positions", "rotor_directions",
             "motor_time_constant", "tilt_bound", "speed_bounds")  # fmt: skip
_MODEL_FORM = ("thrust_coefficient", "moment_coefficient", "rotor_limits", "rotor_speed_max")
_SPEED_FORM = ("thrust_per_speed2", "moment_per_speed2", "rotor_speed_limits")
_OPTIONAL = ("input_bound", "aero", "attitude_gains", "attitude_loop", "thrust_curve", "source")
_KEYS = _REQUIRED + _MODEL_FORM + _SPEED_FORM + _OPTIONAL
#: The fields of an airframe's TOML table (a ``[plant]`` may change any of them)
AIRFRAME_FIELDS = _KEYS


def airframe_from_dict(data: dict[str, Any], origin: str = "") -> Airframe:
    """An :class:`Airframe` from its TOML table ``data`` (``origin``: where it came from,
    for the errors)."""
    where = origin or f"airframe {data.get('name', '?')!r}"
    if not isinstance(data, dict):
        _fail(where, "(table)", f"must be a table with keys {', '.join(_KEYS)}")
    for key in data:
        if key not in _KEYS:
            _fail(where, key, f"unknown field; allowed: {', '.join(_KEYS)}")
    for key in _REQUIRED:
        if key not in data:
            _fail(where, key, "missing")
    d = {k: data[k] for k in _REQUIRED + _OPTIONAL if k in data}
    d.update(_rotors(where, data))
    if "aero" in data:
        d["aero"] = _aero(where, data["aero"])
    if "attitude_gains" in data:
        d["attitude_gains"] = tuple(_numbers(where, "attitude_gains", data["attitude_gains"], 2))
    if "attitude_loop" in data:
        d["attitude_loop"] = _attitude_loop(where, data["attitude_loop"])
    if "thrust_curve" in data:
        d["thrust_curve"] = _thrust_curve(where, data["thrust_curve"])
    if not isinstance(d["name"], str) or not d["name"]:
        _fail(where, "name", f"got {d['name']!r}; allowed: a non-empty string")
    for key, n in (("inertia", 3), ("speed_bounds", 2)):
        d[key] = tuple(_numbers(where, key, d[key], n))
    d["rotor_positions"] = _layout(where, d["rotor_positions"])
    d["rotor_directions"] = _directions(where, d["rotor_directions"])
    return Airframe(**d, origin=where)


def _rotors(where: str, data: dict[str, Any]) -> dict[str, Any]:
    """K, K_psi, the limits on u and w_max, from either form of the rotors."""
    model = [k for k in _MODEL_FORM[:3] if k in data]
    speed = [k for k in _SPEED_FORM if k in data]
    if speed and (model or "rotor_speed_max" in data):
        _fail(where, (speed + model)[0], "give the rotors either by thrust_coefficient, "
              "moment_coefficient and rotor_limits, or by thrust_per_speed2, moment_per_speed2 "
              "and rotor_speed_limits, not both")  # fmt: skip
    form = _SPEED_FORM if speed else _MODEL_FORM[:3]
    for key in form:
        if key not in data:
            _fail(where, key, "missing")
    if not speed:
        out = {k: data[k] for k in _MODEL_FORM if k in data}
        out["rotor_limits"] = tuple(_numbers(where, "rotor_limits", data["rotor_limits"], 2))
        return out
    k_eta = _positive(where, "thrust_per_speed2", data["thrust_per_speed2"])
    k_m = _positive(where, "moment_per_speed2", data["moment_per_speed2"])
    w_lo, w_hi = _numbers(where, "rotor_speed_limits", data["rotor_speed_limits"], 2)
    if not 0 <= w_lo < w_hi:
        _fail(where, "rotor_speed_limits", f"got {[w_lo, w_hi]}; allowed: 0 <= w_min < w_max")
    return {
        "thrust_coefficient": k_eta * w_hi**2,
        "moment_coefficient": k_m * w_hi**2,
        "rotor_limits": ((w_lo / w_hi) ** 2, 1.0),
        "rotor_speed_max": float(w_hi),
    }


def _aero(where: str, table: Any) -> tuple[float, ...]:
    if not isinstance(table, dict):
        _fail(where, "aero", f"must be a table with keys {', '.join(AERO_KEYS)}")
    for key in table:
        if key not in AERO_KEYS:
            _fail(where, f"aero.{key}", f"unknown; allowed: {', '.join(AERO_KEYS)}")
    return tuple(_number(where, f"aero.{k}", table.get(k, 0.0)) for k in AERO_KEYS)


def _table(where: str, key: str, table: Any, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(table, dict):
        _fail(where, key, f"must be a table with keys {', '.join(keys)}")
    for k in table:
        if k not in keys:
            _fail(where, f"{key}.{k}", f"unknown; allowed: {', '.join(keys)}")
    for k in keys:
        if k not in table and k != "source":
            _fail(where, f"{key}.{k}", "missing")
    return table


_LOOP_KEYS = ("time_constant", "damping", "gain", "thrust_time_constant", "source")


def _attitude_loop(where: str, table: Any) -> AttitudeLoop:
    t = _table(where, "attitude_loop", table, _LOOP_KEYS)
    per_axis = {}
    for k in _LOOP_KEYS[:3]:
        _positives(where, f"attitude_loop.{k}", t[k], len(ATTITUDE_AXES))
        per_axis[k] = tuple(float(v) for v in t[k])
    lag = _positive(where, "attitude_loop.thrust_time_constant", t["thrust_time_constant"])
    return AttitudeLoop(**per_axis, thrust_time_constant=lag, source=str(t.get("source", "")))


def _thrust_curve(where: str, table: Any) -> ThrustCurve:
    t = _table(where, "thrust_curve", table, ("coefficients", "command_max", "source"))
    c = tuple(_numbers(where, "thrust_curve.coefficients", t["coefficients"], 3))
    top = t["command_max"]
    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        _fail(where, "thrust_curve.command_max", f"got {top!r}; allowed: an integer >= 1")
    slope_ends = (c[1], c[1] + 2 * c[2] * top)  # d thrust / d cmd at 0 and command_max
    if min(slope_ends) <= 0:
        _fail(where, "thrust_curve.coefficients", f"got {list(c)}; allowed: thrust rising "
              f"with the command over [0, {top}]")  # fmt: skip
    return ThrustCurve(c, top, str(t.get("source", "")))


def _layout(where: str, value: Any) -> tuple[tuple[float, float], ...]:
    if not (isinstance(value, (list, tuple)) and len(value) == NU):
        _fail(where, "rotor_positions", f"got {value!r}; allowed: 4 body (x, y) pairs [m]")
    return tuple(tuple(_numbers(where, f"rotor_positions[{i + 1}]", p, 2)) for i, p in
                 enumerate(value))  # fmt: skip


def _directions(where: str, value: Any) -> tuple[int, ...]:
    ok = isinstance(value, (list, tuple)) and len(value) == NU
    if not (ok and all(v in (1, -1) and not isinstance(v, bool) for v in value)):
        _fail(where, "rotor_directions", f"got {value!r}; allowed: 4 values, each 1 or -1")
    return tuple(int(v) for v in value)


def load_airframe(spec: str | Path | dict[str, Any] | Airframe | None = None) -> Airframe:
    """An airframe from a built-in name, a TOML file (its top level, or its ``[airframe]``
    table), a table, or itself; None: the default, ``qball-x4``."""
    if isinstance(spec, Airframe):
        return spec
    if spec is None:
        spec = DEFAULT_AIRFRAME
    if isinstance(spec, dict):
        return airframe_from_dict(spec)
    if isinstance(spec, str) and spec in BUILTIN_AIRFRAMES:
        return builtin_airframe(spec)
    path = Path(spec)
    if path.suffix != ".toml" and not path.exists():
        _fail(str(spec), "(name)", f"no such airframe; built-ins: {', '.join(BUILTIN_AIRFRAMES)}, "
              "or a TOML file")  # fmt: skip
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        _fail(str(path), "(file)", f"cannot read it: {err.strerror}")
    except tomllib.TOMLDecodeError as err:
        _fail(str(path), "(syntax)", f"not valid TOML: {err}")
    return airframe_from_dict(data.get("airframe", data), str(path))


@cache
def builtin_airframe(name: str) -> Airframe:
    """The built-in airframe ``name`` (:data:`BUILTIN_AIRFRAMES`)."""
    if name not in BUILTIN_AIRFRAMES:
        _fail(f"airframe {name!r}", "(name)", f"allowed: {', '.join(BUILTIN_AIRFRAMES)}")
    text = resources.files("uavmpc").joinpath("airframes", f"{name}.toml").read_text()
    return airframe_from_dict(tomllib.loads(text), f"built-in airframe {name!r}")


# --- checks ------------------------------------------------------------------------------------
def _fail(where: str, key: str, problem: str) -> NoReturn:
    raise AirframeError(where, key, problem)


def _number(where: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        _fail(where, key, f"got {value!r}; allowed: a finite number")
    return float(value)


def _positive(where: str, key: str, value: Any) -> float:
    v = _number(where, key, value)
    if not v > 0:
        _fail(where, key, f"got {value!r}; allowed: a number > 0")
    return v


def _numbers(where: str, key: str, value: Any, n: int) -> list[float]:
    if not (isinstance(value, (list, tuple)) and len(value) == n):
        _fail(where, key, f"got {value!r}; allowed: {n} numbers")
    return [_number(where, f"{key}[{i + 1}]", v) for i, v in enumerate(value)]


def _positives(where: str, key: str, value: Any, n: int) -> None:
    for i, v in enumerate(_numbers(where, key, value, n)):
        if not v > 0:
            _fail(where, f"{key}[{i + 1}]", f"got {v!r}; allowed: a number > 0")


def _plain(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v
