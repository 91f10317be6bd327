"""The setpoint design's vehicles: each flies its agent's roll, pitch and thrust setpoints
(held over a sample, the yaw setpoint the heading held, 0) with its own attitude loop at
``H_INNER``, on either plant engine:

* builtin: the modelled loop of ``uavmpc.sim.attitude_loop`` (RotorPy's ``cmd_ctatt`` law)
  on the generated plant, the rotors lagging with the simulated airframe's motor time
  constant (or the realism's, ``Scenario.plant_motor_lag``) even where the realism is off:
  the attitude loop was identified with them;
* rotorpy: RotorPy's own ``cmd_ctatt`` loop (``Multirotor.get_cmd_motor_speeds``, with the
  airframe's ``attitude_gains`` as its ``kp_att``, ``kd_att``) on RotorPy's physics.

:class:`AttitudeLoopStep` keeps ``uavmpc.sim.plant.PlantStep``'s contract, so the simulator
moves these vehicles as it moves the rotor-level ones.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uavmpc.airframe import Airframe
from uavmpc.model import NU
from uavmpc.sim.attitude_loop import H_INNER, AttitudeController


class RotorPyAttitudeLoop:
    """RotorPy's own ``cmd_ctatt`` controller as rotor inputs ``u`` (``T_i = K u_i``).

    Parameters
    ----------
    airframe : Airframe
        The simulated vehicle (its ``attitude_gains`` are RotorPy's ``kp_att``, ``kd_att``).
    """

    def __init__(self, airframe: Airframe) -> None:
        from uavmpc.sim.rotorpy_plant import euler_to_quat, multirotor_class, quad_params

        kp, kd = airframe.attitude_gains
        qp = quad_params(airframe) | {"kp_att": kp, "kd_att": kd}
        self.vehicle = multirotor_class()(qp, None, "cmd_ctatt", aero=False, enable_ground=False)
        self._quat, self.K = euler_to_quat, airframe.thrust_coefficient

    def rotor_inputs(self, x: np.ndarray, attitude_sp: np.ndarray, thrust: np.ndarray) -> Any:
        """(n, 4) rotor inputs for states ``x`` (n, 12), setpoints (n, 3) and thrusts (n,)."""
        q, q_sp = self._quat(x[:, 3:6]), self._quat(attitude_sp)
        v, u = self.vehicle, np.empty((len(x), NU))
        for i in range(len(x)):
            w = v.get_cmd_motor_speeds(
                {"q": q[i], "w": x[i, 9:12]}, {"cmd_thrust": thrust[i], "cmd_q": q_sp[i]}
            )
            u[i] = v.k_eta * w * np.abs(w) / self.K  # its sign(f) sqrt(|f| / k_eta), undone
        return u


class AttitudeLoopStep:
    """Setpoints ``[roll, pitch, thrust]`` (n, 3) held over a sample, flown by the vehicles'
    attitude loop over ``n_inner`` periods of a rotor-level ``engine`` step (a
    ``PlantStep`` or ``RotorPyStep`` of one sub-step of ``Ts / n_inner``).

    Parameters
    ----------
    engine : PlantStep or RotorPyStep
    loop : AttitudeController or RotorPyAttitudeLoop
    x : (N, 12) array
        Every agent's state (the engine's).
    rows : slice or int array
        The agents' rows.
    n_inner : int
    rotor_states : (N, 4) array or None
        The builtin engine's applied rotor inputs (NaN: at hover on the first call), kept
        here between samples when the realism does not keep them (``disturbed`` False);
        None for RotorPy, which keeps its rotor speeds itself.
    hover : (4,) array
        The rotors' hover input.
    """

    def __init__(
        self,
        engine: Any,
        loop: Any,
        x: np.ndarray,
        rows: slice | np.ndarray,
        n_inner: int,
        rotor_states: np.ndarray | None,
        hover: np.ndarray,
        disturbed: bool = False,
    ) -> None:
        self.engine, self.loop, self._x, self.rows = engine, loop, x, rows
        self.n_inner, self.disturbed, self._hover = n_inner, disturbed, hover
        self._rotor_states = rotor_states
        self.closest = np.zeros(4)

    @property
    def rotor(self) -> np.ndarray:
        return self.engine.rotor

    @property
    def accel(self) -> np.ndarray:
        return self.engine.accel

    def advance(self, u: np.ndarray, closest: float) -> int:
        """Move the agents one sample (``PlantStep.advance``'s contract, sub-steps counted
        in attitude-loop periods); ``u`` (n, 3) absolute setpoints and thrusts."""
        sp = np.zeros((len(u), 3))
        sp[:, :2] = u[:, :2]
        own = self._rotor_states is not None and not self.disturbed
        if own:
            r = self._rotor_states[self.rows]
            r[np.isnan(r[:, 0])] = self._hover
            self.engine.rotor[:] = r
        best = np.array([closest, 0.0, -1.0, -1.0])
        for j in range(self.n_inner):
            cmd = self.loop.rotor_inputs(self._x[self.rows], sp, u[:, 2])
            bad = self.engine.advance(cmd, best[0])
            c = self.engine.closest
            if c[2] >= 0:
                best[:] = c[0], j + c[1], c[2], c[3]
            if bad >= 0:
                break
        self.closest[:] = best
        if own:
            self._rotor_states[self.rows] = self.engine.rotor
        return bad


def attitude_loop_step(
    run: Any, engine_step: Any, truth: Airframe, rotorpy: bool
) -> AttitudeLoopStep:
    """The :class:`AttitudeLoopStep` of a simulation ``run`` (``uavmpc.sim.simulator``)
    around ``engine_step``, made with one sub-step of :func:`inner_period`."""
    n_inner = inner_periods(run.params.Ts)
    if rotorpy:
        loop: Any = RotorPyAttitudeLoop(truth)
        return AttitudeLoopStep(engine_step, loop, run.x, run.rows, n_inner, None, np.zeros(NU))
    p = truth.params(run.params.Ts, run.params.z_bar)
    loop = AttitudeController(p, truth.attitude_gains, truth.rotor_limits)
    if run.rotor_states is None:
        run.rotor_states = np.full((len(run.x), NU), np.nan)
    return AttitudeLoopStep(
        engine_step, loop, run.x, run.rows, n_inner, run.rotor_states, p.hover_input(),
        disturbed=run.realism.rotor is not None,
    )  # fmt: skip


def inner_periods(Ts: float) -> int:
    """Attitude-loop periods per sample: ``Ts / H_INNER``, rounded (at least 1)."""
    return max(1, round(Ts / H_INNER))
