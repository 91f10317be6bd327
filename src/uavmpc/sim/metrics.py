"""What a run measured, and whether it met its scenario's success criteria.

Both read a :class:`~uavmpc.trajectory.Trajectory` and nothing else:

* the measurements: the distance of each agent to its Chebyshev center, the convergence
  time, the excess over the bounds, the distance outside W, and :func:`summarize`, their
  collection (``summary.json``, written by :meth:`~uavmpc.trajectory.Trajectory.save`, and
  the table of ``uavmpc-sim``);
* the success criteria: :func:`check_success` and its tolerances (the exit code of
  ``uavmpc-sim``).

Arrays are indexed from 0, as the trajectory's; the summary and the failure messages number
agents from 1, as the paper.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from uavmpc.agent.settings import MODE_NAMES, SLACK_NAMES, Fallback, Mode
from uavmpc.model import QuadrotorParams

if TYPE_CHECKING:
    from uavmpc.realism import Realism
    from uavmpc.scenarios import Scenario
    from uavmpc.trajectory import Trajectory

# --- the numbers of the summary ----------------------------------------------------------
#: An agent of the formation is converged within this distance of its Chebyshev center [m].
CONVERGENCE_TOL = 0.05
BOUND_NAMES = ("phi", "theta", "psi", "vx", "vy", "vz")


def _trailing_mean(a: np.ndarray, samples: int) -> np.ndarray:
    """Mean of ``a`` (T, ...) over the ``samples`` samples up to each one (NaN before, and
    wherever one of them is NaN)."""
    if samples <= 1:
        return a
    out = np.full(a.shape, np.nan)
    out[samples - 1 :] = np.lib.stride_tricks.sliding_window_view(a, samples, axis=0).mean(-1)
    return out


def rest_window(traj: Trajectory) -> float:
    """``REST_WINDOW`` when the run's realism options or its plant excite the agents at
    random (sensor noise, wind gusts, RotorPy's Dryden gusts), else 0 (the criteria read
    the last sample)."""
    return scenario_rest_window(traj.scenario)


def scenario_rest_window(scenario: Scenario) -> float:
    """:func:`rest_window` of a run of ``scenario``."""
    realism, gusts = scenario.realism, any(scenario.plant.wind_sigma)
    return REST_WINDOW if (realism.sensor_noise or realism.wind_gust > 0 or gusts) else 0.0


def window_samples(window: float, Ts: float) -> int:
    """Samples of a ``window`` [s] at the sampling time ``Ts`` (at least 1)."""
    return max(int(round(window / Ts)), 1)


def _samples(traj: Trajectory, window: float) -> int:
    return window_samples(window, traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 1


def distance_to_centers(traj: Trajectory, window: float = 0.0) -> np.ndarray:
    """(T, N) distance of each agent in ``DEPLOY`` to its Chebyshev center, else NaN; with
    ``window`` [s], of the mean of (position - center) over the ``window`` up to each sample
    (NaN until the agent has been in ``DEPLOY`` that long)."""
    e = np.where((traj.mode == Mode.DEPLOY)[..., None], traj.x[..., :2] - traj.cell_center, np.nan)
    return np.linalg.norm(_trailing_mean(e, _samples(traj, window)), axis=-1)


def final_speed(traj: Trajectory, window: float = 0.0) -> np.ndarray:
    """(N,) speed of each agent at the last sample; with ``window`` [s], of its mean velocity
    over the last ``window`` (its drift)."""
    v = traj.x[-_samples(traj, window) :, :, 6:9]
    return np.linalg.norm(v.mean(axis=0), axis=-1)


def convergence_time(
    traj: Trajectory, tol: float = CONVERGENCE_TOL, window: float | None = None
) -> float:
    """First sample from which the final formation (the agents in ``DEPLOY`` at the end) is
    the formation and every member is within ``tol`` of its Chebyshev center; NaN if never.
    ``window`` (default :func:`rest_window`) as for :func:`distance_to_centers`."""
    window = rest_window(traj) if window is None else window
    deploy = traj.mode == Mode.DEPLOY
    same = np.all(deploy == deploy[-1], axis=1) & np.all(traj.mode[-1:] != Mode.AVOID, axis=1)
    near = np.all(~deploy | (distance_to_centers(traj, window) <= tol), axis=1)
    ok = same & near & deploy.any(axis=1)
    if not ok[-1]:
        return float("nan")
    bad = np.flatnonzero(~ok)
    return float(traj.t[bad[-1] + 1] if bad.size else traj.t[0])


def altitude_error(traj: Trajectory, window: float = 0.0) -> np.ndarray:
    """(N,) distance of each agent from the altitude in effect at the end (the scenario's
    ``altitude``, else ``z_bar``) at the last sample; with ``window`` [s], of its mean
    height over the last ``window``."""
    target = traj.scenario.altitude_at(float(traj.t[-1]))
    z = traj.x[-_samples(traj, window) :, :, 2].mean(axis=0)
    return np.abs(z - (traj.params.z_bar if target is None else target))


def lowest_height(traj: Trajectory) -> tuple[float, float, int]:
    """``(z, t, agent)``: the lowest height of a present agent at a sample [m, s, 0-based]."""
    z = np.where(traj.active, traj.x[..., 2], np.inf)
    k, i = np.unravel_index(int(np.argmin(z)), z.shape)
    return float(z[k, i]), float(traj.t[k]), int(i)


def _lowest(traj: Trajectory) -> tuple[float, float, int]:
    z, t, i = lowest_height(traj)
    return z, t, i + 1


def bound_excess(traj: Trajectory) -> dict[str, float]:
    """Largest amount by which the nonlinear trajectories exceed each bound (<= 0: held),
    over the RK4 sub-steps, so between the samples too."""
    excess = {
        n: _nanmax(traj.peak[:, k]) - b
        for n, k, b in zip(BOUND_NAMES, (3, 4, 5, 6, 7, 8), traj.state_bounds, strict=True)
    }
    excess["u_tilde"] = float(np.nanmax(np.abs(traj.u_tilde) - (1 + INPUT_RTOL) * traj.u_limit))
    return excess


def outside_w(traj: Trajectory) -> float:
    """Largest distance outside W(t) of an agent constrained to W (``DEPLOY``, ``AVOID``) [m]."""
    sc, xy = traj.scenario, traj.x[..., :2]

    def beyond(W, p):
        return np.max(p @ W.H.T - W.theta, axis=-1)

    if sc.workspace_schedule is None:
        gap = beyond(sc.workspace, xy)
    else:
        gap = np.stack([beyond(sc.workspace_at(float(t)), xy[k]) for k, t in enumerate(traj.t)])
    constrained = (traj.mode == Mode.DEPLOY) | (traj.mode == Mode.AVOID)
    return float(np.max(np.where(constrained, gap, -np.inf), initial=0.0))


def _nanmax(values: np.ndarray) -> float:
    """Largest non-NaN value; NaN if there is none."""
    finite = values[~np.isnan(values)]
    return float(finite.max()) if finite.size else float("nan")


def _percentiles(seconds: np.ndarray) -> dict[str, float]:
    """Count, median, 99th percentile and largest of solve times, in microseconds."""
    if seconds.size == 0:
        return {"count": 0, "median_us": float("nan"), "p99_us": float("nan")}
    us = 1e6 * seconds
    return {
        "count": int(us.size),
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
    }


def _agent_summary(traj: Trajectory, i: int, dist: np.ndarray) -> dict:
    """The per-agent part of :func:`summarize` for agent ``i`` (0-based); ``dist`` is
    :func:`distance_to_centers`."""
    events = [e for e in traj.events if e.agent == i]

    def first(kind: str) -> float | None:
        return next((e.time for e in events if e.kind == kind), None)

    present = np.flatnonzero(traj.active[:, i])
    final = int(traj.mode[-1, i])
    return {
        "agent": i + 1,
        "join_time": float(traj.t[present[0]]) if present.size else None,
        "final_mode": MODE_NAMES[final] if final >= 0 else None,
        "final_distance_to_center": float(dist[-1, i]),
        "mode_changes": [[e.time, e.detail] for e in events if e.kind == "mode"],
        "entered_w": first("enter_w"),
        "exited_w": first("exit_w"),
        "qp_failures": int(traj.qp_failures[i]),
        "slack_activations": dict(zip(SLACK_NAMES, traj.slack_counts[i].tolist(), strict=True)),
    }


def summarize(traj: Trajectory, failures: list[str] | None = None) -> dict:
    """The numbers of the run: per agent, swarm-wide, timings, events and the scenario;
    with ``failures`` (:func:`check_success`) also whether it met its success criteria."""
    dist = distance_to_centers(traj)
    d_min, t_min, pair = traj.closest
    x = traj.x
    final = traj.mode[-1] == Mode.DEPLOY
    abs_state = {
        n: float(np.nanmax(np.abs(x[..., k])))
        for n, k in zip(BOUND_NAMES, (3, 4, 5, 6, 7, 8), strict=True)
    }
    summary = {
        "agents": [_agent_summary(traj, i, dist) for i in range(x.shape[1])],
        "swarm": {
            "n_final_formation": int(final.sum()),
            "convergence_time": convergence_time(traj),
            "final_max_distance_to_center": _nanmax(dist[-1]),
            "final_max_speed": _nanmax(np.linalg.norm(x[-1, final, 6:9], axis=-1)),
            "min_pairwise_distance": {
                "distance": d_min,
                "time": t_min,
                "agents": [pair[0] + 1, pair[1] + 1],
            },
            "max_abs_u_tilde": float(np.nanmax(np.abs(traj.u_tilde))),
            "max_abs": abs_state,
            "max_abs_between_samples": {
                n: _nanmax(traj.peak[:, k])
                for n, k in zip(BOUND_NAMES, (3, 4, 5, 6, 7, 8), strict=True)
            },
            "max_speed": float(np.nanmax(np.linalg.norm(x[..., 6:9], axis=-1))),
            "bound_excess": bound_excess(traj),
            "max_outside_w": outside_w(traj),
            "final_max_altitude_error": _nanmax(altitude_error(traj, rest_window(traj))),
            "lowest_height": dict(zip(("z", "time", "agent"), _lowest(traj), strict=True)),
            "qp_failures": int(traj.qp_failures.sum()),
            "fallbacks": dict(
                zip(
                    (f.name.lower() for f in Fallback),
                    traj.fallbacks.sum(axis=0).tolist(),
                    strict=True,
                )
            ),
            "slack_activations": dict(
                zip(SLACK_NAMES, traj.slack_counts.sum(axis=0).tolist(), strict=True)
            ),
            "lp_failures": traj.lp_failures,
        },
        "timings": {
            "qp": _percentiles(traj.qp_times),
            "lp": _percentiles(traj.lp_times),
            "wall_time_s": traj.wall_time,
            "simulated_s": float(traj.t[-1]),
            "real_time_factor": float(traj.t[-1] / traj.wall_time) if traj.wall_time > 0 else None,
            "phases_s": traj.phase_times,
        },
        "events": [e.to_dict() for e in traj.events],
        "scenario": traj.scenario.to_dict(),
        "numbering": "agents and rotors are numbered from 1, as in the paper; the arrays of "
        "trajectory.npz are indexed from 0",
    }
    if failures is not None:
        summary["success"] = {"passed": not failures, "failures": failures}
    return summary


# --- success criteria -----------------------------------------------------------------------
#: Tolerance on |phi|, |theta| <= pi/12 for the nonlinear plant, over the whole trajectory
#: (RK4 sub-steps) [rad]. The QP bounds the tilt of the linear prediction at the samples (16)
#: and in the middle of every interval (``MpcDesign.intersample``); between those points a
#: constant torque can still take it about 0.02 rad further, and the nonlinear plant adds
#: the Euler-rate coupling (eqs. 4-6) when an agent rolls and pitches at once. Measured
#: excess with seed 5: 0.015 (deploy), 0.017 (outgoing), 0.015 (incoming); 0.03 rad is 11 %
#: of the bound. (Without the intersample rows the tilt reached 0.38 rad between samples.)
ANGLE_TOL = 0.03
#: Tolerance on |vx|, |vy| <= 5 [m/s], over the whole trajectory; measured excess at most
#: 0.019 (seed 5, outgoing).
SPEED_TOL = 0.03
#: Tolerance on |psi| <= its bound (0.01 rad in the paper's design, 0.1 in the flight
#: design) [rad]. The paper's bound cannot hold on the nonlinear plant with the paper's
#: model: eq. (15) linearises at hover, where yaw is decoupled, but in the plant the
#: Euler-rate kinematics (eq. 6: psi' = (q sin phi + r cos phi) / cos theta) turn pitch
#: rates into yaw as soon as an agent rolls; the MPC sees the drift only at the next
#: sample. The tolerance is that drift's bound over one sample: a full pitch swing
#: (2 pi/12) at the largest roll, 0.52 sin(pi/12 + ANGLE_TOL) = 0.15 rad. Measured excess
#: of the paper's design over its 0.01 rad (seed 5): 0.052 (deploy, incoming), 0.072
#: (outgoing), 0.078 (noisy), 0.102 (deploy with 0.4 s delay); the flight design stays
#: inside its 0.1 rad in deploy, incoming, hexagon, noisy and qball.
PSI_TOL = 0.15
#: Tolerance on |vz| <= 0.1 [m/s], by the same argument: the linearisation omits the loss
#: of vertical thrust with the tilt, 1 - cos^2(pi/12 + ANGLE_TOL) = 8 % of g, which over
#: one sample sags 0.16 m/s before the MPC answers. Measured excess of the paper's design:
#: 0.036 (deploy, outgoing, incoming), 0.066 (noisy); of the flight design with the
#: Qball-X4 realism (seeds 0-19): 0.104 (qball), 0.197 (outgoing, the faulty agent).
VZ_TOL = 0.16
#: The inputs are hard bounds of the QP (and the fallbacks reuse its inputs): rounding only,
#: absolute after a relative ``INPUT_RTOL`` (4 float ulps: a single-precision agent's bound
#: of 0.52 rad was exceeded by 7e-8).
INPUT_TOL, INPUT_RTOL = 1e-9, 4 * 2.0**-23
#: Largest final speed of a formation agent at a fixed point [m/s]. In the tail an agent
#: closes a distance d to its center at about d per second, so this matches
#: CONVERGENCE_TOL.
FIXED_POINT_SPEED = 0.05
#: Averaging window of the rest criteria under random excitation [s] (``rest_window``).
#: With sensor noise or wind gusts (``uavmpc.realism``) an agent is never at rest: it
#: jitters about its fixed point. The criteria "within CONVERGENCE_TOL of its center" and
#: "slower than FIXED_POINT_SPEED" then read the mean of (position - center) and of the
#: velocity over the last REST_WINDOW seconds, with the same tolerances: 25 samples, 2.5
#: correlation times of the default gusts (``realism.WIND_TAU`` = 2 s). A constant offset
#: (a mean wind, which this MPC without integral action does not reject) is not averaged
#: away and still counts in full. The paper's scenarios (no realism) read the last sample.
REST_WINDOW = 5.0
#: An agent at rest holds the flight altitude (the scenario's, else ``z_bar``) within this
#: [m] (a mean over REST_WINDOW under random excitation), as CONVERGENCE_TOL in the plane.
ALTITUDE_TOL = 0.05
#: No present agent is ever lower than this [m]: at the default 1 m altitude, 0.7 m of sag
#: is a crash into the floor of a lab (a rotor's downwash and the landing gear need the rest).
GROUND_CLEARANCE = 0.3
#: Speed-bound tolerance per unit of velocity noise: the QP bounds the *measured* velocity,
#: so the true one exceeds 5 m/s by the measurement error, up to ~4 standard deviations over
#: the ~10^4 samples of a run. |vx|, |vy| <= 5 + SPEED_TOL + NOISE_SIGMAS * velocity_noise.
NOISE_SIGMAS = 4.0


def bound_tolerances(realism: Realism, surprise: float = 0.0) -> dict[str, float]:
    """How far each bound of :func:`bound_excess` may be exceeded in ``check_success``, for
    a run with these realism options: the tolerances above, the speeds' grown by
    ``NOISE_SIGMAS`` times the velocity noise, and vz's by ``surprise``
    (:func:`vertical_surprise`)."""
    noise = NOISE_SIGMAS * realism.velocity_noise
    speed_tol = SPEED_TOL + noise
    return {
        "u_tilde": INPUT_TOL,
        "phi": ANGLE_TOL,
        "theta": ANGLE_TOL,
        "psi": PSI_TOL,
        "vx": speed_tol,
        "vy": speed_tol,
        "vz": VZ_TOL + noise + surprise,
    }


def run_tolerances(traj: Trajectory) -> dict[str, float]:
    """:func:`bound_tolerances` of a run: its realism, and its plant's weight or thrust."""
    Ts = float(traj.t[1] - traj.t[0]) if len(traj.t) > 1 else 0.0
    return bound_tolerances(traj.scenario.realism, vertical_surprise(traj.scenario, Ts))


def vertical_surprise(scenario: Scenario, Ts: float) -> float:
    """The vertical speed [m/s] the simulated vehicle gains over one sample at the hover
    input of the generated airframe, ``|a| Ts`` with ``a = g (K' m / (K m') - 1)`` (primes:
    the truth of ``[plant]``): no controller can see a weight or a thrust unlike its
    model's before it has measured its effect, so vz's bound carries it. 0 without a
    mismatch; 0.33 m/s with a plant 20 % heavier."""
    belief, truth = scenario.airframe, scenario.plant_airframe
    ratio = (truth.thrust_coefficient * belief.mass) / (belief.thrust_coefficient * truth.mass)
    return abs(QuadrotorParams.g * (ratio - 1.0)) * Ts


def check_success(traj: Trajectory) -> list[str]:
    """The success criteria of the run's scenario; returns what failed (empty: success).

    * every agent that is not faulty ends in the formation (``DEPLOY``), within
      ``CONVERGENCE_TOL`` of its Chebyshev center and slower than ``FIXED_POINT_SPEED``
      (a fixed point of the deployment); an incoming agent must so have entered W, and an
      agent whose link was lost for a while must so have rejoined;
    * every agent with a rotor fault left W and reached its exit target area (``LEFT``); a
      silent agent, which dropped out, is in no criterion;
    * every agent at rest (in the formation or ``LEFT``) holds the flight altitude within
      ``ALTITUDE_TOL``, and no present agent is ever lower than ``GROUND_CLEARANCE``
      (whatever the realism);
    * no two agents ever come closer than the safety distance;
    * the nonlinear trajectories keep ``|u_tilde|`` within its bound (``input_bound / eta``
      for a faulty rotor), ``|phi|, |theta|`` within ``pi/12 + ANGLE_TOL``, ``|psi|`` within
      its bound + ``PSI_TOL``, ``|vx|, |vy|`` within ``5 + SPEED_TOL`` and ``|vz|`` within
      ``0.1 + VZ_TOL``: every bound of X (16-17).

    With the scenario's realism options (``uavmpc.realism``) the criteria are the same but
    for two documented adaptations to noise: under random excitation (sensor noise, wind
    gusts) the rest criteria read means over the last ``REST_WINDOW`` seconds, and the
    speed bound's tolerance grows by ``NOISE_SIGMAS`` times the velocity noise. A plant
    whose weight or thrust is not the model's (``[plant]``) adds one to vz's:
    :func:`vertical_surprise`. The safety distance, the input bounds, the tilt tolerance
    and the altitude criteria never change.
    """
    sc = traj.scenario
    failures = []
    faulty = {f.agent for f in sc.faults if f.kind == "rotor"}
    gone = {f.agent for f in sc.faults if f.kind == "silent"}
    mode = traj.mode[-1]
    window = rest_window(traj)
    dist = distance_to_centers(traj, window)[-1]
    speed = final_speed(traj, window)
    over = f" (mean over the last {window:g} s)" if window else ""
    for i in range(len(sc.agents)):
        n = i + 1
        if i in gone:
            continue
        if i in faulty:
            if mode[i] != Mode.LEFT:
                failures.append(f"faulty agent {n} did not leave W and reach its exit target")
            continue
        if mode[i] != Mode.DEPLOY:
            failures.append(f"agent {n} is not in the formation at the end")
            continue
        if not dist[i] <= CONVERGENCE_TOL:
            failures.append(
                f"agent {n} ends {dist[i]:.3f} m from its Chebyshev center "
                f"(> {CONVERGENCE_TOL} m){over}"
            )
        if not speed[i] <= FIXED_POINT_SPEED:
            failures.append(
                f"agent {n} still moves at {speed[i]:.3f} m/s (> {FIXED_POINT_SPEED}){over}"
            )
    failures += _altitude_failures(traj, gone, window, over)
    d, t, (a, b) = traj.closest
    if d <= sc.safety_distance:
        failures.append(
            f"agents {a + 1} and {b + 1} came {d:.3f} m apart at t = {t:g} s "
            f"(safety distance {sc.safety_distance} m)"
        )
    excess = bound_excess(traj)
    for name, tol in run_tolerances(traj).items():
        if excess[name] > tol:
            failures.append(f"|{name}| exceeds its bound by {excess[name]:.4g} (> {tol:g})")
    return failures


def _altitude_failures(traj: Trajectory, gone: set[int], window: float, over: str) -> list[str]:
    """The altitude criteria of :func:`check_success`."""
    failures = []
    off = altitude_error(traj, window)
    at_rest = (traj.mode[-1] == Mode.DEPLOY) | (traj.mode[-1] == Mode.LEFT)
    for i in np.flatnonzero(at_rest):
        if i not in gone and not off[i] <= ALTITUDE_TOL:
            failures.append(
                f"agent {i + 1} ends {off[i]:.3f} m off the flight altitude (> {ALTITUDE_TOL} m)"
                f"{over}"
            )
    z, t, i = lowest_height(traj)
    if not z >= GROUND_CLEARANCE:
        failures.append(
            f"agent {i + 1} was {z:.3f} m above the ground at t = {t:g} s "
            f"(< {GROUND_CLEARANCE} m: a crash)"
        )
    return failures
