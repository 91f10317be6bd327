"""On-board estimation for the flight design: a steady-state Kalman filter on the
prediction model (rotors and disturbance as states).

The flight design (``MpcDesign.flight``) predicts with the motor lag of eq. (14) and a
constant acceleration disturbance in x, y and z. Neither is measured: the rotors' states
follow from the commands through the model, and the disturbance shows as the part of the
measured velocity change that the commands do not explain (the wind; in z a weight or a
thrust unlike the model's). The filter estimates both,
with the 12 measured states, so that the MPC acts on an estimate, never on the raw noisy
measurement, and its objective is the steady state that cancels the estimated disturbance
(offset-free MPC: Pannocchia and Rawlings 2003; Maeder, Borrelli and Morari 2009, whose
condition holds here: the disturbance states are observable and as many as the tracked
positions). The gain is the stationary one of the discrete algebraic Riccati equation
(Anderson and Moore, *Optimal Filtering*, 1979): constant, so one matrix product per step.

Coordinates are the model's (``MpcSolver``): deviations from hover with absolute x, y and
``z - z_bar``; the rotors' states are effective inputs ``eta * u``, as the QP's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import scipy.linalg

from uavmpc.design import MpcDesign
from uavmpc.model import NU, NX


@dataclass(frozen=True)
class EstimatorSettings:
    """Noise levels that set the filter's gain (standard deviations).

    Attributes
    ----------
    position_noise, velocity_noise : float
        Of the measured position [m] and velocity [m/s]: the Qball-X4's motion capture
        measures 1 cm and 2 cm/s (``scenarios.QBALL``); the filter assumes 5 cm/s, so that it
        does not trust the velocity too much where it is noisier (``docs/realism_sweep.py``:
        with 2 cm/s assumed, 0.1 m/s of velocity noise passed 1 of 4 seeds, with 5 cm/s 4).
    altitude_noise : float
        Of the measured altitude [m], which the filter takes apart from the horizontal
        position: 3 cm, so that the altitude loop does not answer a noisier z as motion
        (``docs/realism_sweep.py``: with 1 cm assumed, 5 cm of position noise passed 2 of 4
        seeds, |vz| past its bound's tolerance; with 3 cm 4 of 4). The vertical channel is
        decoupled from the horizontal one in the hover model (15), so the horizontal gains
        are those of ``position_noise``.
    attitude_noise, rate_noise : float
        Of the measured angles [rad] and body rates [rad/s] (an IMU's).
    acceleration_noise : float
        Unmodelled horizontal and vertical acceleration per sample [m/s^2]: gusts, the
        nonlinear terms of eqs. (3)-(12) that eq. (15) drops.
    angular_acceleration_noise : float
        Unmodelled angular acceleration per sample [rad/s^2]: a motor lag unlike
        ``tau_m``, the gyroscopic terms of eqs. (10)-(12). Large against the IMU's noise, so
        the estimate follows the measured attitude and rates and corrects the rotors.
    rotor_noise : float
        Of the rotors' effective inputs per sample: a motor lag unlike ``tau_m``.
    disturbance_drift : float
        Change of the horizontal disturbance per sample [m/s^2]: how fast the estimate
        follows a changing wind (a random walk in the filter's model). 0.2: on RotorPy's
        Hummingbird (0.5 kg, whose drag a 0.5 m/s Dryden gust changes by 0.2 m/s^2) 4 of 4
        seeds meet the criteria, against 3 with 0.1 and 2 with 0.05; a 1 m/s outlier in vx
        still scores 169 at the gate of 100 (0.05: 255). 0.02 lagged the builtin plant's
        gusts of 2 s correlation.
    vertical_drift : float
        The same for the vertical disturbance [m/s^2], a weight or thrust unlike the
        model's: 0.1, which learns it within a few samples (a plant 20 % heavier, which
        sinks at 1.6 m/s^2 until then, sinks 0.46 m, against 0.77 m with 0.05) and keeps the
        outlier gate's reach: a 1 m/s outlier in vz scores 146 (0.05: 176; 0.5: 55, under
        the gate of 100, and such outliers then crashed agents).
    offset_drift : float
        The same for the setpoint design's roll and pitch setpoint offsets [rad].
    """

    position_noise: float = 0.01
    velocity_noise: float = 0.05
    altitude_noise: float = 0.03
    attitude_noise: float = 1e-3
    rate_noise: float = 1e-2
    acceleration_noise: float = 0.05
    angular_acceleration_noise: float = 2.0
    rotor_noise: float = 3e-3
    disturbance_drift: float = 0.2
    offset_drift: float = 0.003
    vertical_drift: float = 0.1


def _prior_covariance(design: MpcDesign, settings: EstimatorSettings) -> tuple[np.ndarray, ...]:
    """The filter's stationary prior covariance ``P`` (Riccati), its ``C`` and its ``V``."""
    F, _ = design.prediction_model()
    nx, s, Ts = design.nx, settings, design.params.Ts
    C = np.eye(NX, nx)
    noise = np.repeat([s.position_noise, s.attitude_noise, s.velocity_noise, s.rate_noise], 3)
    noise[2] = s.altitude_noise
    V = np.diag(noise**2)
    W = np.zeros(nx)
    W[0:3] = (0.5 * s.acceleration_noise * Ts**2) ** 2
    W[6:9] = (s.acceleration_noise * Ts) ** 2
    W[3:6] = (0.5 * s.angular_acceleration_noise * Ts**2) ** 2
    W[9:12] = (s.angular_acceleration_noise * Ts) ** 2
    if design.lag_states:  # the rotor inputs', or the setpoint design's thrust [N]
        unit = NU * design.params.K if design.setpoints else 1.0
        W[list(design.lag_states)] = (s.rotor_noise * unit) ** 2
    if design.disturbance:
        drift = [s.disturbance_drift**2] * 2 + [s.vertical_drift**2]
        drift += [s.offset_drift**2] * (len(design.disturbance_states) - 3)
        W[list(design.disturbance_states)] = drift
    return scipy.linalg.solve_discrete_are(F.T, C.T, np.diag(W), V), C, V


def kalman_gain(design: MpcDesign, settings: EstimatorSettings) -> np.ndarray:
    """Stationary gain ``L`` (nx, 12) of the filter ``x += L (y - C x)``, ``C = [I 0]``."""
    P, C, V = _prior_covariance(design, settings)
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + V)


def innovation_information(design: MpcDesign, settings: EstimatorSettings) -> np.ndarray:
    """``S^-1`` (12, 12): the inverse of the innovation's stationary covariance ``S = C P C'
    + V``, whose quadratic form is the chi-square statistic of the outlier gate."""
    P, C, V = _prior_covariance(design, settings)
    S = C @ P @ C.T + V
    return np.linalg.inv(0.5 * (S + S.T))


@cache
def _filter(design: MpcDesign, settings: EstimatorSettings) -> tuple[np.ndarray, ...]:
    """``(F, G, L, S^-1)``, once per design and settings (an expm and Riccati equations)."""
    F, G = design.prediction_model()
    return F, G, kalman_gain(design, settings), innovation_information(design, settings)


class KalmanEstimator:
    """The flight design's state, rotor and disturbance estimate for one agent.

    Parameters
    ----------
    design : MpcDesign
        The design the agent's solver was generated for (its prediction model).
    settings : EstimatorSettings, optional

    Notes
    -----
    Each sample: :meth:`correct` with the measurement, then the MPC, then :meth:`predict`
    with the effective input applied. The first measurement initialises the estimate
    (rotors at hover, no disturbance).
    """

    def __init__(self, design: MpcDesign, settings: EstimatorSettings | None = None) -> None:
        self.design = design
        self.settings = settings or EstimatorSettings()
        self.F, self.G, self.L, self.S_inv = _filter(design, self.settings)
        self.x: np.ndarray | None = None

    @property
    def disturbance(self) -> np.ndarray:
        """The estimated disturbance: ``[ax, ay, az]`` [m/s^2], with the setpoint design
        its setpoint offsets [rad] (``MpcDesign.disturbance_states``)."""
        if not self.design.disturbance or self.x is None:
            return np.zeros(len(self.design.disturbance_states) or 3)
        return self.x[list(self.design.disturbance_states)].copy()

    def correct(self, y: np.ndarray) -> np.ndarray:
        """The estimate after the measurement ``y`` (12, model coordinates); returns it."""
        y = np.asarray(y, dtype=float)
        if self.x is None:
            self.x = self.design.prediction_state(y)
        else:
            self.x = self.x + self.L @ (y - self.x[:NX])
        return self.x.copy()

    def innovation(self, y: np.ndarray) -> float:
        """The chi-square statistic ``r' S^-1 r`` of the innovation ``r = y - x[:12]`` of the
        measurement ``y`` (12, model coordinates), 12 degrees of freedom: large for an outlier
        (the outlier gate, ``ControllerSettings.gate``)."""
        r = np.asarray(y, dtype=float) - self.x[:NX]
        return float(r @ (self.S_inv @ r))

    def restart(self, y: np.ndarray) -> None:
        """Start the estimate anew from ``y`` after a gap without measurements: its quadrotor
        states are ``y``, the rotors and the disturbance are kept."""
        self.x[:NX] = np.asarray(y, dtype=float)

    def predict(self, v: np.ndarray) -> None:
        """The estimate at the next sample for the effective input ``v = eta * u_tilde``."""
        self.x = self.F @ self.x + self.G @ np.asarray(v, dtype=float)

    def input_fault(self, e_old: np.ndarray, e_new: np.ndarray, hover: np.ndarray) -> None:
        """A change of the inputs' effectiveness (a rotor fault, ``MpcDesign.
        input_effectiveness``): the physical inputs of the lagging states (the rotors, or
        the setpoint design's thrust) stay continuous, so their effective deviations ``e u
        - hover`` jump (``hover``: the healthy ``MpcDesign.hover_input()``)."""
        lag, states = list(self.design.lag_inputs), list(self.design.lag_states)
        if self.x is None or not lag:
            return
        r, ratio, h = self.x[states], (e_new / e_old)[lag], hover[lag]
        self.x[states] = ratio * (r + h) - h

    def attitude_fault(self, eta_old: np.ndarray, eta_new: np.ndarray) -> None:
        """The setpoint design's setpoint offsets that a change of rotor effectiveness
        brings (``MpcDesign.fault_offsets``): known at once, not learnt."""
        if self.x is None or not self.design.setpoints or not self.design.disturbance:
            return
        self.x[list(self.design.disturbance_states[3:])] += self.design.fault_offsets @ (
            np.asarray(eta_new) - np.asarray(eta_old)
        )
