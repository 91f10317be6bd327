"""The vehicle's own attitude loop, for the setpoint design: the onboard MPC sends roll,
pitch and yaw setpoints and a collective thrust, as to a Crazyflie or a PX4, and the
vehicle's attitude controller turns them into rotor inputs at its own, faster rate.

The controller is RotorPy 3.0.0's ``cmd_ctatt`` law (``rotorpy/vehicles/multirotor.py``,
``Multirotor.get_cmd_motor_speeds``; github.com/spencerfolk/rotorpy, MIT) in our
coordinates (ZYX Euler angles, body rates, body FLU, z up):

* ``R`` and ``R_des``: body to world, ``Rz(psi) Ry(theta) Rx(phi)``, of the state's and of
  the setpoint's Euler angles;
* the attitude error ``e = vee(S)``, ``S = (R_des^T R - R^T R_des) / 2`` (``e = sin(a -
  a_sp)`` about one axis);
* the moment ``M = I (-kp e - kd w) + w x I w`` (``kp_att``, ``kd_att``:
  ``Airframe.attitude_gains``);
* the rotor inputs from eq. (13)'s mixer inverted for ``[thrust, M]`` (RotorPy's
  ``TM_to_f``; ``u = T_i / K``), clipped to the rotor limits. The collective thrust passes
  straight through (no tilt compensation, as RotorPy's). The controller does not know a
  rotor fault: the plant applies the effectiveness.

Linearised about hover, with the rotors' first-order lag ``tau_m`` each axis ``a``
closes ``tau_m a''' + a'' + kd a' + kp a = kp a_sp`` (the inertia cancels): stable only for
``kd / kp > tau_m``. :func:`damped_gains` chooses gains for an airframe that publishes none.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uavmpc.airframe import Airframe
from uavmpc.model import NU, NX, QuadrotorParams, mixer

#: The attitude loop's period [s]: 500 Hz. A Crazyflie's attitude controller runs at 250-500
#: Hz (its stabilizer loop at 1 kHz, attitude at 500 Hz), PX4's at the gyro rate, 250 Hz or
#: more; 500 Hz is also the step of the identification (``docs/identify_attitude_loop.py``),
#: fine beside the fastest closed-loop pole of the built-ins (the Hummingbird's, 138 1/s:
#: 0.28 rad per step).
H_INNER = 0.002


def _rows(name: str, a: object, n: int | None, cols: int | None) -> np.ndarray:
    """``a`` as a finite float array of shape (n, cols) (cols None: (n,)); ValueError naming
    ``name`` else."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        arr = np.full((), np.nan)
    rows = arr.shape[0] if n is None and arr.ndim else n
    shape = (rows,) + (() if cols is None else (cols,))
    if arr.shape != shape or not np.isfinite(arr).all():
        want = f"(n, {cols})" if cols is not None else "(n,)"
        raise ValueError(f"{name} must be a finite float array of shape {want} (n = "
                         f"{'the rows of x' if n is not None else 'its rows'}), got "
                         f"shape {np.shape(a)}")  # fmt: skip
    return arr


def rotation(angles: np.ndarray) -> np.ndarray:
    """Body-to-world rotations (n, 3, 3), ``Rz(psi) Ry(theta) Rx(phi)``, of ZYX Euler angles
    (n, 3) ``[phi, theta, psi]``."""
    (cf, ct, cp), (sf, st, sp) = np.cos(angles).T, np.sin(angles).T
    R = np.empty((len(angles), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = -st, ct * sf, ct * cf
    return R


def attitude_error(angles: np.ndarray, attitude_sp: np.ndarray) -> np.ndarray:
    """RotorPy's attitude error (n, 3): ``vee(S)``, ``S = (R_des^T R - R^T R_des) / 2``, as
    its ``[-S[1, 2], S[0, 2], -S[0, 1]]``."""
    return _error(angles, _transposed(attitude_sp))


def _error(angles: np.ndarray, Rd_T: np.ndarray) -> np.ndarray:
    """:func:`attitude_error` with the setpoints' ``R_des^T`` (n, 3, 3) given."""
    P = np.matmul(Rd_T, rotation(angles))  # R_des^T R
    e = np.empty((len(P), 3))
    e[:, 0] = -0.5 * (P[:, 1, 2] - P[:, 2, 1])
    e[:, 1] = 0.5 * (P[:, 0, 2] - P[:, 2, 0])
    e[:, 2] = -0.5 * (P[:, 0, 1] - P[:, 1, 0])
    return e


@dataclass(frozen=True)
class AttitudeController:
    """The vehicle's attitude controller (the module docstring's law).

    Attributes
    ----------
    params : QuadrotorParams
        The vehicle's own model: its inertia and eq. (13)'s mixer (what it believes).
    gains : (kp, kd)
        ``kp_att`` [1/s^2], ``kd_att`` [1/s].
    rotor_limits : (u_min, u_max)
        The rotor input range the commands are clipped to.
    """

    params: QuadrotorParams
    gains: tuple[float, float]
    rotor_limits: tuple[float, float]
    _inertia: np.ndarray = field(init=False, repr=False, compare=False)
    _allocation: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        kp, kd = (float(g) for g in self.gains)
        if not (np.isfinite([kp, kd]).all() and kp > 0 and kd > 0):
            raise ValueError(f"gains must be two finite numbers > 0 (kp, kd), got {self.gains!r}")
        lo, hi = (float(v) for v in self.rotor_limits)
        if not (np.isfinite([lo, hi]).all() and lo < hi):
            raise ValueError(f"rotor_limits must be (u_min, u_max), u_min < u_max, got "
                             f"{self.rotor_limits!r}")  # fmt: skip
        object.__setattr__(self, "gains", (kp, kd))
        object.__setattr__(self, "rotor_limits", (lo, hi))
        inertia = np.array([self.params.Ix, self.params.Iy, self.params.Iz])
        object.__setattr__(self, "_inertia", inertia)
        object.__setattr__(self, "_allocation", np.linalg.inv(mixer(self.params)).T)

    @classmethod
    def for_airframe(
        cls, airframe: Airframe, Ts: float = QuadrotorParams.Ts, z_bar: float = 1.0
    ) -> AttitudeController:
        """The controller an airframe flies: its model (:meth:`Airframe.params` at ``Ts`` and
        ``z_bar``), its ``attitude_gains`` and its ``rotor_limits``."""
        p = airframe.params(Ts, z_bar)
        return cls(p, airframe.attitude_gains, airframe.rotor_limits)

    def wrench(self, x: np.ndarray, attitude_sp: np.ndarray, thrust: np.ndarray) -> np.ndarray:
        """The commanded ``[thrust, Mx, My, Mz]`` (n, 4) [N, N m] (see :meth:`rotor_inputs`)."""
        x, sp, thrust = _checked(x, attitude_sp, thrust)
        return self._wrench(x, _transposed(sp), thrust)

    def rotor_inputs(
        self, x: np.ndarray, attitude_sp: np.ndarray, thrust: np.ndarray
    ) -> np.ndarray:
        """The rotor inputs (n, 4) that the controller commands.

        Parameters
        ----------
        x : (n, 12) array
            The vehicles' states.
        attitude_sp : (n, 3) array
            Roll, pitch, yaw setpoints [rad] (ZYX Euler angles).
        thrust : (n,) array
            Collective thrust setpoints [N].

        Returns
        -------
        (n, 4) array
            ``u``: eq. (13) inverted for the wrench, clipped to :attr:`rotor_limits`.
        """
        x, sp, thrust = _checked(x, attitude_sp, thrust)
        return self._rotor_inputs(x, _transposed(sp), thrust)

    def _wrench(self, x: np.ndarray, Rd_T: np.ndarray, thrust: np.ndarray) -> np.ndarray:
        kp, kd = self.gains
        inertia, w = self._inertia, x[:, 9:12]
        out = np.empty((len(x), 4))
        out[:, 0] = thrust
        Iw = inertia * w
        out[:, 1:] = inertia * (-kp * _error(x[:, 3:6], Rd_T) - kd * w)
        out[:, 1] += w[:, 1] * Iw[:, 2] - w[:, 2] * Iw[:, 1]  # w x I w
        out[:, 2] += w[:, 2] * Iw[:, 0] - w[:, 0] * Iw[:, 2]
        out[:, 3] += w[:, 0] * Iw[:, 1] - w[:, 1] * Iw[:, 0]
        return out

    def _rotor_inputs(self, x: np.ndarray, Rd_T: np.ndarray, thrust: np.ndarray) -> np.ndarray:
        u = self._wrench(x, Rd_T, thrust) @ self._allocation
        return np.clip(u, *self.rotor_limits, out=u)


def _transposed(attitude_sp: np.ndarray) -> np.ndarray:
    """``R_des^T`` (n, 3, 3) of the setpoints."""
    return np.swapaxes(rotation(attitude_sp), 1, 2)


def _checked(
    x: np.ndarray, attitude_sp: np.ndarray, thrust: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``x`` (n, 12), ``attitude_sp`` (n, 3), ``thrust`` (n,) as float arrays."""
    x = _rows("x", x, None, NX)
    n = len(x)
    return x, _rows("attitude_sp", attitude_sp, n, 3), _rows("thrust", thrust, n, None)


def rotor_inputs(
    x: np.ndarray,
    attitude_sp: np.ndarray,
    thrust: np.ndarray,
    params: QuadrotorParams,
    gains: tuple[float, float],
    rotor_limits: tuple[float, float],
) -> np.ndarray:
    """:meth:`AttitudeController.rotor_inputs` of ``AttitudeController(params, gains,
    rotor_limits)``."""
    return AttitudeController(params, gains, rotor_limits).rotor_inputs(x, attitude_sp, thrust)


def fly(
    plant: object,
    controller: AttitudeController,
    x: np.ndarray,
    rotor: np.ndarray,
    attitude_sp: np.ndarray,
    thrust: np.ndarray,
    effectiveness: np.ndarray,
    n_inner: int,
    h_inner: float = H_INNER,
    rotor_tau: float = 0.0,
    accel: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Fly setpoints held for ``n_inner`` periods of the attitude loop on the builtin plant.

    Each period the controller reads the state and commands the rotors, held over the
    period (``uavmpc.sim.plant.Plant.rk4_step``, one RK4 step of ``h_inner`` with the rotor
    lag).

    Parameters
    ----------
    plant : uavmpc.sim.plant.Plant
    controller : AttitudeController
    x : (n, 12) array
        States.
    rotor : (n, 4) array
        Applied rotor inputs (the plant's rotor states).
    attitude_sp, thrust : (n, 3) and (n,) arrays
        Setpoints (:meth:`AttitudeController.rotor_inputs`), held.
    effectiveness : (n, 4) array
        The rotors' effectiveness, applied by the plant.
    n_inner : int
        Periods to fly (a sample of the MPC: ``Ts / h_inner``).
    h_inner : float
        The loop's period [s] (:data:`H_INNER`).
    rotor_tau : float
        The rotors' time constant [s] (0: none).
    accel : (n, 2) array, optional
        Horizontal disturbance acceleration (``Plant.rk4_step``).

    Returns
    -------
    x, rotor : (n, 12) and (n, 4) arrays
        After the ``n_inner`` periods.
    """
    x, sp, ft = _checked(x, attitude_sp, thrust)
    n = len(x)
    rotor = _rows("rotor", rotor, n, NU)
    eta = _rows("effectiveness", effectiveness, n, NU)
    if isinstance(n_inner, bool) or not isinstance(n_inner, (int, np.integer)) or n_inner < 0:
        raise ValueError(f"n_inner must be an integer >= 0, got {n_inner!r}")
    if not (np.isfinite(h_inner) and h_inner > 0):
        raise ValueError(f"h_inner must be a number > 0 [s], got {h_inner!r}")
    if accel is not None:
        accel = _rows("accel", accel, n, 2)
    Rd_T = _transposed(sp)
    for _ in range(int(n_inner)):
        u = controller._rotor_inputs(x, Rd_T, ft)
        x, rotor = plant.rk4_step(x, u, eta, h_inner, rotor=rotor, accel=accel,
                                  rotor_tau=rotor_tau)  # fmt: skip
    return x, rotor


def damped_gains(tau_m: float, zeta_min: float = 0.5) -> tuple[float, float]:
    """Attitude gains ``(kp, kd)`` for rotors of time constant ``tau_m`` [s] that publish
    none: the fastest slowest-pole decay with every pole damped at ``zeta >= zeta_min``.

    The closed loop ``tau_m s^3 + s^2 + kd s + kp`` has poles summing to ``-1 / tau_m``
    whatever the gains, so its slowest pole decays at ``a = 1 / (3 tau_m)`` at most, and
    only when all three have the real part ``-a``: a real pole ``-a`` and a pair ``-a +- j
    w``. Of these the stiffest (largest ``w``, ``kp``) that keeps ``zeta_min``: ``w = a
    sqrt(1 / zeta_min^2 - 1)``, i.e. ``(s + a) (s^2 + 2 a s + a^2 / zeta_min^2)``, so
    ``kd = tau_m a^2 (2 + 1 / zeta_min^2)`` and ``kp = tau_m a^3 / zeta_min^2`` (``zeta_min
    = 0.5``: ``kd = 2 / (3 tau_m)``, ``kp = 4 / (27 tau_m^2)``).
    """
    if not (np.isfinite(tau_m) and tau_m > 0):
        raise ValueError(f"tau_m must be a number > 0 [s], got {tau_m!r}")
    if not (np.isfinite(zeta_min) and 0 < zeta_min <= 1):
        raise ValueError(f"zeta_min must be in (0, 1], got {zeta_min!r}")
    a = 1.0 / (3.0 * tau_m)
    return tau_m * a**3 / zeta_min**2, tau_m * a**2 * (2.0 + 1.0 / zeta_min**2)
