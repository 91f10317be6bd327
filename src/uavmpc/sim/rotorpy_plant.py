"""RotorPy as the simulator's second plant engine (``[plant] engine = "rotorpy"``):
:class:`RotorPyStep` moves the agents with RotorPy 3.0.0's multirotor physics
(github.com/spencerfolk/rotorpy, MIT), under the contract of ``uavmpc.sim.plant.PlantStep``.

RotorPy's physics stays RotorPy's: every derivative of the rigid body is RotorPy's own
``Multirotor._s_dot_fn`` (one vehicle per call), with its rotor lag ``w' = (w_cmd - w) /
tau_m``, its thrust ``k_eta w^2``, yaw moment ``k_m w^2``, aerodynamics (``aero``) and wind
(the airspeed is ``v - wind``: wind acts only through the aerodynamic terms, so with
``aero=False`` it has no effect). What is ours is the fixed-step integrator, the mapping of
our inputs to RotorPy's commands and the state conversion:

* Inputs. The rotor inputs ``u`` (n, 4) are held over a sample (``substeps`` sub-steps of
  ``h``). Our thrust ``T_i = eta_i K u_i`` is RotorPy's ``cmd_motor_thrusts``, turned into
  a motor-speed command by RotorPy's ``get_cmd_motor_speeds`` (``sign(T) sqrt(|T| /
  k_eta)``) and clipped to ``[rotor_speed_min, rotor_speed_max]`` as ``Multirotor.step``
  clips it: the effectiveness scales the thrust and the yaw moment alike, as in our model
  (the rotor speeds are those of the *effective* thrust). A NaN input makes the agent
  diverge; an infinite one saturates (RotorPy's clip), unlike the builtin plant.
* Integration: classic RK4 on the rigid body (x, v, q, w) with the rotor lag solved
  exactly. Within a call the command is constant (RotorPy holds it over a ``step``) and
  nothing else drives the rotor speeds, so ``w(t) = w_cmd + (w(t0) - w_cmd) exp(-(t - t0)
  / tau_m)`` is the exact solution of RotorPy's own rotor equation; the rotor speeds at each
  RK4 stage time come from it and ``_s_dot_fn`` gives the rigid-body derivative with them
  (its rotor-speed rows are not used). Why: plain RK4 on all 20 states is unstable for
  ``h / tau_m > 2.785`` (the Hummingbird's 5 ms motors at h = 0.02) and inaccurate well
  before; this scheme is stable for any ``tau_m`` and is the builtin plant's own treatment
  of its rotor lag (``codegen/plant.py``). What is left is RK4's quadrature of the thrust
  transient after a command change, large when ``tau_m << h`` (the Hummingbird at h =
  0.02: 9e-4 m over 4 s of 1 % steps). So after each change the RK4 steps are graded:
  ``FIRST_STEP tau_m exp(t / (GRADING tau_m))`` long at time ``t`` of the call, cut at the
  sub-steps, until that reaches ``h`` (nothing changes when ``tau_m >= 2 h``: the Qball-X4,
  the Crazyflie at h = 0.02). The Hummingbird at h = 0.02, Ts = 0.2 then takes 18 RK4 steps
  per sample instead of 10, and its error is 1000 times smaller, 1e-6 m (against a tight
  DOP853 solve of ``Multirotor.step``). After every sub-step, as after a RotorPy ``step``: ``q``
  renormalised, motor noise (``motor_noise_std``, from our generator) added, rotor speeds
  clipped. No ground contact (``enable_ground=False``): the swarm flies.
* Wind: Dryden gusts (``uavmpc.sim.dryden``, ``sigma`` their standard deviation) plus the
  mean, one sample per sub-step held over it (as ``rotorpy.simulate`` holds it over a step),
  drawn for every row of ``x`` whether present or not (the realisation of one agent's wind
  does not depend on who else flies).
* State: ours ``x = [x y z phi theta psi vx vy vz wx wy wz]`` (ZYX Euler angles, world
  velocity, body rates) <-> RotorPy's (position, world velocity, quaternion ``[i, j, k, w]``
  body to world, body rates): the same but the attitude (:func:`euler_to_quat`,
  :func:`quat_to_euler`, scipy's conventions). The quaternion is made from ``x`` at every
  call (so whatever the caller writes into ``x`` holds); ``phi`` and ``psi`` come back
  unwrapped, the nearest to their previous value, so that they stay continuous as in ours.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from uavmpc.airframe import AERO_KEYS, Airframe
from uavmpc.model import NU, NX
from uavmpc.sim.dryden import DrydenGusts

ROTORPY_REQUIREMENT = "rotorpy==3.0.0"
INSTALL_HINT = "pip install 'uavmpc[rotorpy]'"
#: After a command change (a call), the RK4 steps grow from ``FIRST_STEP tau_m`` by e
#: every ``GRADING`` rotor time constants, up to the sub-step (``_inner_steps``).
GRADING, FIRST_STEP = 5.0, 0.5
#: Random streams: ``np.random.default_rng([seed, stream])``.
GUST_STREAM, MOTOR_NOISE_STREAM = 11, 12
_NUMBERS = ("mass", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz", "rotor_speed_min",
            "rotor_speed_max", "k_eta", "k_m", "tau_m")  # fmt: skip
_REQUIRED = (*_NUMBERS, "num_rotors", "rotor_pos", "rotor_directions")
_POSITIVE = ("mass", "Ixx", "Iyy", "Izz", "k_eta", "tau_m", "rotor_speed_max")


class RotorPyUnavailable(ImportError):
    """RotorPy is not installed (the ``rotorpy`` extra)."""


def multirotor_class() -> type:
    """RotorPy's ``Multirotor`` (imported here only: the package runs without RotorPy)."""
    try:
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as err:
        raise RotorPyUnavailable(
            f"the rotorpy plant engine needs RotorPy ({ROTORPY_REQUIREMENT}): {INSTALL_HINT}"
        ) from err
    return Multirotor


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _is_int(v: object) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _positive(name: str, v: object) -> float:
    if not (_is_number(v) and 0 < v < np.inf):
        raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


# --- the airframe ---------------------------------------------------------------------------
def quad_params(airframe: Airframe, aero: bool = False) -> dict[str, Any]:
    """RotorPy ``quad_params`` of ``airframe`` (``uavmpc.airframe``): its mass, inertia,
    rotor positions and yaw directions, motor time constant, and, with ``u = (w /
    w_max)^2``, ``k_eta = K / w_max^2``, ``k_m = K_psi / w_max^2`` and the rotor speeds of
    its rotor limits: with ``w_i = sqrt(K u_i / k_eta)`` RotorPy's derivative is
    ``uavmpc.model.dynamics`` (aero off). ``aero``: the airframe's aerodynamic coefficients
    (``Airframe.aero``), else none (all 0). No motor noise."""
    w_max = airframe.rotor_speed_max
    k_eta = airframe.thrust_coefficient / w_max**2
    Ixx, Iyy, Izz = airframe.inertia
    qp = {
        "mass": airframe.mass, "Ixx": Ixx, "Iyy": Iyy, "Izz": Izz, "Ixy": 0.0, "Ixz": 0.0,
        "Iyz": 0.0, "num_rotors": NU,
        "rotor_pos": {f"r{i + 1}": np.array([*xy, 0.0], dtype=float)
                      for i, xy in enumerate(airframe.rotor_positions)},
        "rotor_directions": np.array(airframe.rotor_directions, dtype=float),
        "k_eta": k_eta, "k_m": airframe.moment_coefficient / w_max**2,
        "tau_m": airframe.motor_time_constant,
        "rotor_speed_min": w_max * math.sqrt(airframe.rotor_limits[0]),
        "rotor_speed_max": w_max * math.sqrt(airframe.rotor_limits[1]), "motor_noise_std": 0.0,
    }  # fmt: skip
    return qp | dict(
        zip(AERO_KEYS, airframe.aero if aero else (0.0,) * len(AERO_KEYS), strict=True)
    )


def _checked_params(quad_params: object) -> dict[str, Any]:
    """A copy of ``quad_params`` that Multirotor takes (arrays where it needs arrays)."""
    if not isinstance(quad_params, dict):
        raise ValueError(f"quad_params must be a dict, got {type(quad_params).__name__}")
    missing = [k for k in _REQUIRED if k not in quad_params]
    if missing:
        raise ValueError(f"quad_params lacks {', '.join(missing)}")
    qp = dict(quad_params)
    if qp["num_rotors"] != 4:
        raise ValueError(f"quad_params num_rotors must be 4, got {qp['num_rotors']!r}")
    try:
        pos = {k: np.asarray(v, dtype=float) for k, v in dict(qp["rotor_pos"]).items()}
        dirs = np.asarray(qp["rotor_directions"], dtype=float)
    except (TypeError, ValueError):
        raise ValueError("quad_params rotor_pos must be a dict of 4 3-vectors") from None
    if len(pos) != 4 or any(v.shape != (3,) or not np.isfinite(v).all() for v in pos.values()):
        raise ValueError("quad_params rotor_pos must be a dict of 4 finite 3-vectors")
    if dirs.shape != (4,) or not np.isin(dirs, (-1.0, 1.0)).all():
        raise ValueError(f"quad_params rotor_directions must be 4 of +-1, got {dirs!r}")
    for key in _NUMBERS:
        if not (_is_number(qp[key]) and np.isfinite(qp[key])):
            raise ValueError(f"quad_params {key} must be a finite number, got {qp[key]!r}")
    for key in _POSITIVE:
        _positive(f"quad_params {key}", qp[key])
    if not 0 <= qp["rotor_speed_min"] < qp["rotor_speed_max"]:
        raise ValueError("quad_params needs 0 <= rotor_speed_min < rotor_speed_max")
    qp["rotor_pos"], qp["rotor_directions"] = pos, dirs
    return qp


# --- the state --------------------------------------------------------------------------------
def euler_to_quat(angles: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``(..., 3)`` ``[phi, theta, psi]`` -> quaternions ``(..., 4)``
    ``[i, j, k, w]`` (scipy's order, RotorPy's), body to world ``Rz(psi) Ry(theta)
    Rx(phi)``."""
    a = np.asarray(angles, dtype=float)
    q = Rotation.from_euler("ZYX", a.reshape(-1, 3)[:, ::-1]).as_quat()
    return q.reshape(a.shape[:-1] + (4,))


def quat_to_euler(q: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
    """Quaternions ``(..., 4)`` ``[i, j, k, w]`` -> ``[phi, theta, psi]`` ``(..., 3)``;
    with ``near`` (same shape), ``phi`` and ``psi`` shifted by multiples of 2 pi to the
    nearest of ``near``'s. Non-finite or zero quaternions give NaN angles."""
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, 4)
    out = np.full((len(flat), 3), np.nan)
    ok = np.isfinite(flat).all(axis=1) & (np.abs(flat).sum(axis=1) > 0)
    if ok.any():
        out[ok] = Rotation.from_quat(flat[ok]).as_euler("ZYX")[:, ::-1]
    out = out.reshape(q.shape[:-1] + (3,))
    if near is not None:
        for k in (0, 2):
            out[..., k] += 2 * np.pi * np.round((near[..., k] - out[..., k]) / (2 * np.pi))
    return out


def rotorpy_state(x: np.ndarray, rotor_speeds: np.ndarray, wind: object = 0.0) -> np.ndarray:
    """Our states ``x`` (..., 12) -> RotorPy's flat states (..., 20) (``_pack_state``'s
    order: position, velocity, q, body rates, wind, rotor speeds)."""
    x = np.asarray(x, dtype=float)
    s = np.zeros(x.shape[:-1] + (20,))
    s[..., 0:3], s[..., 3:6], s[..., 10:13] = x[..., 0:3], x[..., 6:9], x[..., 9:12]
    s[..., 6:10] = euler_to_quat(x[..., 3:6])
    s[..., 13:16], s[..., 16:20] = wind, rotor_speeds
    return s


def x12_state(s: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
    """RotorPy's flat states (..., >= 13) -> our states (..., 12) (``near``: the previous
    states, for :func:`quat_to_euler`'s unwrapping)."""
    s = np.asarray(s, dtype=float)
    x = np.empty(s.shape[:-1] + (NX,))
    x[..., 0:3], x[..., 6:9], x[..., 9:12] = s[..., 0:3], s[..., 3:6], s[..., 10:13]
    x[..., 3:6] = quat_to_euler(s[..., 6:10], None if near is None else near[..., 3:6])
    return x


def hover_rotor_speeds(vehicle: Any) -> np.ndarray:
    """Rotor speeds (4,) at which a RotorPy vehicle hovers (its own allocation ``TM_to_f``)."""
    f = vehicle.TM_to_f @ np.array([vehicle.mass * vehicle.g, 0.0, 0.0, 0.0])
    if np.allclose(f, vehicle.mass * vehicle.g / 4, rtol=1e-9, atol=0):
        f = np.full(4, vehicle.mass * vehicle.g / 4)  # alike, not an inverse's rounding
    if (f <= 0).any():
        raise ValueError(f"quad_params: the vehicle cannot hover (rotor thrusts {f})")
    return np.sqrt(f / vehicle.k_eta)


def closest_pair(x: np.ndarray, order: np.ndarray, best: float) -> tuple[float, int, int]:
    """``codegen/csrc/plant.c``'s closest pair: the smallest *horizontal* distance
    ``hypot(dx, dy)`` below ``best`` between two of the points ``x[:, :2]`` and their rows
    ``(a, b)`` (``a`` first along x), or ``(best, -1, -1)``. ``order`` (a permutation kept
    from call to call) is re-sorted along x in place, stably (ties as the C's insertion
    sort); of equal distances the first pair in that order wins, as in the C's sweep."""
    if len(order) < 2:
        return best, -1, -1
    order[:] = order[np.argsort(x[order, 0], kind="stable")]
    p = x[order, :2]
    d = np.hypot(p[None, :, 0] - p[:, None, 0], p[None, :, 1] - p[:, None, 1])
    d[np.tril_indices(len(order))] = np.inf
    k = int(np.argmin(d))
    if not d.flat[k] < best:
        return best, -1, -1
    a, b = divmod(k, len(order))
    return float(d.flat[k]), int(order[a]), int(order[b])


def _inner_steps(h: float, substeps: int, tau: float) -> list[list[tuple[float, float]]]:
    """Per sub-step, its RK4 steps ``(start, length)`` from the sub-step's start: at time
    ``t`` of the call, ``FIRST_STEP tau exp(t / (GRADING tau))`` long at most, cut at the
    sub-steps (one step per sub-step once that passes ``h``; always if ``FIRST_STEP tau >=
    h``)."""
    grid = []
    for j in range(substeps):
        steps, t = [], 0.0
        while h - t > 1e-12 * h:
            e = (j * h + t) / (GRADING * tau)
            dt = h - t if e > 50 else min(h - t, FIRST_STEP * tau * math.exp(e))
            steps.append((t, dt))
            t += dt
        grid.append(steps)
    return grid


# --- the engine -------------------------------------------------------------------------------
class RotorPyStep:
    """The agents at ``rows`` moved by RotorPy's physics, one sample per :meth:`advance`
    (``uavmpc.sim.plant.PlantStep``'s contract; the module docstring says how).

    Unlike PlantStep it carries state between calls: every row's rotor speeds
    (:attr:`rotor_speeds`, NaN until the row first moves, then it starts at hover; or
    :meth:`hover`) and the gusts' filters (:attr:`wind`). Keep one per run and call
    :meth:`set_rows` when the set of agents changes.

    Parameters
    ----------
    quad_params : dict
        RotorPy's vehicle parameters (``quad_params_from_model``, or RotorPy's
        ``hummingbird_params.quad_params`` ...); ``num_rotors`` 4.
    K : float
        Thrust per unit input [N]: ``T_i = eta_i K u_i``.
    rows : slice or int array
        The agents' rows of ``x``, ``peak`` and ``effectiveness``.
    x, peak : (N, 12) C-contiguous float arrays
        Every agent's state and largest ``|x|`` so far (NaN: none), updated at ``rows``.
    effectiveness : (N, 4) float array
        Read at every call (a fault changes it in place).
    h : float
        Sub-step [s]; ``substeps`` of them per call.
    substeps : int
    aero : bool
        RotorPy's aerodynamic forces (drag, H-force, lift, flapping) from ``quad_params``.
    wind_mean, wind_sigma : 3 numbers
        Mean wind (world, m/s) and the Dryden gusts' standard deviation per axis (m/s);
        both 0: no wind.
    seed : int
        Of the gusts (``default_rng([seed, GUST_STREAM])``) and the motor noise.
    wind_altitude : float
        Altitude of the Dryden length scales [m] (RotorPy's default 2).
    rotor_speeds : (N, 4) C-contiguous float array, optional
        Kept by the caller instead (NaN rows start at hover).
    """

    #: The builtin plant's rotor lag and wind (``PlantStep.rotor``, ``.accel``) do not apply.
    disturbed = False

    def __init__(
        self,
        quad_params: dict[str, Any],
        K: float,
        rows: slice | np.ndarray,
        x: np.ndarray,
        peak: np.ndarray,
        effectiveness: np.ndarray,
        h: float,
        substeps: int,
        *,
        aero: bool = False,
        wind_mean: object = (0.0, 0.0, 0.0),
        wind_sigma: object = (0.0, 0.0, 0.0),
        seed: int = 0,
        wind_altitude: float = 2.0,
        rotor_speeds: np.ndarray | None = None,
    ) -> None:
        Multirotor = multirotor_class()
        qp = _checked_params(quad_params)
        self.K, self.h = _positive("K", K), _positive("h", h)
        if not _is_int(substeps) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not isinstance(aero, bool):
            raise ValueError(f"aero must be True or False, got {aero!r}")
        if not _is_int(seed) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        N = len(x) if isinstance(x, np.ndarray) and x.ndim == 2 else 0
        rotor_speeds = np.full((N, NU), np.nan) if rotor_speeds is None else rotor_speeds
        arrays = {"x": (x, NX), "peak": (peak, NX), "effectiveness": (effectiveness, NU)}
        arrays["rotor_speeds"] = (rotor_speeds, NU)
        for name, (a, cols) in arrays.items():
            ok = isinstance(a, np.ndarray) and a.dtype == float and a.shape == (N, cols) and N
            if not (ok and (name == "effectiveness" or a.flags.c_contiguous)):
                shape = getattr(a, "shape", type(a).__name__)
                raise ValueError(f"{name} must be a C-contiguous float array of shape (N, {cols})"
                                 f" (N >= 1, the rows of x), got {shape}")  # fmt: skip
        self.substeps = int(substeps)
        self._all, self.rotor_speeds = (x, peak, effectiveness), rotor_speeds
        self.vehicle = Multirotor(qp, None, "cmd_motor_thrusts", aero=aero, enable_ground=False)
        v = self.vehicle
        self.tau, self.w_min, self.w_max = float(v.tau_m), v.rotor_speed_min, v.rotor_speed_max
        self.hover_speeds = hover_rotor_speeds(v)
        self.motor_noise = abs(float(v.motor_noise))
        gusts = np.random.default_rng([int(seed), GUST_STREAM])
        wind = DrydenGusts(N, self.h, wind_mean, wind_sigma, altitude=wind_altitude, rng=gusts)
        blows = (wind.mean != 0).any() or (wind.sigma != 0).any()
        self.wind: DrydenGusts | None = wind if blows else None
        self._noise = np.random.default_rng([int(seed), MOTOR_NOISE_STREAM])
        self._grid = _inner_steps(self.h, self.substeps, self.tau)
        self.closest = np.zeros(4)
        self.set_rows(rows)

    def set_rows(self, rows: slice | np.ndarray) -> None:
        """Move the agents ``rows`` from now on (the others keep their rotor speeds)."""
        N = len(self._all[0])
        if isinstance(rows, slice):
            idx = np.arange(N)[rows]
        else:
            idx = np.asarray(rows)
            if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
                raise ValueError(f"rows must be a slice or a 1-D int array, got {rows!r}")
            if len(np.unique(idx)) != len(idx) or ((idx < 0) | (idx >= N)).any():
                raise ValueError(f"rows must be distinct rows in [0, {N}), got {rows!r}")
        self.rows, self.n = rows, len(idx)
        self._order = np.arange(self.n)
        self._S = np.zeros((self.n, 20))  # the RotorPy states handed to _s_dot_fn

    def hover(self, rows: slice | np.ndarray | None = None) -> None:
        """Set the rotor speeds of ``rows`` (default: the engine's) to hover (an agent
        joining, hovering)."""
        self.rotor_speeds[self.rows if rows is None else rows] = self.hover_speeds

    def commands(self, u: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """The motor-speed commands (n, 4) of the inputs ``u`` with effectiveness ``eta``:
        RotorPy's ``cmd_motor_thrusts`` of ``eta K u``, clipped as ``Multirotor.step``."""
        w = self.vehicle.get_cmd_motor_speeds(None, {"cmd_motor_thrusts": eta * self.K * u})
        return np.clip(w, self.w_min, self.w_max)

    def _rates(self, t: float, Y: np.ndarray, W: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """RotorPy's derivative of the rigid bodies (n, 13) at states ``Y`` (n, 13) with the
        rotor speeds ``W`` (n, 4) (the wind is in ``self._S``)."""
        S, D = self._S, np.empty_like(Y)
        S[:, :13], S[:, 16:] = Y, W
        sdot = self.vehicle._s_dot_fn
        for i in range(len(Y)):
            try:
                D[i] = sdot(t, S[i], cmd[i])[:13]
            except ValueError:  # scipy's zero-norm quaternion: a diverged state (NaN)
                if np.isfinite(S[i]).all() and (S[i, 6:10] != 0).any():
                    raise
                D[i] = np.nan
        return D

    def advance(self, u: np.ndarray, closest: float) -> int:
        """Move the agents one sample with inputs ``u`` (n, 4) held, from ``closest`` the
        closest approach so far: -1, or the row (of ``rows``) of the first agent whose state
        stopped being finite. :attr:`closest` then holds ``[distance, sub-step, row a, row
        b]`` (rows -1: none closer), as PlantStep's."""
        n, rows = self.n, self.rows
        u = np.asarray(u, dtype=float)
        if u.shape != (n, NU):
            raise ValueError(f"u must be ({n}, 4) (the agents' rotor inputs), got {u.shape}")
        c = self.closest
        c[0], c[1], c[2], c[3] = closest, 0.0, -1.0, -1.0
        x_all, peak_all, eta_all = self._all
        X, peak = x_all[rows].copy(), peak_all[rows].copy()
        w = self.rotor_speeds[rows].copy()
        w[np.isnan(w).all(axis=1)] = self.hover_speeds  # joining: at hover
        cmd = self.commands(u, eta_all[rows])
        Y = np.empty((n, 13))
        Y[:, 0:3], Y[:, 3:6], Y[:, 10:13] = X[:, 0:3], X[:, 6:9], X[:, 9:12]
        Y[:, 6:10] = euler_to_quat(X[:, 3:6])
        bad = -1
        with np.errstate(all="ignore"):
            for s in range(1, self.substeps + 1):
                bad = self._substep(s, Y, w, cmd, X, peak)
                if bad >= 0:
                    break
        x_all[rows], peak_all[rows], self.rotor_speeds[rows] = X, peak, w
        return bad

    def _substep(
        self,
        s: int,
        Y: np.ndarray,
        w: np.ndarray,
        cmd: np.ndarray,
        X: np.ndarray,
        peak: np.ndarray,
    ) -> int:
        """Sub-step ``s`` (from 1) of :meth:`advance`: the RotorPy states ``Y`` (n, 13),
        rotor speeds ``w``, our states ``X`` and ``peak`` updated in place (to the rows
        before the first diverged one, if one diverges: its row is returned, else -1)."""
        if self.wind is not None:
            self._S[:, 13:16] = self.wind.sample()[self.rows]
        a, tau, f = (s - 1) * self.h, self.tau, self._rates
        Yn = Y.copy()
        for t0, dt in self._grid[s - 1]:
            decay = np.exp(-np.array([t0, t0 + 0.5 * dt, t0 + dt]) / tau)
            W0, Wm, W1 = (cmd + (w - cmd) * e for e in decay)
            k1 = f(a + t0, Yn, W0, cmd)
            k2 = f(a + t0 + 0.5 * dt, Yn + 0.5 * dt * k1, Wm, cmd)
            k3 = f(a + t0 + 0.5 * dt, Yn + 0.5 * dt * k2, Wm, cmd)
            k4 = f(a + t0 + dt, Yn + dt * k3, W1, cmd)
            Yn += (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        Yn[:, 6:10] /= np.linalg.norm(Yn[:, 6:10], axis=1, keepdims=True)
        wn = cmd + (w - cmd) * np.exp(-self.h / tau)
        if self.motor_noise > 0:  # as Multirotor.step, after the step, then clipped
            noise = self._noise.normal(scale=self.motor_noise, size=(len(self._all[0]), NU))
            wn += noise[self.rows]
        wn = np.clip(wn, self.w_min, self.w_max)
        Xn = x12_state(Yn, near=X)
        finite = np.isfinite(Xn).all(axis=1) & np.isfinite(wn).all(axis=1)
        if not finite.all():  # codegen/csrc/plant.c: the rows before move, then this one's
            i = int(np.argmin(finite))  # finite rotor speeds and leading finite components
            Y[:i], w[:i], X[:i] = Yn[:i], wn[:i], Xn[:i]
            np.fmax(peak[:i], np.abs(Xn[:i]), out=peak[:i])
            if np.isfinite(wn[i]).all():
                w[i] = wn[i]
                k = int(np.argmin(np.isfinite(Xn[i])))
                X[i, :k] = Xn[i, :k]
                np.fmax(peak[i, :k], np.abs(Xn[i, :k]), out=peak[i, :k])
            return i
        Y[:], w[:], X[:] = Yn, wn, Xn
        np.fmax(peak, np.abs(X), out=peak)
        d, ra, rb = closest_pair(X, self._order, float(self.closest[0]))
        if ra >= 0:
            self.closest[:] = d, s, ra, rb
        return -1


def scenario_step(
    scenario: Any,
    rows: slice | np.ndarray,
    x: np.ndarray,
    peak: np.ndarray,
    effectiveness: np.ndarray,
    h: float,
    substeps: int,
    z_bar: float,
) -> RotorPyStep:
    """The engine of a scenario's ``[plant]`` (``engine = "rotorpy"``): its simulated
    airframe (``Scenario.plant_airframe``), aero, Dryden wind (length scales at the
    flight altitude ``z_bar``) and seed."""
    plant, truth = scenario.plant, scenario.plant_airframe
    return RotorPyStep(
        quad_params(truth, plant.aero), truth.thrust_coefficient, rows, x, peak,
        effectiveness, h, substeps, aero=plant.aero, wind_mean=plant.wind_mean,
        wind_sigma=plant.wind_sigma, seed=scenario.seed, wind_altitude=z_bar,
    )  # fmt: skip
