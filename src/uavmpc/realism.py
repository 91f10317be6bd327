"""A more realistic plant and network than the paper's (issue 6): every option is off by
default and switched on in a scenario's ``[realism]`` table (:class:`Realism`).

The controller knows none of this: it still predicts with the model of eq. (22), takes its
measurements for the truth and its neighbours' broadcasts for their current positions.

Rotor dynamics (``rotor_tau``)
    The paper neglects the motors' time constant (eq. 14: ``T_i = K u_i``). With it, the
    applied rotor input ``u_i`` follows the commanded one as ``du/dt = (u_cmd - u) / tau``.
    The commanded input is held over a sampling period, so this linear equation is solved
    exactly inside every RK4 sub-step, ``u(t0 + s) = u_cmd + (u(t0) - u_cmd) exp(-s / tau)``
    (:func:`rotor_inputs`), at the stage times ``s = 0, h/2, h`` of the body's RK4 step, in the
    generated plant (``codegen/plant.py``, the body rates from ``model.state_rates``). The
    alternative, the 4 rotor states appended to the RK4 state, is stable only for
    ``h < 2.79 tau`` (RK4's real stability interval), i.e. ``tau > 7 ms`` at the default
    ``h = Ts / 10 = 0.02 s``, and only approximates the exponential (2 % per step at
    ``h = tau``). The body's RK4 still integrates the rotors' transient by Simpson's rule,
    which needs ``h <= tau`` (error 3e-4 there, but 3.3 times the true lag at ``h = 20 tau``,
    which would not vanish as ``tau -> 0``): with rotor lag the plant takes
    ``max(substeps, ceil(Ts / tau))`` sub-steps (:meth:`Realism.plant_substeps`), and
    ``rotor_tau`` is 0 or at least ``ROTOR_TAU_MIN`` = 1 ms (200 sub-steps). Enabled level:
    ``ROTOR_TAU`` = 1/15 s, the Qball-X4's actuator bandwidth of 15 rad/s (Quanser's Qball-X4
    simulator notes: thrust ``K omega / (s + omega) u``, K = 120 N, omega = 15 rad/s; the
    ``tau_m`` of ``QuadrotorParams`` and of ``RECONSTRUCTION.md``'s Table I). An agent joins
    with its rotors at the hover input. With it this controller diverges (README).
Sensor noise (``position_noise``, ``velocity_noise``)
    Each agent measures its position ``(x, y, z)`` and velocity ``(vx, vy, vz)`` with
    independent zero-mean Gaussian white noise of the given standard deviations per axis,
    drawn afresh at every sample (the attitude and the rates are measured exactly). It
    controls from, and broadcasts, what it measured. Its mode switches (entering W, reaching
    an exit target) stay on the true position: they are discrete decisions a real agent
    would debounce.
Delay and packet loss (``delay``, ``packet_loss``; :class:`uavmpc.sim.disturbances.Network`)
    Lift Assumption 6. Every present agent broadcasts, at every sample, its (measured)
    position and whether it takes part in the tessellation. A broadcast arrives
    ``delay_steps = round(delay / Ts)`` samples later (half up), and each (sender, receiver)
    link loses it independently with probability ``packet_loss``; a receiver keeps the
    last position it received from each sender, and knows nothing of an agent it never
    heard from. Every agent then computes its own cell from what it received
    (:func:`uavmpc.agent.cells.receiver_sites`), instead of the one shared tessellation of
    the ideal network.
    Each agent keeps what reached it in its own neighbour table (``uavmpc.agent.neighbours``;
    the network only delivers). The fault alarm of IV-B, every broadcast of a faulty agent
    inside W (flagged ``MSG_LEAVING``), is taken as delivered at once and reliably, like the
    modes.
Frame loss (``frame_loss``)
    Each receiver misses everything sent to it at a sample (its radio busy or jammed) with
    probability ``frame_loss``, on top of ``packet_loss``: the agent then steps on its
    neighbour table alone.
Sensor glitches (``nan_rate``, ``outlier_rate``, ``outlier_size``;
:class:`uavmpc.sim.disturbances.Glitches`)
    At each sample and agent, with probability ``nan_rate`` one component of its measured
    state (drawn uniformly among the 12) is NaN (a sensor driver's glitch), and with
    probability ``outlier_rate`` one of the 9 a motion capture measures (position, attitude,
    velocity; the body rates are the gyro's) is off by ``+-outlier_size`` in its unit (m,
    rad, m/s: a marker swap). The agent's input checks reject the NaN and, with
    the flight design, the outlier (``uavmpc.agent.measurement``).
Wind (``wind_mean``, ``wind_gust``, ``wind_tau``; :class:`uavmpc.sim.disturbances.Wind`)
    A horizontal acceleration on every agent, ``a = wind_mean + g``, entering the plant only
    (``model.state_rates``' ``accel``): the mean is common, the gust ``g`` is an
    Ornstein-Uhlenbeck process per agent and axis, ``dg = -g / tau dt + sigma sqrt(2 / tau)
    dW``, stationary standard deviation ``sigma = wind_gust`` and correlation time
    ``tau = wind_tau`` (default ``WIND_TAU`` = 2 s: the MIL-F-8785C low-altitude scale
    length ``L_u`` of ~23 m, at its 10 ft floor, over a ~10 m/s wind). It is sampled
    exactly at ``Ts`` and held over each period (``Ts / tau = 0.1``). Accelerations, not
    forces: a force F on the 1.4 kg Qball-X4 is ``F / 1.4`` m s^-2 (e.g. quadratic drag
    ``0.5 rho C_d A v^2`` of a breeze of speed v).

Randomness: each model draws from its own stream, ``numpy.random.default_rng([seed,
stream])`` with the scenario's seed, at every sample whether or not an agent is present, so
a run reproduces exactly and switching one option on does not change another's draws.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from uavmpc.geometry import is_finite_real
from uavmpc.model import QuadrotorParams

#: Rotor time constant of the enabled option [s]: the Qball-X4's 1/15 s (``tau_m``).
ROTOR_TAU = QuadrotorParams.tau_m
#: Smallest nonzero rotor time constant [s]: below it the lag is negligible against
#: Ts = 0.2 s and would need more than 200 RK4 sub-steps per period (``ROTOR_SUBSTEP``).
ROTOR_TAU_MIN = 1e-3
#: Largest RK4 sub-step with rotor lag, in units of ``rotor_tau`` (``plant_substeps``).
ROTOR_SUBSTEP = 1.0
#: Default correlation time of the wind gusts [s] (module docstring).
WIND_TAU = 2.0


def _pair(v: object) -> bool:
    ok = isinstance(v, tuple | list | np.ndarray) and np.ndim(v) == 1 and len(v) == 2
    return ok and all(map(is_finite_real, v))


#: Allowed values of the :class:`Realism` fields: name -> (test, description).
REALISM_RULES = {
    "rotor_tau": (
        lambda v: is_finite_real(v) and (v == 0 or ROTOR_TAU_MIN <= v <= 1.0),
        f"0 (no rotor lag) or a number in [{ROTOR_TAU_MIN:g}, 1] [s] (true: the Qball-X4's "
        f"{ROTOR_TAU:.4g} s)",
    ),
    "position_noise": (lambda v: is_finite_real(v) and v >= 0, "a number >= 0 [m] (0: exact)"),
    "velocity_noise": (lambda v: is_finite_real(v) and v >= 0, "a number >= 0 [m/s] (0: exact)"),
    "delay": (
        lambda v: is_finite_real(v) and v >= 0,
        "a number >= 0 [s], rounded to a multiple of Ts",
    ),
    "packet_loss": (lambda v: is_finite_real(v) and 0 <= v < 1, "a probability in [0, 1)"),
    "frame_loss": (lambda v: is_finite_real(v) and 0 <= v < 1, "a probability in [0, 1)"),
    "nan_rate": (lambda v: is_finite_real(v) and 0 <= v <= 1, "a probability in [0, 1]"),
    "outlier_rate": (lambda v: is_finite_real(v) and 0 <= v <= 1, "a probability in [0, 1]"),
    "outlier_size": (lambda v: is_finite_real(v) and v > 0, "a number > 0 (in each unit)"),
    "wind_mean": (_pair, "[ax, ay], two numbers [m/s^2]"),
    "wind_gust": (lambda v: is_finite_real(v) and v >= 0, "a number >= 0 [m/s^2] (0: no gusts)"),
    "wind_tau": (lambda v: is_finite_real(v) and v > 0, "a number > 0 [s]"),
}


@dataclass(frozen=True)
class Realism:
    """The realism options of a scenario; the defaults switch everything off (the paper's
    plant and Assumption 6).

    Attributes
    ----------
    rotor_tau : float
        Rotor time constant [s]; 0: the applied input is the commanded one.
    position_noise, velocity_noise : float
        Standard deviation of the measurement noise per axis [m], [m/s].
    delay : float
        Age of the neighbours' positions [s], rounded to a multiple of Ts.
    packet_loss : float
        Probability that a receiver misses a broadcast.
    frame_loss : float
        Probability that a receiver misses every broadcast of a sample.
    nan_rate, outlier_rate : float
        Probability per agent and sample that one component of its measured state is NaN,
        or off by ``outlier_size`` (either sign).
    outlier_size : float
        Size of an outlier, in the component's unit.
    wind_mean : (ax, ay)
        Mean wind acceleration [m/s^2].
    wind_gust : float
        Stationary standard deviation of the gusts per axis [m/s^2].
    wind_tau : float
        Correlation time of the gusts [s].
    """

    rotor_tau: float = 0.0
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    delay: float = 0.0
    packet_loss: float = 0.0
    frame_loss: float = 0.0
    nan_rate: float = 0.0
    outlier_rate: float = 0.0
    outlier_size: float = 1.0
    wind_mean: tuple[float, float] = (0.0, 0.0)
    wind_gust: float = 0.0
    wind_tau: float = WIND_TAU

    def __post_init__(self) -> None:
        for name, (ok, allowed) in REALISM_RULES.items():
            value = getattr(self, name)
            if not ok(value):
                raise ValueError(f"{name} must be {allowed}, got {value!r}")
        object.__setattr__(self, "wind_mean", tuple(float(c) for c in self.wind_mean))

    @property
    def rotor_lag(self) -> bool:
        return self.rotor_tau > 0

    @property
    def sensor_noise(self) -> bool:
        return self.position_noise > 0 or self.velocity_noise > 0

    @property
    def network(self) -> bool:
        """Whether the neighbours' positions may be stale (each agent computes its own cell)."""
        return self.delay > 0 or self.packet_loss > 0 or self.frame_loss > 0

    @property
    def glitches(self) -> bool:
        """Whether measurements may be NaN or outliers (``nan_rate``, ``outlier_rate``)."""
        return self.nan_rate > 0 or self.outlier_rate > 0

    @property
    def wind(self) -> bool:
        return any(c != 0 for c in self.wind_mean) or self.wind_gust > 0

    @property
    def disturbed_plant(self) -> bool:
        """Whether the plant differs from the paper's (rotor lag or wind)."""
        return self.rotor_lag or self.wind

    @property
    def enabled(self) -> bool:
        return self.disturbed_plant or self.sensor_noise or self.network or self.glitches

    def plant_substeps(self, Ts: float, substeps: int) -> int:
        """RK4 sub-steps per sampling period: ``substeps``, or more with rotor lag, so that
        the sub-step is at most ``rotor_tau`` (``ROTOR_SUBSTEP``)."""
        if not self.rotor_lag:
            return substeps
        return max(substeps, int(np.ceil(Ts / (ROTOR_SUBSTEP * self.rotor_tau) - 1e-9)))

    def delay_steps(self, Ts: float) -> int:
        """``delay`` in samples: ``delay / Ts`` rounded half up."""
        return int(np.floor(self.delay / Ts + 0.5 + 1e-9))

    def to_dict(self) -> dict[str, float | list[float]]:
        """The ``[realism]`` table (every key)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["wind_mean"] = list(self.wind_mean)
        return d


# --- the rotors -----------------------------------------------------------------------------
def rotor_inputs(r0, u_cmd, decay):
    """Applied rotor inputs ``u_cmd + (r0 - u_cmd) decay``: the exact solution of
    ``du/dt = (u_cmd - u) / tau`` from ``r0`` after a time s with ``decay = exp(-s / tau)``
    (0 without lag). Numpy arrays or CasADi symbols (the generated plant uses this one)."""
    return u_cmd + (r0 - u_cmd) * decay
