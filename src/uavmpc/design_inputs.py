"""What an MPC design commands (the mixin :class:`DesignInputs` of
``uavmpc.design.MpcDesign``): the 4 rotors of the paper's and the flight design, or the
setpoint design's roll and pitch setpoints and thrust to the vehicle's own attitude loop;
their number, bounds, weights, hover values, effectiveness under a rotor fault, and the
prediction states that lag them or disturb them."""

from __future__ import annotations

import numpy as np

from uavmpc.airframe import AttitudeLoop
from uavmpc.model import NU, NX, SETPOINT_DISTURBANCES, SETPOINT_INPUTS, QuadrotorParams, mixer

#: The setpoint design's roll and pitch setpoints reach this many times the tilt bound: the
#: tilt itself is bounded in X (16); a setpoint must reach past it by the loop's steady error
#: under a torque (a Qball-X4's 40 % rotor loss: 0.27 rad, against the bound's 0.26).
SETPOINT_TILT_FACTOR = 2.0


class DesignInputs:
    """What a design commands (a mixin of :class:`MpcDesign`, from its ``attitude_loop``,
    ``rotor_lag``, ``disturbance``, bounds and ``params``): the 4 rotors of the paper's and
    the flight design, or the setpoint design's roll and pitch setpoints and thrust."""

    attitude_loop: AttitudeLoop | None
    rotor_lag: bool
    disturbance: bool
    state_bounds: tuple[float, ...]
    input_bound: float
    thrust_bound: float
    params: QuadrotorParams

    @property
    def setpoints(self) -> bool:
        """Whether the agent commands attitude setpoints (``attitude_loop``), not rotors."""
        return self.attitude_loop is not None

    @property
    def nu(self) -> int:
        """Inputs per sample: the 4 rotors, or the 3 setpoints."""
        return len(SETPOINT_INPUTS) if self.setpoints else NU

    @property
    def lag_inputs(self) -> tuple[int, ...]:
        """The inputs whose lag the prediction state holds: the rotors with ``rotor_lag``,
        the thrust of the setpoint design."""
        if self.setpoints:
            return (SETPOINT_INPUTS.index("thrust"),)
        return tuple(range(NU)) if self.rotor_lag else ()

    @property
    def lag_states(self) -> tuple[int, ...]:
        """Their states in the prediction state, after eq. (2)'s 12."""
        return tuple(range(NX, NX + len(self.lag_inputs)))

    @property
    def disturbance_states(self) -> tuple[int, ...]:
        """The disturbance's states, last: ``[ax, ay, az]``, and the setpoint design's
        setpoint offsets (``uavmpc.model.SETPOINT_DISTURBANCES``); () without
        ``disturbance``."""
        start, nd = NX + len(self.lag_inputs), len(SETPOINT_DISTURBANCES) if self.setpoints else 3
        return tuple(range(start, start + nd)) if self.disturbance else ()

    @property
    def input_bounds(self) -> np.ndarray:
        """``|u_tilde_j| <= input_bounds[j]`` (nu,): ``input_bound`` on every rotor, or
        ``SETPOINT_TILT_FACTOR`` times the tilt bound on the setpoints and ``thrust_bound``
        on the thrust."""
        if self.setpoints:
            tilt = SETPOINT_TILT_FACTOR * np.asarray(self.state_bounds[:2])
            return np.array([*tilt, self.thrust_bound])
        return np.full(NU, self.input_bound)

    @property
    def input_weights(self) -> np.ndarray:
        """The diagonal of ``R1 / r1`` and ``R2 / r2``: 1 for rotors; the setpoint design's
        inputs weighed in units of their bounds (the thrust's relative to the tilt's)."""
        if self.setpoints:
            b = self.input_bounds
            return (b[0] / b) ** 2
        return np.ones(NU)

    def input_range(self, disturbance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` (nu,) of the effective input deviations: ``-+input_bounds``; the
        setpoint design's roll and pitch setpoints, with the estimated setpoint offsets
        ``d`` (``disturbance[3:]``), also within ``-+tilt - d``: the angle the vehicle's loop
        makes of them, ``sp + d`` at rest, stays within the tilt bound, so the offsets are
        cancelled but the setpoints never ask for more tilt than X allows (up to twice it
        they did, and the Crazyflie's loop, lightly damped beyond its second-order model,
        overshot the bound by 0.08 rad when its neighbour failed)."""
        hi = np.array(self.input_bounds, dtype=float)
        lo = -hi
        if self.setpoints and self.disturbance and disturbance is not None:
            tilt, d = np.asarray(self.state_bounds[:2]), np.asarray(disturbance[3:5], float)
            lo[:2], hi[:2] = np.maximum(lo[:2], -tilt - d), np.minimum(hi[:2], tilt - d)
        return lo, hi

    def input_effectiveness(self, effectiveness: np.ndarray | None = None) -> np.ndarray:
        """How much of each input the faulty vehicle delivers (nu,), for rotor
        effectiveness ``eta`` (4,): ``eta`` itself, or for the setpoint design 1 on the
        setpoints (the attitude loop holds them) and the mean of ``eta`` on the thrust."""
        eta = np.ones(NU) if effectiveness is None else np.asarray(effectiveness, dtype=float)
        if self.setpoints:
            return np.array([1.0, 1.0, eta.mean()])
        return eta

    @property
    def fault_offsets(self) -> np.ndarray:
        """(2, 4) the setpoint design's roll and pitch setpoint offsets per loss of each
        rotor's effectiveness, ``offsets = fault_offsets @ (eta - 1)``: a rotor's thrust
        deficit at hover is a torque ``dtau`` (eq. 13), which the vehicle's loop holds with
        a steady angle error ``dtau / (I kp)``, ``dtau T^2 / I`` for the identified ``T``
        (the loop's ``kp = 1 / T^2``, its gain ``k`` about 1). Zero without setpoints or a
        disturbance model."""
        M = np.zeros((2, NU))
        if self.setpoints and self.disturbance:
            p, T = self.params, self.attitude_loop.time_constant
            torque = mixer(p)[1:3] * p.hover_input()  # per unit (eta_i - 1)
            M = torque * (np.array([T[0] ** 2 / p.Ix, T[1] ** 2 / p.Iy])[:, None])
        return M

    def hover_input(self, effectiveness: np.ndarray | None = None) -> np.ndarray:
        """The absolute inputs that hover (nu,): ``m g / (4 K eta)`` per rotor (Section
        II-C), or level setpoints and the thrust ``m g`` over the thrust effectiveness."""
        if not self.setpoints:
            return self.params.hover_input(effectiveness)
        p = self.params
        return np.array([0.0, 0.0, p.m * p.g / self.input_effectiveness(effectiveness)[2]])
