"""The flight design's weights as a function of the airframe: the rule ``uavmpc-codegen``
runs (:func:`tuned`), and the small-signal model of one agent's loop it is run on
(:class:`LinearLoop`): the unconstrained MPC (23) as a linear feedback, derived here with
numpy from the cost (not from the generated code), the on-board Kalman filter, and the
linearised plant with a motor lag of its own (for the setpoint design, the vehicle with
its own attitude loop on those motors). :func:`stability_margins` of either: how far the
vehicle may be from the model."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from functools import cache

import numpy as np

from uavmpc.agent.estimation import EstimatorSettings, kalman_gain
from uavmpc.design import MpcDesign
from uavmpc.model import NX, attitude_loop_linearization, augmented_linearization, zoh


def mpc_feedback(d: MpcDesign) -> tuple[np.ndarray, np.ndarray]:
    """``(Kx, Ku)`` with ``v_0 = Kx x0 + Ku u_prev`` minimising (23a) without constraints,
    the objective being the equilibrium for the disturbance in ``x0`` (``objective``,
    ``objective_input``: the QP's ``x_obj`` and ``u_obj``, codegen/problem.py)."""
    F, G = d.prediction_model()
    N, n, nu = d.horizon, d.nx, d.nu
    Phi = np.vstack([np.linalg.matrix_power(F, k + 1) for k in range(N)])
    Gam = np.zeros((N * n, N * nu))
    for k in range(N):
        for j in range(k + 1):
            Gam[k * n : (k + 1) * n, j * nu : (j + 1) * nu] = np.linalg.matrix_power(F, k - j) @ G
    Qb = np.kron(np.eye(N), d.Q_prediction)
    Qb[-n:, -n:] += d.terminal_weight()
    D = np.eye(N * nu) - np.eye(N * nu, k=-nu)  # input increments
    E1 = np.eye(N * nu, nu)
    R1b, R2b = np.kron(np.eye(N), d.R1), np.kron(np.eye(N), d.R2)
    H = Gam.T @ Qb @ Gam + R1b + D.T @ R2b @ D
    obj = np.zeros((n, n))  # x0 -> the objective: the equilibrium for x0's disturbance
    u_obj = np.zeros((nu, n))  # x0 -> the inputs that hold it
    if d.disturbance:
        nd, unit = len(d.disturbance_states), np.eye(len(d.disturbance_states))
        obj[:, n - nd :] = np.column_stack([d.objective(np.zeros(NX), e) for e in unit])
        u_obj[:, n - nd :] = np.column_stack([d.objective_input(e) for e in unit])
    to_objective = Gam.T @ Qb @ (np.vstack([obj] * N) - Phi) + R1b @ np.vstack([u_obj] * N)
    V = np.linalg.solve(H, np.hstack([to_objective, D.T @ R2b @ E1]))
    return V[:nu, :n], V[:nu, n:]


class LinearLoop:
    """The linearised loop plant - filter - MPC of a design, its feedback and filter gain
    computed once; :meth:`matrix` for a plant whose motors lag by ``plant_tau``. A setpoint
    design's plant is the vehicle with its own attitude loop as it is (``attitude_gains``,
    the airframe's ``(kp, kd)``), not as identified: the margins then say how far the
    identified loop may be from the vehicle's."""

    def __init__(
        self,
        design: MpcDesign,
        estimator: EstimatorSettings | None = None,
        attitude_gains: tuple[float, float] | None = None,
    ) -> None:
        if design.setpoints != (attitude_gains is not None):
            raise ValueError(
                f"LinearLoop: the {design.name} design "
                + ("flies on the vehicle's attitude loop: give attitude_gains, the airframe's "
                   "(kp, kd)" if design.setpoints else "commands rotors: no attitude_gains")
            )  # fmt: skip
        self.attitude_gains = attitude_gains
        self.design = d = design
        self.Kx, self.Ku = mpc_feedback(d)
        self.F, self.G = d.prediction_model()
        self.L = kalman_gain(d, estimator or EstimatorSettings()) if d.nx > NX else np.eye(d.nx, NX)

    def matrix(self, plant_tau: float, delay: float = 0.0, gain: float = 1.0) -> np.ndarray:
        """The loop's transition matrix over one sample, on the state [plant (12, and its
        lag's: :meth:`vehicle`), predicted estimate, the last ``1 + delay // Ts`` inputs];
        the estimate is corrected first. The plant receives each input ``delay`` [s] late
        (computation and actuation latency, which the model does not know of) and makes
        ``gain`` times its thrust (a thrust coefficient, or a weight, off by that)."""
        d, F, G, L = self.design, self.F, self.G, self.L
        Fp, late, early, whole = self._plant(plant_tau, delay, gain)
        m, n, nu = len(Fp), d.nx, d.nu
        size = m + n + (whole + 1) * nu
        corr = np.hstack([L, np.zeros((n, m - NX))]), np.eye(n) - L @ np.eye(NX, n)
        past = [np.eye(nu, size, m + n + j * nu) for j in range(whole + 1)]  # v_{k-1-j}
        v = np.hstack([self.Kx @ corr[0], self.Kx @ corr[1], np.zeros((nu, size - m - n))])
        v += self.Ku @ past[0]  # this sample's input, from the state
        plant = np.zeros((m, size))
        plant[:, :m] = Fp
        plant += late @ (past[whole - 1] if whole else v) + early @ past[whole]
        estimate = F @ np.hstack([*corr, np.zeros((n, size - m - n))]) + G @ v
        return np.vstack([plant, estimate, v, *past[:-1]])

    def _plant(self, plant_tau: float, delay: float, gain: float) -> tuple:
        """``(Fp, late, early, whole)``: the plant's step ``Fp x + late v_{k-whole} + early
        v_{k-whole-1}`` when its input comes ``delay = whole Ts + rest`` late (the older
        input over the first ``rest`` of the sample)."""
        A, B = self.vehicle(plant_tau, gain)
        whole, rest = divmod(delay, self.design.params.Ts)
        Fl, late = zoh(A, B, self.design.params.Ts - rest)
        Fe, early = zoh(A, B, rest)
        return Fl @ Fe, late, Fl @ early, int(whole)

    def vehicle(self, plant_tau: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
        """The plant, continuous ``(A, B)`` on its state (12, then its lag's): the rotors
        of eq. (13) lagging by ``plant_tau``, or the setpoint design's vehicle with its own
        attitude loop (``attitude_gains``, ``model.attitude_loop_linearization``) on
        rotors lagging by ``plant_tau``; ``gain`` times the thrust per command."""
        d = self.design
        if self.attitude_gains is not None:
            return attitude_loop_linearization(d.params, self.attitude_gains, plant_tau, gain)
        p = dataclasses.replace(d.params, tau_m=plant_tau) if plant_tau > 0 else d.params
        A, B = augmented_linearization(p, plant_tau > 0, False)
        return A, B * gain

    def spectral_radius(self, plant_tau: float, delay: float = 0.0, gain: float = 1.0) -> float:
        return float(max(abs(np.linalg.eigvals(self.matrix(plant_tau, delay, gain)))))

    def disturbance_response(self, axis: int, frequencies: np.ndarray) -> np.ndarray:
        """How far a sinusoidal acceleration on the plant along ``axis`` (0, 1, 2: x, y, z)
        moves it: the amplitude of its position per m/s^2 at each of ``frequencies`` [Hz]
        (at the model's own motor lag), sampled as the loop samples it. A gust is such an
        acceleration; at low frequencies the loop's integral action cancels it."""
        M, Ts = self.matrix(self.design.params.tau_m), self.design.params.Ts
        A, _ = self.vehicle(self.design.params.tau_m, 1.0)
        push = np.zeros((len(A), 1))
        push[6 + axis] = 1.0  # the plant's velocity along axis
        E = np.zeros((len(M), 1))
        E[: len(A)] = zoh(A, push, Ts)[1]
        z = np.exp(2j * np.pi * np.asarray(frequencies, dtype=float) * Ts)
        return np.array([abs(np.linalg.solve(w * np.eye(len(M)) - M, E)[axis, 0]) for w in z])

    def settling_time(self, plant_tau: float, tol: float = 0.05, horizon: float = 20.0) -> float:
        """Time for a 1 m position error along x (in the plant and the estimate alike) to
        stay within ``tol`` [s]; ``horizon`` if never."""
        M, Ts = self.matrix(plant_tau), self.design.params.Ts
        m = len(M) - self.design.nx - self.design.nu  # the plant's states
        x = np.zeros(len(M))
        x[0] = x[m] = 1.0
        errors = []
        for _ in range(int(round(horizon / Ts))):
            errors.append(abs(x[0]))
            x = M @ x
        late = np.flatnonzero(np.asarray(errors) > tol)
        return (late[-1] + 1) * Ts if late.size else 0.0


@cache
def _loop(d: MpcDesign) -> LinearLoop:
    return LinearLoop(d)


def warn_if_unstable(d: MpcDesign, plant_tau: float) -> None:
    """A ``RuntimeWarning`` when a design with motor lag in its model (the flight design)
    has an unstable linearised loop on rotors of time constant ``plant_tau`` [s]: the
    swarm is then bound to diverge (the Crazyflie's on rotors without lag)."""
    if not d.rotor_lag or (radius := _loop(d).spectral_radius(plant_tau)) < 1.0:
        return
    m = stability_margins(_loop(d))
    warnings.warn(
        f"the {d.name} design of airframe {d.airframe!r} is unstable on this plant's motor "
        f"lag, {plant_tau:.3g} s (its model's {d.params.tau_m:.3g} s; linearised loop's "
        f"spectral radius {radius:.2f}): it is stable from {m['lag_low']:.2f} to "
        f"{m['lag']:.2f} times its model's lag; set the plant's ([realism] rotor_tau, "
        '[plant] motor_time_constant) or fly design = "paper"',
        RuntimeWarning,
        stacklevel=3,
    )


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
    K = np.linalg.solve(np.eye(d.nu) - Ku, Kx)  # u = Kx x + Ku u at rest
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
    m = len(M) - loop.design.nx - loop.design.nu  # the plant's states
    x, peak = np.zeros(len(M)), 0.0
    for _ in range(int(round(duration / Ts))):
        x[0] -= Ts  # the objective moves on: the position errors of plant and estimate grow
        x[m] -= Ts
        x = M @ x
        peak = max(peak, float(np.abs(x[3:5]).max()))
    return peak


#: Where the margins' searches stop: a motor lag this many times the model's (or its
#: inverse: then none, 0), a latency of this many seconds, a thrust this many times the
#: model's (or its inverse).
MARGIN_CAPS = {"lag": 10.0, "delay": 2.0, "gain": 10.0}


def _stability_edge(stable, start: float, cap: float, step: float) -> float:
    """The first value past ``start`` towards ``cap``, to 0.1 %, where ``stable`` fails
    (``cap`` if it never does): a geometric scan by ``step``, then bisection."""
    inside, x = start, start
    while (x := min(x * step, cap) if cap > start else max(x / step, cap)) != inside:
        if not stable(x):
            outside = x
            while abs(outside - inside) > 1e-3 * abs(inside):
                mid = 0.5 * (inside + outside)
                inside, outside = (mid, outside) if stable(mid) else (inside, mid)
            return inside
        inside = x
    return cap


def stability_margins(loop: LinearLoop) -> dict[str, float]:
    """How far the plant may be from the model before the linearised loop is unstable
    (spectral radius 1), one way at a time at the model's motor lag: its motor time
    constant (``lag_low``, ``lag``: times the model's; ``lag_low`` 0 when rotors without
    lag are stable too), a latency of its inputs (``delay`` [s]) and its
    thrust per command (``gain_low``, ``gain_high``: times the model's; a mass error acts
    on the vertical loop as its inverse). ``MARGIN_CAPS`` bound the searches."""
    tau = loop.design.params.tau_m
    if loop.spectral_radius(tau) >= 1.0:
        raise ValueError(
            f"stability_margins: the {loop.design.name} design's loop is unstable on its own "
            f"model (motor lag {tau} s): there is no margin to measure"
        )

    def rho(**kw: float) -> bool:
        return loop.spectral_radius(kw.pop("lag", 1.0) * tau, **kw) < 1.0

    caps = MARGIN_CAPS
    lag_low = _stability_edge(lambda f: rho(lag=f), 1.0, 1.0 / caps["lag"], 1.1)
    return {
        "lag_low": 0.0 if lag_low == 1.0 / caps["lag"] and rho(lag=0.0) else lag_low,
        "lag": _stability_edge(lambda f: rho(lag=f), 1.0, caps["lag"], 1.1),
        "delay": _stability_edge(lambda t: rho(delay=t - 0.01), 0.01, caps["delay"] + 0.01, 1.2)
        - 0.01,
        "gain_low": _stability_edge(lambda g: rho(gain=g), 1.0, 1.0 / caps["gain"], 1.1),
        "gain_high": _stability_edge(lambda g: rho(gain=g), 1.0, caps["gain"], 1.1),
    }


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
    margins : dict
        :func:`stability_margins`: the largest motor lag (times the model's), input latency
        [s] and thrust scale range the linearised loop tolerates, one at a time.
    """

    lags: tuple[float, ...]
    radius: tuple[float, ...]
    settling_time: float
    ramp_tilt: float
    slowdowns: int
    margins: dict[str, float]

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
      m/s (its first flight design's) failed 2 of 4 seeds at twice its motor lag. The
      faulty agent's (``exit_speed``) keeps it within the whole bound: alone on its way
      out it has nobody to avoid, and the slower it leaves the longer it stays among the
      others (at 1.1 m/s the barycenter rule's campaign had 245 collisions in 500).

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
    speed, exit_speed = (_ramp_speed(design, share / tilt) for share in (0.5, 1.0))
    settling = float(loop.settling_time(p.tau_m))
    report = FlightTuning(lags, radius, settling, tilt, slowdowns, stability_margins(loop))
    return dataclasses.replace(d, objective_speed=speed, exit_speed=exit_speed), report


def _ramp_speed(design: MpcDesign, per_tilt: float) -> float:
    """``per_tilt`` times the tilt bound [m/s], within the speed bound, down to 0.1 m/s."""
    speed = min(design.state_bounds[3], per_tilt * design.state_bounds[0])
    return float(np.floor(speed * 10 + 1e-9) / 10)
