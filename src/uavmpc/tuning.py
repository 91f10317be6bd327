"""The flight design's weights as a function of the airframe: the rule ``uavmpc-codegen``
runs (:func:`flight_tuning`), and the small-signal model of one agent's loop it is run on
(:class:`LinearLoop`): the unconstrained MPC (23) as a linear feedback, derived here with
numpy from the cost (not from the generated code), the on-board Kalman filter, and the
linearised plant with a motor lag of its own."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cache

import numpy as np

from uavmpc.agent.estimation import EstimatorSettings, kalman_gain
from uavmpc.design import MpcDesign
from uavmpc.model import DISTURBANCE_STATES, NU, NX, augmented_linearization, zoh


def mpc_feedback(d: MpcDesign) -> tuple[np.ndarray, np.ndarray]:
    """``(Kx, Ku)`` with ``v_0 = Kx x0 + Ku u_prev`` minimising (23a) without constraints,
    the objective being the equilibrium for the disturbance in ``x0`` (``objective``)."""
    F, G = d.prediction_model()
    N, n = d.horizon, d.nx
    Phi = np.vstack([np.linalg.matrix_power(F, k + 1) for k in range(N)])
    Gam = np.zeros((N * n, N * NU))
    for k in range(N):
        for j in range(k + 1):
            Gam[k * n : (k + 1) * n, j * NU : (j + 1) * NU] = np.linalg.matrix_power(F, k - j) @ G
    Qb = np.kron(np.eye(N), d.Q_prediction)
    Qb[-n:, -n:] += d.terminal_weight()
    D = np.eye(N * NU) - np.eye(N * NU, k=-NU)  # input increments
    E1 = np.eye(N * NU, NU)
    R2b = np.kron(np.eye(N), d.R2)
    H = Gam.T @ Qb @ Gam + np.kron(np.eye(N), d.R1) + D.T @ R2b @ D
    obj = np.zeros((n, n))  # x0 -> the objective: the equilibrium for x0's disturbance
    if d.disturbance:
        nd = len(DISTURBANCE_STATES)
        obj[:, n - nd :] = np.column_stack([d.objective(np.zeros(NX), e) for e in np.eye(nd)])
    V = np.linalg.solve(H, np.hstack([Gam.T @ Qb @ (np.vstack([obj] * N) - Phi), D.T @ R2b @ E1]))
    return V[:NU, :n], V[:NU, n:]


class LinearLoop:
    """The linearised loop plant - filter - MPC of a design, its feedback and filter gain
    computed once; :meth:`matrix` for a plant whose motors lag by ``plant_tau``."""

    def __init__(self, design: MpcDesign, estimator: EstimatorSettings | None = None) -> None:
        self.design = d = design
        self.Kx, self.Ku = mpc_feedback(d)
        self.F, self.G = d.prediction_model()
        self.L = kalman_gain(d, estimator or EstimatorSettings()) if d.nx > NX else np.eye(d.nx, NX)

    def matrix(self, plant_tau: float) -> np.ndarray:
        """The loop's transition matrix over one sample, on the state [plant (12, and its 4
        rotors with a lag), predicted estimate, previous input]; the estimate is corrected
        first."""
        d, F, G, L, Kx, Ku = self.design, self.F, self.G, self.L, self.Kx, self.Ku
        p = dataclasses.replace(d.params, tau_m=plant_tau) if plant_tau > 0 else d.params
        Fp, Gp = zoh(*augmented_linearization(p, plant_tau > 0, False), d.params.Ts)
        n = d.nx
        Cp, C = np.eye(NX, len(Fp)), np.eye(NX, n)
        corr_p, corr_m = L @ Cp, np.eye(n) - L @ C
        vp, vm = Kx @ corr_p, Kx @ corr_m
        return np.block(
            [
                [Fp + Gp @ vp, Gp @ vm, Gp @ Ku],
                [F @ corr_p + G @ vp, F @ corr_m + G @ vm, G @ Ku],
                [vp, vm, Ku],
            ]
        )

    def spectral_radius(self, plant_tau: float) -> float:
        return float(max(abs(np.linalg.eigvals(self.matrix(plant_tau)))))

    def settling_time(self, plant_tau: float, tol: float = 0.05, horizon: float = 20.0) -> float:
        """Time for a 1 m position error along x (in the plant and the estimate alike) to
        stay within ``tol`` [s]; ``horizon`` if never."""
        M, Ts = self.matrix(plant_tau), self.design.params.Ts
        m = len(M) - self.design.nx - NU  # the plant's states
        x = np.zeros(len(M))
        x[0] = x[m] = 1.0
        errors = []
        for _ in range(int(round(horizon / Ts))):
            errors.append(abs(x[0]))
            x = M @ x
        late = np.flatnonzero(np.asarray(errors) > tol)
        return (late[-1] + 1) * Ts if late.size else 0.0


def spectral_radius(d: MpcDesign, plant_tau: float, est: EstimatorSettings | None = None) -> float:
    """Of the loop plant (motor lag ``plant_tau``, 0: none) - filter - MPC, linearised."""
    return LinearLoop(d, est).spectral_radius(plant_tau)


def steady_offset(d: MpcDesign, accel: np.ndarray) -> np.ndarray:
    """Steady state (12,) of the paper-style loop (MPC on the measured state, no
    disturbance model) under a constant horizontal acceleration ``accel`` on the model."""
    Kx, Ku = mpc_feedback(d)
    F, G = d.prediction_model()
    Fd, _ = zoh(*augmented_linearization(d.params, False, True), d.params.Ts)
    e = Fd[:NX, NX : NX + len(accel)] @ accel  # what the wind adds over one sample
    K = np.linalg.solve(np.eye(NU) - Ku, Kx)  # u = Kx x + Ku u at rest
    return np.linalg.solve(np.eye(NX) - F - G @ K, e)


# --- the rule ------------------------------------------------------------------------------
#: The motor time constants the flight design must tolerate, as multiples of its model's
#: (``[plant]`` mismatch: half to twice as slow).
LAG_RANGE = (0.5, 0.75, 1.0, 1.5, 2.0)
#: The largest spectral radius of the linearised loop allowed over LAG_RANGE: a disturbance
#: decays at least to 1/e in 20 samples (4 s at Ts = 0.2 s). The Qball-X4's weights reach
#: 0.937 at twice its motor lag.
MAX_RADIUS = 0.95
#: Times R1 and R2 may each be made 3x larger while the loop is not stable enough.
MAX_SLOWDOWNS = 5


def ramp_tilt(loop: LinearLoop, plant_tau: float, duration: float = 10.0) -> float:
    """The largest tilt [rad] of the linearised loop while its objective moves along x at
    1 m/s from rest (the reference governor's ramp, ``duration`` long); linear in the
    speed."""
    M, Ts = loop.matrix(plant_tau), loop.design.params.Ts
    m = len(M) - loop.design.nx - NU  # the plant's states
    x, peak = np.zeros(len(M)), 0.0
    for _ in range(int(round(duration / Ts))):
        x[0] -= Ts  # the objective moves on: the position errors of plant and estimate grow
        x[m] -= Ts
        x = M @ x
        peak = max(peak, float(np.abs(x[3:5]).max()))
    return peak


@dataclass(frozen=True)
class FlightTuning:
    """What :func:`tuned` found for a flight design (the manifest's ``tuning``).

    Attributes
    ----------
    lags : tuple of float
        The plant's motor time constants checked [s] (``LAG_RANGE`` times the model's).
    radius : tuple of float
        The loop's spectral radius at each.
    settling_time : float
        Of a 1 m step at the model's own lag [s] (within 5 cm).
    ramp_tilt : float
        The largest tilt per m/s of objective speed over the lags [rad s/m].
    slowdowns : int
        How many times R1 and R2 were made 3x larger than the scaled Qball-X4 weights.
    """

    lags: tuple[float, ...]
    radius: tuple[float, ...]
    settling_time: float
    ramp_tilt: float
    slowdowns: int

    def to_dict(self) -> dict[str, object]:
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def tuned(design: MpcDesign) -> MpcDesign:
    """The flight design's rule, run by ``uavmpc-codegen`` for an airframe: ``design`` (a
    flight design with the Qball-X4's weights, ``MpcDesign.for_airframe``) with

    * R1 and R2 scaled by the airframe's thrust per unit input against its weight,
      ``(K / (m g))^2`` over the Qball-X4's, so that they weigh the same accelerations
      (the states' weights Q are physical already), then made 3x larger (both) until the
      linearised loop's spectral radius is at most ``MAX_RADIUS`` for every motor lag of
      ``LAG_RANGE`` (at most ``MAX_SLOWDOWNS`` times, else ValueError);
    * the reference governor's speed the largest, in steps of 0.1 m/s and at most the
      speed bound, whose ramp keeps the tilt within half its bound at every such lag
      (:func:`ramp_tilt`; the other half is left to the disturbances). The Qball-X4 at 2
      m/s (its first flight design's) failed 2 of 4 seeds at twice its motor lag.

    The Qball-X4's flight design is this rule's fixed point (``tests/test_airframes.py``).
    Ts and the horizon stay the paper's (0.2 s, 10: a 2 s preview), which every airframe
    here flies (its motors settle within a sample: tau_m <= 0.072 s).
    """
    return _tuned(design)[0]


def tuning_report(design: MpcDesign) -> FlightTuning:
    """The margins of a flight design as :func:`tuned` measures them."""
    return _tuned(design)[1]


@cache
def _tuned(design: MpcDesign) -> tuple[MpcDesign, FlightTuning]:
    from uavmpc.design import FLIGHT_WEIGHTS, QBALL_ACCELERATION

    p = design.params
    scale = (p.K / (p.m * p.g) / QBALL_ACCELERATION) ** 2
    r1, r2 = FLIGHT_WEIGHTS["r1"] * scale, FLIGHT_WEIGHTS["r2"] * scale
    lags = tuple(f * p.tau_m for f in LAG_RANGE)
    for slowdowns in range(MAX_SLOWDOWNS + 1):
        d = dataclasses.replace(design, r1=r1 * 3**slowdowns, r2=r2 * 3**slowdowns)
        loop = LinearLoop(d)
        radius = tuple(loop.spectral_radius(t) for t in lags)
        if max(radius) <= MAX_RADIUS:
            break
    else:
        raise ValueError(
            f"the flight design for airframe {design.airframe!r}: no weights found whose loop "
            f"is stable enough for motor lags {lags} s (spectral radius {max(radius):.3f} > "
            f"{MAX_RADIUS} after R made {3**MAX_SLOWDOWNS}x larger)"
        )
    tilt = max(ramp_tilt(loop, t) for t in lags)
    speed = min(design.state_bounds[3], 0.5 * design.state_bounds[0] / tilt)
    speed = np.floor(speed * 10 + 1e-9) / 10
    report = FlightTuning(lags, radius, float(loop.settling_time(p.tau_m)), tilt, slowdowns)
    return dataclasses.replace(d, objective_speed=float(speed)), report
