"""Quadrotor model of Section II: nonlinear dynamics (3-14), hover linearisation (15),
zero-order-hold discretisation (22) and the Riccati terminal weight (24).

Table I, eq. (13) and eq. (15) were lost from the paper's text; the values and the rotor
layout here are the project's reconstruction (``shared/paper/RECONSTRUCTION.md``): Quanser
Qball-X4 parameters, plus configuration with rotors 1/2 on the body y axis (roll pair) and
rotors 3/4 on the body x axis (pitch pair). Other airframes (any layout of four rotors) are
data, ``uavmpc.airframe``; eq. (13) follows from their rotors' positions and spins.

State ``x = [x y z phi theta psi vx vy vz wx wy wz]``, input ``u = [u1 u2 u3 u4]`` (rotor
"voltages", thrust ``T_i = eta_i K u_i`` with the rotor effectiveness ``eta_i`` in [0.01, 1]).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

NX = 12
NU = 4

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz")
INPUT_NAMES = ("u1", "u2", "u3", "u4")


#: The paper's plus configuration (RECONSTRUCTION.md, eq. 13): rotors 1/2 on the body y
#: axis (the roll pair), 3/4 on the x axis (the pitch pair), 0.2 m from the centre; 1/2
#: spin so that their reaction moments yaw the body positively, 3/4 negatively.
PLUS_LAYOUT = ((0.0, 0.2), (0.0, -0.2), (0.2, 0.0), (-0.2, 0.0))
PLUS_DIRECTIONS = (1.0, 1.0, -1.0, -1.0)


@dataclass(frozen=True)
class QuadrotorParams:
    """Table I (reconstructed), plus the sampling time and flight altitude.

    Attributes
    ----------
    m : float
        Mass [kg].
    Ix, Iy, Iz : float
        Moments of inertia about the body axes [kg m^2].
    K : float
        Motor gain: thrust ``T_i = K u_i`` [N per unit input].
    K_psi : float
        Yaw torque per unit input [N m]; thrust-to-moment ratio ``c = K_psi / K``.
    tau_m : float
        Motor time constant [s]; neglected by the controller (eq. 14).
    g : float
        Gravitational acceleration [m s^-2].
    Ts : float
        Sampling time [s] (not in the paper's text; see RECONSTRUCTION.md).
    z_bar : float
        Flight altitude [m].
    rotor_positions : 4 pairs of floats
        Each rotor's ``(x, y)`` in the body frame [m] (x forward, y left, z up); default the
        paper's plus configuration, arms of ``l = 0.2`` m.
    rotor_directions : 4 floats, each +1 or -1
        The sign of each rotor's reaction moment about the body z axis (its yaw torque is
        ``direction K_psi u``).
    """

    m: float = 1.4
    Ix: float = 0.03
    Iy: float = 0.03
    Iz: float = 0.04
    K: float = 120.0
    K_psi: float = 4.0
    tau_m: float = 1.0 / 15.0
    g: float = 9.81
    Ts: float = 0.2
    z_bar: float = 1.0
    rotor_positions: tuple[tuple[float, float], ...] = PLUS_LAYOUT
    rotor_directions: tuple[float, ...] = PLUS_DIRECTIONS

    def __post_init__(self) -> None:
        for name in SCALAR_PARAMS:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value)):
                raise ValueError(f"QuadrotorParams.{name} must be a finite number, got {value!r}")
            if name != "z_bar" and value <= 0:
                raise ValueError(f"QuadrotorParams.{name} must be positive, got {value!r}")
        pos = np.asarray(self.rotor_positions, dtype=float)
        if pos.shape != (NU, 2) or not np.all(np.isfinite(pos)):
            raise ValueError(
                "QuadrotorParams.rotor_positions must be 4 finite (x, y) pairs [m], got "
                f"{self.rotor_positions!r}"
            )
        if not all(d in (1, -1) for d in self.rotor_directions) or len(self.rotor_directions) != NU:
            raise ValueError(
                "QuadrotorParams.rotor_directions must be 4 values, each 1 or -1, got "
                f"{self.rotor_directions!r}"
            )
        object.__setattr__(self, "rotor_positions", tuple(map(tuple, pos.tolist())))
        object.__setattr__(self, "rotor_directions", tuple(map(float, self.rotor_directions)))
        _check_layout(self)

    @property
    def c(self) -> float:
        """Thrust-to-moment ratio ``K_psi / K`` [m]."""
        return self.K_psi / self.K

    def hover_input(self, effectiveness: np.ndarray | None = None) -> np.ndarray:
        """Rotor inputs ``u_bar`` that hover, ``m g / (4 K eta_i)`` (Section II-C)."""
        eta = np.ones(NU) if effectiveness is None else np.asarray(effectiveness, dtype=float)
        return self.m * self.g / (4.0 * self.K * eta)

    def to_dict(self) -> dict[str, object]:
        d: dict[str, object] = {name: float(getattr(self, name)) for name in SCALAR_PARAMS}
        d["rotor_positions"] = [list(p) for p in self.rotor_positions]
        d["rotor_directions"] = list(self.rotor_directions)
        return d

    def digest(self) -> str:
        """SHA-256 of the parameters, stored in the generated solvers' manifest."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


#: The fields of :class:`QuadrotorParams` that are numbers (the rest: the rotor layout)
SCALAR_PARAMS = ("m", "Ix", "Iy", "Iz", "K", "K_psi", "tau_m", "g", "Ts", "z_bar")


def _check_layout(p: QuadrotorParams) -> None:
    """Eq. (13) must be invertible (the four rotors give thrust, roll, pitch and yaw
    independently), and hovering must load the rotors alike (``hover_input``'s ``m g /
    4K``, which the generated agent and the objective assume): the centre of mass at the
    rotors' centroid."""
    M = mixer(p)
    if abs(np.linalg.det(M / p.K)) < 1e-9 * max(1.0, np.abs(M / p.K).max()) ** 4:
        raise ValueError(
            "QuadrotorParams: the rotor layout gives no independent thrust, roll, pitch and "
            f"yaw (eq. 13 is singular): positions {p.rotor_positions}, directions "
            f"{p.rotor_directions}"
        )
    share = np.linalg.solve(M, [1.0, 0.0, 0.0, 0.0]) * p.K
    if not np.allclose(share, 0.25, rtol=0, atol=1e-9):
        raise ValueError(
            "QuadrotorParams: hovering must load the four rotors alike (the centre of mass "
            f"at the rotors' centroid); this layout shares the thrust {share.round(4).tolist()}"
        )


def mixer(p: QuadrotorParams) -> np.ndarray:
    """Eq. (13) with (14): ``[Ft, tau_x, tau_y, tau_z] = mixer @ (eta * u)``; rotor i at
    ``(x_i, y_i)`` rolls the body by ``y_i T_i``, pitches it by ``-x_i T_i`` and yaws it by
    ``d_i K_psi u_i``. The paper's plus layout gives its B1 rows ``[l, -l, 0, 0]``,
    ``[0, 0, -l, l]`` and ``[c, c, -c, -c]``."""
    pos = np.asarray(p.rotor_positions)
    pitch = 0.0 - pos[:, 0]  # 0.0 -: no negative zeros (the generated code's sparsity)
    B1 = np.vstack([np.ones(NU), pos[:, 1], pitch, p.c * np.asarray(p.rotor_directions)])
    return p.K * B1


def dynamics(
    x: np.ndarray,
    u: np.ndarray,
    p: QuadrotorParams,
    effectiveness: np.ndarray | None = None,
    accel: np.ndarray | None = None,
) -> np.ndarray:
    """Nonlinear dynamics, eqs. (3)-(12) with (13)-(14), vectorised over leading axes.

    Parameters
    ----------
    x : (..., 12) array
        Absolute states.
    u : (..., 4) array
        Absolute rotor inputs.
    p : QuadrotorParams
    effectiveness : (..., 4) array, optional
        Rotor effectiveness ``eta`` (1 = healthy, 0.6 = 40 % loss).
    accel : (..., 2) array, optional
        A horizontal disturbance acceleration added to ``(vx', vy')`` [m s^-2] (the wind of
        ``uavmpc.realism``); None: none.

    Returns
    -------
    (..., 12) array
        ``dx/dt``.
    """
    eta = 1.0 if effectiveness is None else effectiveness
    wrench = (eta * u) @ mixer(p).T
    shape = np.broadcast_shapes(x.shape[:-1], wrench.shape[:-1])
    x = np.moveaxis(np.broadcast_to(x, shape + (NX,)), -1, 0)
    wrench = np.moveaxis(np.broadcast_to(wrench, shape + (NU,)), -1, 0)
    if accel is not None:
        accel = np.moveaxis(np.broadcast_to(accel, shape + (2,)), -1, 0)
    return np.stack(state_rates(x, wrench, p, np.sin, np.cos, accel), axis=-1)


def state_rates(x, wrench, p: QuadrotorParams, sin, cos, accel=None) -> list:
    """Eqs. (3)-(12) for the 12 state components ``x`` and the wrench (Ft, tau_x, tau_y,
    tau_z), with the given ``sin`` and ``cos``: numpy arrays here, CasADi symbols in the
    generated plant, so both use this one formula.

    ``accel`` (two components), if given, is a horizontal disturbance acceleration added to
    ``vx'`` and ``vy'`` (the wind of ``uavmpc.realism``, unknown to the controller); None
    leaves the expressions exactly as without it."""
    phi, theta, psi = x[3], x[4], x[5]
    wx, wy, wz = x[9], x[10], x[11]
    ft, tx, ty, tz = wrench[0], wrench[1], wrench[2], wrench[3]
    sphi, cphi, sth, cth = sin(phi), cos(phi), sin(theta), cos(theta)
    spsi, cpsi = sin(psi), cos(psi)
    rates = [
        x[6],
        x[7],
        x[8],
        wx + (wy * sphi + wz * cphi) * sth / cth,
        wy * cphi - wz * sphi,
        (wy * sphi + wz * cphi) / cth,
        ft * (cphi * sth * cpsi + sphi * spsi) / p.m,
        ft * (cphi * sth * spsi - sphi * cpsi) / p.m,
        ft * cphi * cth / p.m - p.g,
        ((p.Iy - p.Iz) * wy * wz + tx) / p.Ix,
        ((p.Iz - p.Ix) * wx * wz + ty) / p.Iy,
        ((p.Ix - p.Iy) * wx * wy + tz) / p.Iz,
    ]
    if accel is not None:
        rates[6] = rates[6] + accel[0]
        rates[7] = rates[7] + accel[1]
    return rates


def linearize(p: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time hover linearisation, eq. (15), with ``psi = 0``.

    Returns
    -------
    A : (12, 12) array
    B : (12, 4) array
        For deviations ``x - x_bar`` and ``u - u_bar`` of a healthy agent.
    """
    A = np.zeros((NX, NX))
    A[0:3, 6:9] = np.eye(3)
    A[3:6, 9:12] = np.eye(3)
    A[6:9, 3:6] = [[0.0, p.g, 0.0], [-p.g, 0.0, 0.0], [0.0, 0.0, 0.0]]  # A1 at psi = 0
    B = np.zeros((NX, NU))
    wrench = mixer(p)
    B[8] = wrench[0] / p.m
    B[9:12] = wrench[1:] / np.array([[p.Ix], [p.Iy], [p.Iz]])
    return A, B


def discretize(p: QuadrotorParams) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation at ``Ts``, eq. (22): ``(F, G)``."""
    return zoh(*linearize(p), p.Ts)


#: Smallest rotor effectiveness the model takes (C: ``UAVMPC_MIN_EFFECTIVENESS``): below
#: it the hover input m g / (4 K eta) is over 100 times a healthy rotor's, far past any
#: rotor's bound, and near zero it overflows.
MIN_EFFECTIVENESS = 0.01


def rotor_effectiveness(effectiveness: np.ndarray) -> np.ndarray:
    """The four rotors' effectiveness of a fault as floats, each in [MIN_EFFECTIVENESS, 1];
    ValueError else."""
    eta = np.asarray(effectiveness, dtype=float)
    if eta.shape != (NU,) or not np.all((eta >= MIN_EFFECTIVENESS) & (eta <= 1)):
        raise ValueError(
            f"effectiveness must be 4 values in [{MIN_EFFECTIVENESS}, 1], got {effectiveness!r}"
        )
    return eta


#: Extra prediction states of the flight design: the four rotors' (effective) inputs, which
#: follow the commands with the motor lag of eq. (14), then a constant acceleration
#: disturbance on vx, vy and vz: the wind, and a weight or thrust unlike the model's.
ROTOR_STATES = tuple(range(NX, NX + NU))
DISTURBANCE_STATES = (NX + NU, NX + NU + 1, NX + NU + 2)


def augmented_linearization(
    p: QuadrotorParams, rotor_lag: bool, disturbance: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (15) with the rotors of eq. (14) and a disturbance as states, for the flight design.

    With ``rotor_lag`` the state gains the rotor inputs ``r`` (``r' = (u - r) / tau_m``, the
    input u is the command); with ``disturbance`` it gains ``d = [ax, ay, az]`` (``d' = 0``,
    added to ``vx'``, ``vy'`` and ``vz'``), the constant-disturbance model of offset-free
    MPC (Pannocchia & Rawlings 2003; Maeder, Borrelli & Morari 2009): ``az`` is a mass or a
    thrust coefficient unlike the model's (a plant heavier by ``dm`` sinks at ``-g dm / m``).
    Both False: eq. (15).
    """
    A, B = linearize(p)
    if rotor_lag:
        A = np.block([[A, B], [np.zeros((NU, NX)), -np.eye(NU) / p.tau_m]])
        B = np.vstack([np.zeros((NX, NU)), np.eye(NU) / p.tau_m])
    if disturbance:
        A, B = _with_disturbance(A, B)
    return A, B


#: The setpoint design's inputs: roll and pitch setpoints [rad] and the collective thrust [N]
#: to the vehicle's own attitude loop (its yaw setpoint held: ``MpcDesign.attitude_loop``).
SETPOINT_INPUTS = ("roll_sp", "pitch_sp", "thrust")
#: Its extra prediction state: the collective thrust applied, lagging its command.
THRUST_STATE = NX
#: Its disturbance states (:func:`setpoint_linearization`): accelerations [m/s^2], then
#: offsets of the roll and pitch setpoints [rad].
SETPOINT_DISTURBANCES = ("ax", "ay", "az", "roll_offset", "pitch_offset")


def setpoint_linearization(
    p: QuadrotorParams, loop: Any, disturbance: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The hover linearisation with the vehicle's closed attitude loop in place of its
    rotors, for the setpoint design (Kamel, Stastny, Alexis and Siegwart 2017, Section 3).

    The state keeps eq. (2)'s layout, the rates ``wx, wy, wz`` being the Euler rates (equal
    to the body rates at hover), plus the thrust applied ``T`` (:data:`THRUST_STATE`, a
    deviation from ``m g``) and, with ``disturbance``, the accelerations of
    :func:`augmented_linearization`. Each axis ``a`` of roll, pitch and yaw answers its
    setpoint as identified (``loop``: an ``uavmpc.airframe.AttitudeLoop``), ``a'' = (k a_sp
    - a) / T^2 - 2 zeta a' / T``; the yaw setpoint is the held heading, 0. The thrust
    follows its command with ``loop.thrust_time_constant``; ``vz' = T / m``; ``vx' = g
    theta``, ``vy' = -g phi`` as in eq. (15). Inputs: :data:`SETPOINT_INPUTS`.

    With ``disturbance`` the state ends with :data:`SETPOINT_DISTURBANCES`: the three
    accelerations and an offset of the roll and of the pitch setpoint, constant: offset-free
    in the attitude too, as the vehicle's loop holds a torque (a rotor fault, a centre of
    mass off the rotors' centroid) with a steady angle error, which no translational
    disturbance explains (a Crazyflie's 20 % rotor loss: 0.14 rad under RotorPy's PD)."""
    n = NX + 1
    A = np.zeros((n, n))
    A[0:3, 6:9] = np.eye(3)
    A[3:6, 9:12] = np.eye(3)
    A[6, 4], A[7, 3], A[8, THRUST_STATE] = p.g, -p.g, 1.0 / p.m
    B = np.zeros((n, len(SETPOINT_INPUTS)))
    for axis in range(3):
        T, zeta, k = loop.time_constant[axis], loop.damping[axis], loop.gain[axis]
        A[9 + axis, 3 + axis], A[9 + axis, 9 + axis] = -1.0 / T**2, -2.0 * zeta / T
        if axis < 2:
            B[9 + axis, axis] = k / T**2
    tau = loop.thrust_time_constant
    A[THRUST_STATE, THRUST_STATE], B[THRUST_STATE, 2] = -1.0 / tau, 1.0 / tau
    if disturbance:
        A, B = _with_disturbance(A, B)
        n = len(A)  # the offsets act as the setpoints do
        A = np.block([[A, B[:, :2]], [np.zeros((2, n + 2))]])
        B = np.vstack([B, np.zeros((2, B.shape[1]))])
    return A, B


def attitude_loop_linearization(
    params: QuadrotorParams, gains: tuple[float, float], tau_m: float, gain: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """The vehicle as it is under a PD attitude loop (``gains``: ``(kp, kd)``), linearised
    about hover: continuous ``(A, B)``; the setpoint design predicts with its identified
    model instead (:func:`setpoint_linearization`).

    The state is ``x`` (12, the rates as Euler rates) and, with rotors that lag (``tau_m >
    0`` [s]), the angular accelerations their moments make (3) and their thrust less ``m
    g`` (1); the inputs are :data:`SETPOINT_INPUTS` (deviations from hover; the yaw
    setpoint the held heading, 0). Each axis closes ``tau_m a''' + a'' + c kd a' + c kp a =
    c kp a_sp`` (the law of ``uavmpc.sim.attitude_loop``, RotorPy's ``cmd_ctatt``), ``c =
    gain`` the rotors' thrust per command over the controller's belief: a thrust-coefficient
    error scales the moments and the thrust alike.
    """
    kp, kd = (c * gain for c in gains)
    lag = tau_m > 0
    n = NX + 4 * lag
    A, B = np.zeros((n, n)), np.zeros((n, 3))
    A[0:3, 6:9], A[3:6, 9:12] = np.eye(3), np.eye(3)
    A[6, 4], A[7, 3] = params.g, -params.g
    rows = range(NX, NX + 3) if lag else range(9, 12)  # where the PD's accelerations enter
    for axis, r in enumerate(rows):
        A[r, 3 + axis], A[r, 9 + axis] = -kp, -kd
        B[r, axis] = kp if axis < 2 else 0.0
    if lag:
        A[9:12, NX : NX + 3] = np.eye(3)
        A[8, NX + 3] = 1.0 / params.m
        B[NX + 3, 2] = gain
        A[NX:], B[NX:] = A[NX:] / tau_m, B[NX:] / tau_m
        A[NX:, NX:] -= np.eye(4) / tau_m
    else:
        B[8, 2] = gain / params.m
    return A, B


def _with_disturbance(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A, B`` with a constant acceleration ``[ax, ay, az]`` on vx', vy', vz' as three more
    states (offset-free MPC)."""
    n, nd = len(A), 3
    E = np.zeros((n, nd))
    E[6:9] = np.eye(nd)
    A = np.block([[A, E], [np.zeros((nd, n + nd))]])
    return A, np.vstack([B, np.zeros((nd, B.shape[1]))])


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u`` at ``Ts``: ``(F, G)``."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    phi = scipy.linalg.expm(block * Ts) * _reachable(block)
    return phi[:n, :n], phi[:n, n:]


def _reachable(M: np.ndarray) -> np.ndarray:
    """1 where ``expm(M)`` can be nonzero (j reaches i in the graph of M), else 0.

    Outside this pattern every power of M, so the exponential, is exactly zero; expm's
    Pade solve leaves roundoff there (1e-53 to 2e-16, depending on the processor's BLAS),
    which would otherwise change the generated code's sparsity from machine to machine.
    """
    reach = (np.eye(len(M)) + (M != 0)) > 0
    for _ in range(int(np.ceil(np.log2(len(M))))):  # paths of length <= n by squaring
        reach = (reach.astype(np.int64) @ reach.astype(np.int64)) > 0
    return reach.astype(float)


def riccati_terminal_weight(
    F: np.ndarray, G: np.ndarray, Q: np.ndarray, R1: np.ndarray
) -> np.ndarray:
    """Terminal weight ``P`` solving the discrete algebraic Riccati equation (24)."""
    P = scipy.linalg.solve_discrete_are(F, G, Q, R1)
    return 0.5 * (P + P.T)


def hover_state(position: np.ndarray, p: QuadrotorParams) -> np.ndarray:
    """Hover state ``[x y z_bar 0 ... 0]`` at a 2-D ``position``."""
    x = np.zeros(NX)
    x[0:2] = position
    x[2] = p.z_bar
    return x
