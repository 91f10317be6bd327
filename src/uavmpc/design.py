"""The MPC design of Sections IV-A and V-A that the generated solvers are built for.

Everything here is baked into the generated C (the Hessian is factorised at code
generation time), so changing a field means rerunning ``uavmpc-codegen``. The values
that change at run time (targets, cells, workspace, input bounds, lambda) are solver
parameters instead.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

from uavmpc.airframe import DEFAULT_AIRFRAME, Airframe, AirframeError, AttitudeLoop
from uavmpc.design_inputs import DesignInputs
from uavmpc.model import (
    NU,
    NX,
    QuadrotorParams,
    augmented_linearization,
    riccati_terminal_weight,
    setpoint_linearization,
    zoh,
)

#: Indices of the bounded states of X, eqs. (16)-(17): phi, theta, psi, vx, vy, vz.
BOUNDED_STATES = (3, 4, 5, 6, 7, 8)
#: The tilt angles (phi, theta) and horizontal speeds (vx, vy), also bounded between samples
#: when ``intersample`` is set (psi's and vz's rate authority is too weak for them to hop
#: between samples). Measured without the speed rows: vy 4.99 -> 5.003 m/s at the samples
#: but 5.047 m/s in between.
INTERSAMPLE_STATES = (3, 4, 6, 7)
#: The designs by name (``MpcDesign.name``): the paper's, the flight design (rotor-level, with
#: the motor lag and a disturbance model) and the setpoint design (attitude setpoints).
DESIGNS = ("paper", "flight", "setpoint")
#: Soft-constraint slacks, one per kind of constraint (its own unit), in priority order.
SLACK_GROUPS = ("attitude", "velocity", "workspace", "terminal_cell")
#: The slack (index into SLACK_GROUPS) of each of BOUNDED_STATES.
STATE_SLACK = (0, 0, 0, 1, 1, 1)


#: The largest ``MpcDesign.max_agents``: a table of 65536 senders is 4.7 MB per agent.
MAX_AGENTS_LIMIT = 65536

#: The Qball-X4's thrust per unit input against its weight, ``K / (m g)``: the scale of the
#: flight weights (``uavmpc.tuning.tuned`` scales R by another airframe's against it).
QBALL_ACCELERATION = 120.0 / (1.4 * 9.81)
#: The reference governor's speed of ``MpcDesign.flight`` [m/s] (``uavmpc.tuning.tuned``).
FLIGHT_OBJECTIVE_SPEED = 1.1
#: Its speed for the faulty agent on its way out [m/s] (``uavmpc.tuning.tuned``).
FLIGHT_EXIT_SPEED = 2.2
#: Weights of ``MpcDesign.flight`` (its docstring says how they were chosen).
FLIGHT_WEIGHTS = {
    "q_diag": (100.0, 100.0, 1000.0, 1.0, 1.0, 100.0, 10.0, 10.0, 100.0, 30.0, 30.0, 100.0),
    "r1": 1000.0,
    "r2": 1.0e6,
    "state_bounds": (np.pi / 12, np.pi / 12, 0.1, 5.0, 5.0, 0.1),
}
#: Weights of the setpoint design (:meth:`MpcDesign.setpoint`): the flight design's on the
#: positions, speeds and yaw; its inputs are normalised by their bounds
#: (``MpcDesign.input_weights``).
SETPOINT_WEIGHTS = {
    "q_diag": (100.0, 100.0, 100.0, 1.0, 1.0, 100.0, 10.0, 10.0, 100.0, 1.0, 1.0, 1.0),
    "r1": 10.0,
    "r2": 100.0,
}
#: The setpoint design's thrust band about hover, as a share of the band the rotor limits
#: leave: the rest is the attitude loop's, whose differential thrust shares the rotors.
SETPOINT_THRUST_SHARE = 0.5
#: Its governor's speeds, at most this share of the airframe's speed bound (the Crazyflie's 1
#: m/s: governed at 1.1 m/s its lagging attitude loop overshot the bound by 0.05 m/s).
SETPOINT_SPEED_SHARE = 0.8
#: Its sampling times (the rates autopilots take setpoints at: 50 to 10 Hz) and horizon, the
#: paper's 10 (:func:`setpoint_rate`).
SETPOINT_RATES, SETPOINT_HORIZON = (0.02, 0.025, 0.04, 0.05, 0.1), 10


def setpoint_rate(loop: AttitudeLoop) -> tuple[float, int]:
    """The setpoint design's ``(Ts, horizon)`` for an identified attitude loop: the slowest
    of ``SETPOINT_RATES`` within the roll and pitch time constants (a sample never longer
    than the loop's response, so that the MPC shapes it rather than waits for it; the
    Qball-X4's 0.18 s gives 0.1 s, the Crazyflie's 0.064 s 0.05 s, the Hummingbird's 0.042 s
    0.04 s), and ``SETPOINT_HORIZON`` samples: a 0.5 s preview for the Crazyflie, whose
    agent must fit a Crazyflie app's 32 KB of RAM (the QP's work grows with the horizon
    squared: 68.8 KB in float at 20 samples, 31.8 KB at 10; both fly the lab built-ins)."""
    fastest = min(loop.time_constant[:2])
    Ts = max([t for t in SETPOINT_RATES if t <= fastest], default=SETPOINT_RATES[0])
    return Ts, SETPOINT_HORIZON


@dataclass(frozen=True)
class MpcDesign(DesignInputs):
    """Fixed-size MPC problem (23) and its limits.

    Attributes
    ----------
    horizon : int
        Prediction horizon ``Np``.
    q_diag : tuple of 12 floats
        Diagonal of ``Q``.
    r1 : float
        ``R1 = r1 * I4``.
    r2 : float
        ``R2 = r2 * I4``.
    state_bounds : tuple of 6 floats
        Symmetric bounds on phi, theta, psi, vx, vy, vz (eqs. 16-17), the default value of
        the ``x_max`` solver parameter.
    input_bound : float
        Default ``|u_tilde| <= input_bound`` on every rotor (Section V-A).
    max_faces : int
        Maximum number of faces ``M`` of a Voronoi cell (terminal set, Chebyshev LP).
        Raised by ``uavmpc-codegen --max-faces``.
    max_workspace_edges : int
        Maximum number of edges of the workspace polygon W.
        Raised by ``uavmpc-codegen --max-workspace-edges``.
    max_agents : int
        Maximum number of agents of a swarm: the onboard agent's neighbour table holds one
        message per sender, ids in ``[0, max_agents)`` (``neighbours.h``). 64 covers the
        campaigns' 5-30 agents with room; each entry costs 72 bytes of an agent's workspace
        in double (56 in float). Raised by ``uavmpc-codegen --max-agents``.
    slack_weights : tuple of 4 floats
        Exact (L1) penalties on the slacks of ``SLACK_GROUPS``: attitude [per rad], velocity
        [per m/s], workspace and terminal cell [per m]. The soft solution equals the hard
        one whenever the hard problem is feasible and each slack's multiplier stays below
        its weight. When the hard problem is infeasible they rank what gives way: the
        terminal cell and W first, then speed (its weight exceeds the terminal one times
        ``Np Ts`` = 2 s, so flying faster never pays to reach the cell), attitude last (a
        relaxed tilt leaves the range where the linear model holds: with one shared slack a
        start 11 m from its cell tilted to 3.1 rad and fell).
    slack_quadratic : float
        Small quadratic penalty on the slacks, which keeps the Hessian positive definite.
    attitude_loop : AttitudeLoop or None
        The setpoint design (:meth:`setpoint`): predict with the vehicle's identified closed
        attitude loop (``uavmpc.model.setpoint_linearization``) and command its roll and
        pitch setpoints and collective thrust (``uavmpc.model.SETPOINT_INPUTS``); None: the
        rotor-level designs.
    thrust_bound : float
        The setpoint design's ``|T - m g|`` bound [N] (its tilt setpoints are bounded by
        the tilt bound of X); unused by the rotor-level designs.
    rotor_lag : bool
        Predict with the motor lag of eq. (14) (``params.tau_m``): the state gains the four
        rotor inputs and the QP's decision variables are the commands. The paper neglects
        it (False); the flight design keeps it (:meth:`flight`).
    disturbance : bool
        Predict with a constant acceleration disturbance on vx, vy and vz as three more
        states (offset-free MPC in all three axes: the wind, and a mass or thrust unlike the
        model's), estimated on board; the objective is then the steady state that cancels
        it. False in the paper's design.
    airframe : str
        The name of the airframe whose model ``params``, ``input_bound`` and the tilt and
        speed parts of ``state_bounds`` are (:meth:`for_airframe`); informative.
    objective_speed : float
        The flight design's reference governor: the objective moves towards the mode's
        target at this speed at most [m/s] (``uavmpc.tuning.tuned`` chooses it); unused by
        the paper's design, which has none.
    exit_speed : float
        The same for the faulty agent on its way out (``OUTGOING``), alone with the whole
        tilt bound [m/s].
    intersample : bool
        Also bound ``INTERSAMPLE_STATES`` (phi, theta, vx, vy; eqs. 16-17) at the middle of
        every sampling interval. The angle rates are not bounded in X and the torque
        authority is large, so with bounds at the samples only the optimal inputs make the
        attitude hop beyond its bound between two samples (22 deg for a 15 deg bound, with
        bang-bang inputs); the midpoint rows limit that to about 2 deg. Not in the paper.
    """

    horizon: int = 10
    q_diag: tuple[float, ...] = (10, 10, 100, 1, 1, 100, 1, 1, 100, 1, 1, 100)
    r1: float = 1000.0
    r2: float = 10000.0
    state_bounds: tuple[float, ...] = (np.pi / 12, np.pi / 12, 0.01, 5.0, 5.0, 0.1)
    input_bound: float = 0.015
    max_faces: int = 16
    max_workspace_edges: int = 8
    max_agents: int = 64
    slack_weights: tuple[float, ...] = (1.0e8, 1.0e7, 1.0e6, 1.0e6)
    slack_quadratic: float = 1.0e4
    intersample: bool = True
    rotor_lag: bool = False
    disturbance: bool = False
    attitude_loop: AttitudeLoop | None = None
    thrust_bound: float = 0.0
    params: QuadrotorParams = field(default_factory=QuadrotorParams)
    airframe: str = DEFAULT_AIRFRAME
    objective_speed: float = 2.0
    exit_speed: float = 5.0

    @classmethod
    def for_airframe(
        cls, airframe: Airframe, design: str = "paper", **changes: object
    ) -> MpcDesign:
        """The paper's (``design="paper"``) or the flight design for ``airframe``: its model
        (:meth:`Airframe.params`, at the design's Ts and altitude unless ``changes`` give
        ``params``), its input bound and its bounds of X with the design's yaw bound. The
        default airframe gives ``MpcDesign()`` and ``MpcDesign.flight()`` exactly."""
        if design not in DESIGNS:
            raise ValueError(f"design must be one of {', '.join(DESIGNS)}, got {design!r}")
        if design == "setpoint":
            return cls.setpoint(airframe, **changes)
        base = cls.flight() if design == "flight" else cls()
        Ts, z_bar = base.params.Ts, base.params.z_bar
        given = changes.pop("params", None)
        if isinstance(given, QuadrotorParams):
            Ts, z_bar = given.Ts, given.z_bar
        return dataclasses.replace(
            base,
            airframe=airframe.name,
            params=airframe.params(Ts, z_bar),
            input_bound=airframe.qp_input_bound,
            state_bounds=airframe.state_bounds(base.state_bounds[2]),
            **changes,
        )

    @classmethod
    def flight(cls, **changes: object) -> MpcDesign:
        """The flight design: the motor lag in the prediction model, a disturbance model for
        offset-free tracking, and weights retuned for robustness to the motor lag.

        The weights (``FLIGHT_WEIGHTS``) come from a search on the linearised closed loop
        (MPC without constraints, Kalman filter, plant with motor lags from 0 to 0.12 s):
        the paper's ``R2`` made 100 times larger slows the input changes and the roll and
        pitch rates weigh 30, which keeps the loop stable for every lag in that range
        (spectral radius <= 0.89) where the paper's weights are unstable below 20 ms of
        lag; the position weight 100 keeps a 1 m step settling in 1.6 s.

        The altitude weighs 1000. The vertical loop is decoupled from the horizontal one
        in the hover model (15), so this moves none of the margins (``tuning_report``:
        they are the horizontal loop's) and halves the altitude's response to a vertical
        force at 0.02-0.2 Hz, where gusts move a resting agent (0.154 m per m/s^2 at 0.1 Hz,
        against 0.31 with 100: ``docs/vertical_gusts.py``). With 100, 10 of 300 trials on
        RotorPy's Dryden gusts ended 5.1-6.7 cm off their altitude against the 5 cm
        tolerance; with 1000 those ten end within 2.0-4.0 cm.

        The bounds are the paper's but for ``|psi| <= 0.1`` rad (the paper's 0.01). The
        linear model (15) lacks the Euler-rate coupling ``psi' = (wy sin phi + wz cos phi) /
        cos theta``, so no design holds 0.01 on the nonlinear plant while it manoeuvres (the
        paper's reaches 0.054-0.08); held at 0.01 through the attitude slack, the MPC spends
        the rotors' whole differential range on yaw torque (inputs (+, +, -, -) at their
        bounds) and loses roll and pitch, which with a motor lag unlike the model's grew
        into a swinging of several metres."""
        flight = {"rotor_lag": True, "disturbance": True, **FLIGHT_WEIGHTS}
        speeds = {"objective_speed": FLIGHT_OBJECTIVE_SPEED, "exit_speed": FLIGHT_EXIT_SPEED}
        return cls(**{**flight, **speeds, **changes})

    @classmethod
    def setpoint(cls, airframe: Airframe, **changes: object) -> MpcDesign:
        """The setpoint design for ``airframe``: its identified attitude loop
        (``airframe.attitude_loop``) in the prediction, the flight design's disturbance model
        and governor, roll and pitch setpoints within the tilt bound and the thrust within
        ``SETPOINT_THRUST_SHARE`` of the band about hover that the rotor limits leave."""
        return cls(**{**_setpoint_fields(airframe, changes.pop("params", None)), **changes})

    @property
    def name(self) -> str:
        """``"paper"``, ``"flight"`` or ``"setpoint"`` (:data:`DESIGNS`: the prediction
        model's name)."""
        if self.setpoints:
            return "setpoint"
        return "flight" if self.rotor_lag or self.disturbance else "paper"

    def __post_init__(self) -> None:
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"MpcDesign.horizon must be a positive integer, got {self.horizon!r}")
        if len(self.q_diag) != NX or min(self.q_diag) <= 0:
            raise ValueError("MpcDesign.q_diag must hold 12 positive weights (Q > 0)")
        if self.r1 <= 0 or self.r2 <= 0:
            raise ValueError("MpcDesign.r1 and r2 must be positive (R1, R2 > 0)")
        if len(self.state_bounds) != len(BOUNDED_STATES) or min(self.state_bounds) <= 0:
            raise ValueError("MpcDesign.state_bounds must hold 6 positive bounds")
        if len(self.slack_weights) != len(SLACK_GROUPS) or min(self.slack_weights) <= 0:
            raise ValueError(
                f"MpcDesign.slack_weights must hold {len(SLACK_GROUPS)} positive weights"
            )
        for name in ("max_faces", "max_workspace_edges"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 3):
                raise ValueError(f"MpcDesign.{name} must be an integer >= 3")
        if self.setpoints and (self.rotor_lag or not self.thrust_bound > 0):
            raise ValueError("the setpoint design (attitude_loop) predicts no rotors "
                             "(rotor_lag False) and needs thrust_bound > 0")  # fmt: skip
        if not (isinstance(self.max_agents, int) and 2 <= self.max_agents <= MAX_AGENTS_LIMIT):
            raise ValueError(
                f"MpcDesign.max_agents must be an integer in [2, {MAX_AGENTS_LIMIT}], got "
                f"{self.max_agents!r}"
            )

    @property
    def Q(self) -> np.ndarray:
        return np.diag(np.asarray(self.q_diag, dtype=float))

    @property
    def R1(self) -> np.ndarray:
        return self.r1 * np.diag(self.input_weights)

    @property
    def R2(self) -> np.ndarray:
        return self.r2 * np.diag(self.input_weights)

    @property
    def nx(self) -> int:
        """Size of the prediction state: eq. (2)'s 12, plus the lagging inputs (4 rotors, or
        the setpoint design's thrust) and 3 disturbances."""
        return NX + len(self.lag_inputs) + len(self.disturbance_states)

    @property
    def Q_prediction(self) -> np.ndarray:
        """``Q`` on the prediction state: the rotors and the disturbance carry no weight."""
        Q = np.zeros((self.nx, self.nx))
        Q[:NX, :NX] = self.Q
        return Q

    def prediction_model(self, Ts: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(F, G)`` of the prediction (23c), exact at ``Ts`` (default: the model's)."""
        if self.setpoints:
            A, B = setpoint_linearization(self.params, self.attitude_loop, self.disturbance)
        else:
            A, B = augmented_linearization(self.params, self.rotor_lag, self.disturbance)
        return zoh(A, B, self.params.Ts if Ts is None else Ts)

    def terminal_weight(self) -> np.ndarray:
        """``P`` of eq. (24) on the controllable part (the disturbance is not: the objective
        is the steady state for the current disturbance, so the error does not see it)."""
        F, G = self.prediction_model()
        n = self.nx - len(self.disturbance_states)
        P = np.zeros((self.nx, self.nx))
        P[:n, :n] = riccati_terminal_weight(F[:n, :n], G[:n], self.Q_prediction[:n, :n], self.R1)
        return P

    def prediction_state(
        self, x: np.ndarray, rotors: np.ndarray | None = None, disturbance: np.ndarray | None = None
    ) -> np.ndarray:
        """The prediction state of quadrotor state ``x`` (12): with the lagging inputs'
        states (``rotors``: the flight design's rotors' effective inputs, the setpoint
        design's thrust) and the disturbance appended (default 0)."""
        parts = [np.asarray(x, dtype=float)]
        nl, nd = len(self.lag_inputs), len(self.disturbance_states)
        if nl:
            parts.append(np.zeros(nl) if rotors is None else np.asarray(rotors, dtype=float))
        if nd:
            parts.append(np.zeros(nd) if disturbance is None else np.asarray(disturbance, float))
        return np.concatenate(parts)

    def objective_input(self, disturbance: np.ndarray | None = None) -> np.ndarray:
        """The effective input deviations (nu,) that hold the equilibrium under a constant
        acceleration ``disturbance`` ``[ax, ay, az]``: the thrust ``-m az``, shared by the
        four rotors (``-m az / (4 K)`` each; their tilt is held by no input), or the setpoint
        design's thrust and the setpoints of the tilt of :meth:`objective` (``phi / k``); 0
        without a disturbance model."""
        if not (self.disturbance and disturbance is not None):
            return np.zeros(self.nu)
        p, d = self.params, [float(v) for v in disturbance]
        ax, ay, az = d[:3]
        if not self.setpoints:
            return np.full(NU, -p.m * az / (NU * p.K))
        k = self.attitude_loop.gain  # the setpoints that hold the tilt against the offsets
        return np.array([ay / p.g / k[0] - d[3], -ax / p.g / k[1] - d[4], -p.m * az])

    def objective(self, x_obj: np.ndarray, disturbance: np.ndarray | None = None) -> np.ndarray:
        """The equilibrium (23b) at hover state ``x_obj`` (12) under a constant acceleration
        ``disturbance`` ``[ax, ay, az]``: the tilt that cancels the horizontal part, ``g theta
        = -ax`` and ``g phi = ay``, and the rotors at :meth:`objective_input`, which cancel
        ``az`` (the steady-state target of offset-free MPC, Maeder, Borrelli and Morari
        2009)."""
        x = np.array(x_obj, dtype=float)
        if self.disturbance and disturbance is not None:
            ax, ay = disturbance[0], disturbance[1]
            x[3], x[4] = ay / self.params.g, -ax / self.params.g
        lag = self.objective_input(disturbance)[list(self.lag_inputs)]
        return self.prediction_state(x, lag, disturbance)

    def to_dict(self) -> dict[str, object]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "params"}
        if not self.setpoints:  # the rotor-level designs' digests as before the setpoint one
            del d["attitude_loop"], d["thrust_bound"]
        else:
            d["attitude_loop"] = dataclasses.asdict(self.attitude_loop)
        d = {k: (list(map(float, v)) if isinstance(v, tuple) else v) for k, v in d.items()}
        d["params"] = self.params.to_dict()
        return d

    def digest(self) -> str:
        """SHA-256 of the design and model, checked against a generated solver's manifest."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()


def _setpoint_fields(airframe: Airframe, given: object) -> dict[str, object]:
    """:meth:`MpcDesign.setpoint`'s fields for ``airframe`` (``given``: params whose Ts and
    altitude to take)."""
    if airframe.attitude_loop is None:
        raise AirframeError(
            airframe.origin or f"airframe {airframe.name!r}", "attitude_loop",
            "missing: the setpoint design predicts with the identified attitude loop "
            "(docs/identify_attitude_loop.py writes it)",
        )  # fmt: skip
    Ts, horizon = setpoint_rate(airframe.attitude_loop)
    p = airframe.params(Ts, QuadrotorParams.z_bar)
    lo, hi = (4 * p.K * u for u in airframe.rotor_limits)
    hover = p.m * p.g
    if isinstance(given, QuadrotorParams):
        p = airframe.params(given.Ts, given.z_bar)
    vxy = airframe.speed_bounds[0]  # the governor within the airframe's speed bound
    speeds = {
        "objective_speed": min(FLIGHT_OBJECTIVE_SPEED, SETPOINT_SPEED_SHARE * vxy),
        "exit_speed": min(FLIGHT_EXIT_SPEED, SETPOINT_SPEED_SHARE * vxy),
    }
    base = {
        **SETPOINT_WEIGHTS, **speeds, "disturbance": True, "horizon": horizon,
        "attitude_loop": airframe.attitude_loop, "airframe": airframe.name, "params": p,
        "thrust_bound": SETPOINT_THRUST_SHARE * min(hi - hover, hover - lo),
        "state_bounds": airframe.state_bounds(FLIGHT_WEIGHTS["state_bounds"][2]),
    }  # fmt: skip
    return base
