"""What a simulation records while it runs (:class:`Recorder`): the sampled arrays, the event
log, the solver statistics, the wall time of each phase of the loop and, on request, every
QP and LP it solved; at the end, the :class:`~uavmpc.trajectory.Trajectory`."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import cache

import numpy as np
from scipy.spatial import cKDTree

from uavmpc.agent.checks import CHECK_BITS
from uavmpc.agent.controller import AgentController, Command, slack_activations, uses_cell
from uavmpc.agent.measurement import HELD, NO_MEASUREMENT
from uavmpc.agent.neighbourhood import Probe
from uavmpc.agent.neighbours import ALONE, NEIGHBOUR_LOST
from uavmpc.agent.settings import SLACK_NAMES, Fallback, Mode
from uavmpc.model import NU, NX
from uavmpc.solvers import LpStatus
from uavmpc.trajectory import Event, RealismRecord, RecordedInstances, Trajectory
from uavmpc.voronoi import Tessellation

#: The states of an agent the log records when they begin (``uavmpc_agent_output.flags``)
FLAG_STATES = (
    (HELD, "held", "its measurement rejected: acts on the held or predicted state"),
    (NO_MEASUREMENT, "no_measurement", "no measurement for the hold time: hovers, no QP"),
    (ALONE, "alone", "heard nobody for the timeout: holds its position"),
)
#: Every flag the log reads
LOGGED_FLAGS = sum(CHECK_BITS.values()) | NEIGHBOUR_LOST | HELD | NO_MEASUREMENT | ALONE

#: The parts of the loop whose wall time ``Trajectory.phase_times`` reports.
PHASES = ("events_modes", "geometry", "lp", "qp", "integrate", "agents")


class Recorder(Probe):
    """The records of one run of ``n`` agents at the sample times ``t``; also the
    :class:`~uavmpc.agent.neighbourhood.Probe` of the agents' cells and LPs.

    Parameters
    ----------
    t : (T,) array
        Sample times.
    n : int
        Agents of the scenario.
    record : bool
        Keep every QP and LP instance (``Trajectory.recorded``).
    max_faces : int
        The generated ``max_faces`` (the shape of an empty LP record).
    seen : (T, n, n, 2) array, optional
        Where to write each agent's sites of its own tessellation (``RealismRecord.seen``).
    nu : int
        The design's inputs per sample (``MpcDesign.nu``).
    """

    def __init__(
        self,
        t: np.ndarray,
        n: int,
        record: bool,
        max_faces: int,
        seen: np.ndarray | None,
        nu: int = NU,
    ) -> None:
        self.t = t
        T, full = len(t), np.full
        self.rec = {
            "x": full((T, n, NX), np.nan),
            "u": full((T, n, nu), np.nan),
            "u_bar": full((T, n, nu), np.nan),
            "target": full((T, n, 2), np.nan),
            "cell_center": full((T, n, 2), np.nan),
            "mode": full((T, n), -1, dtype=np.int8),
        }
        self.k = 0  # the sample being computed, for the event log
        self.events: list[Event] = []
        self.qp_times: list[float] = []
        self.lp_times: list[float] = []
        self.qp_failures = np.zeros(n, dtype=int)
        self.fallbacks = np.zeros((n, len(Fallback)), dtype=int)
        self.slack_counts = np.zeros((n, len(SLACK_NAMES)), dtype=int)
        self.lp_failures = 0
        self.closest: tuple[float, float, tuple[int, int]] = (np.inf, np.nan, (-1, -1))
        self.peak = full((n, NX), np.nan)
        self.phase = dict.fromkeys(PHASES, 0.0)
        self.max_faces = max_faces
        self.seen = seen
        self.flags = np.zeros(n, dtype=np.int64)  # each agent's logged flags, last sample
        self.recording: dict[str, list] | None = (
            {f.name: [] for f in dataclasses.fields(RecordedInstances)} if record else None
        )

    def log(self, agent: int, kind: str, detail: str) -> None:
        """An entry of the event log at the current sample."""
        self.events.append(Event(float(self.t[self.k]), agent, kind, detail))

    def log_flags(self, agents: np.ndarray, flags: np.ndarray) -> None:
        """What the agents ``agents`` did with bad inputs and silent neighbours this sample
        (their ``uavmpc_agent_output.flags``): the inputs rejected, a neighbour dropped, and
        when it began, a held state, hovering without a measurement, being alone."""
        flags = np.asarray(flags, dtype=np.int64) & LOGGED_FLAGS
        before = self.flags[agents]
        for j in np.flatnonzero(flags | before):
            i, f = int(agents[j]), int(flags[j])
            rejected = [name for name, bit in CHECK_BITS.items() if f & bit]
            if rejected:
                self.log(i, "rejected", ", ".join(rejected))
            if f & NEIGHBOUR_LOST:
                self.log(i, "neighbour_lost", "dropped a neighbour silent longer than the timeout")
            for bit, kind, detail in FLAG_STATES:
                if f & bit and not before[j] & bit:
                    self.log(i, kind, detail)
        self.flags[agents] = flags

    # --- the probe of the agents' cells ----------------------------------------------------
    def geometry(self, seconds: float) -> None:
        self.phase["geometry"] += seconds

    def lp(self, members: Sequence[int], cells: Tessellation, status: np.ndarray) -> None:
        if self.recording is not None:
            self.remember(lp_H=cells.H, lp_theta=cells.theta, lp_nfaces=cells.nfaces)
        for n in np.flatnonzero(status != LpStatus.OPTIMAL):
            self.lp_failures += 1
            detail = f"{LpStatus(status[n]).name}; using the mean of the cell's vertices"
            self.log(members[n], "lp_failure", detail)

    def lp_time(self, members: Sequence[int], seconds: float) -> None:
        self.phase["lp"] += seconds
        self.lp_times.extend([seconds / len(members)] * len(members))

    def sites(self, members: Sequence[int], local: list) -> None:
        if self.seen is not None:
            for i, (agents, sites, _) in zip(members, local, strict=True):
                self.seen[self.k, i, agents] = sites

    # --- the control -----------------------------------------------------------------------
    def controls(
        self,
        present: list[int],
        controllers: list[AgentController],
        commands: list[Command],
        centers: dict[int, np.ndarray],
        x: np.ndarray,
    ) -> None:
        """Sample k of the present agents: their commands (and failures), hover inputs,
        objectives, modes, the Chebyshev centers of the agents with a cell, the states."""
        k, rec = self.k, self.rec
        for i, cmd in zip(present, commands, strict=True):
            self.account(i, cmd)
        u_bar = np.array([c.hover_input for c in controllers])
        rec["u_bar"][k, present] = u_bar
        rec["u"][k, present] = u_bar + np.array([cmd.u_tilde for cmd in commands])
        rec["target"][k, present] = np.array([cmd.target for cmd in commands])
        rec["mode"][k, present] = [c.mode for c in controllers]
        for i, center in centers.items():
            rec["cell_center"][k, i] = center
        rec["x"][k, present] = x[present]

    def account(self, i: int, cmd: Command) -> None:
        self.qp_times.append(cmd.solve_time)
        self.slack_counts[i] += slack_activations(cmd)
        if cmd.fallback is not None:
            self.qp_failures[i] += 1
            self.fallbacks[i, cmd.fallback] += 1
            detail = f"QP {cmd.status.name}; applied {cmd.fallback.name.lower()}"
            self.log(i, "qp_failure", detail)

    def qps(self, qp_params: np.ndarray, present: list[int], controllers) -> None:
        """The QPs of sample k, with ``record=True``."""
        if self.recording is not None:
            self.remember(
                qp_params=qp_params,
                qp_agent=present,
                qp_step=[self.k] * len(present),
                qp_mode=[c.mode for c in controllers],
                qp_effectiveness=[c.effectiveness for c in controllers],
            )

    def remember(self, **arrays) -> None:
        for name, a in arrays.items():
            self.recording[name].append(np.array(a))

    def recorded(self) -> RecordedInstances | None:
        if self.recording is None:
            return None
        m = self.max_faces
        empty = {"lp_H": (0, m, 2), "lp_theta": (0, m), "lp_nfaces": (0,)}
        return RecordedInstances(
            **{
                name: np.concatenate(parts) if parts else np.zeros(empty.get(name, (0,)))
                for name, parts in self.recording.items()
            }
        )

    def trajectory(
        self, scenario, design, wall_time: float, realism: RealismRecord | None
    ) -> Trajectory:
        """The run's :class:`~uavmpc.trajectory.Trajectory` (of ``scenario``, with the
        generated ``design``)."""
        return Trajectory(
            scenario=scenario,
            params=design.params,
            input_bound=design.input_bounds,
            hover=design.hover_input(),
            state_bounds=np.asarray(design.state_bounds, dtype=float),
            t=self.t,
            active=self.rec["mode"] >= 0,
            events=tuple(self.events),
            qp_times=np.asarray(self.qp_times),
            lp_times=np.asarray(self.lp_times),
            qp_failures=self.qp_failures,
            fallbacks=self.fallbacks,
            slack_counts=self.slack_counts,
            lp_failures=self.lp_failures,
            closest=self.closest,
            peak=self.peak,
            phase_times=dict(self.phase),
            wall_time=wall_time,
            recorded=self.recorded(),
            realism=realism,
            **self.rec,
        )

    # --- the plant -------------------------------------------------------------------------
    def watch(self, t: float, agents: list[int], positions: np.ndarray) -> None:
        """Keep the closest approach of two present agents seen so far."""
        d, a, b = closest_pair(positions)
        if d < self.closest[0]:
            self.closest = (d, float(t), (agents[a], agents[b]))

    def truncate(self, T: int) -> None:
        """Keep the first T samples (a run stopped early)."""
        self.t = self.t[:T]
        self.rec = {name: a[:T] for name, a in self.rec.items()}

    def at_rest(self, k: int, tol: float, speed: float, samples: int = 1) -> bool:
        """Every present agent at sample k is LEFT or in DEPLOY within ``tol`` of its
        Chebyshev center and slower than ``speed``; with ``samples`` > 1, in DEPLOY over the
        last ``samples`` samples, and the mean of (position - center) and of the velocity
        over them within ``tol`` and ``speed``: the rest criteria of ``check_success``
        under random excitation (``metrics.rest_window``)."""
        mode = self.rec["mode"][k]
        deploy = mode == Mode.DEPLOY
        if np.any((mode >= 0) & ~deploy & (mode != Mode.LEFT)):
            return False
        if k + 1 < samples:
            return False
        window = slice(k + 1 - samples, k + 1)
        if np.any(self.rec["mode"][window, deploy] != Mode.DEPLOY):
            return False
        x = self.rec["x"][window, deploy]
        gap = np.linalg.norm((x[..., :2] - self.rec["cell_center"][window, deploy]).mean(0), axis=1)
        v = np.linalg.norm(x[..., 6:9].mean(0), axis=1)
        return bool(np.all(gap <= tol) and np.all(v <= speed))


def closest_pair(positions: np.ndarray) -> tuple[float, int, int]:
    """Smallest distance between two of ``positions`` (n, 2) and the pair; inf if n < 2."""
    n = len(positions)
    if n < 2:
        return np.inf, -1, -1
    if n > 64:  # a k-d tree: O(n log n), where all pairs cost O(n^2)
        d, nearest = cKDTree(positions).query(positions, k=2)
        i = int(np.argmin(d[:, 1]))
        j = int(nearest[i, 1] if nearest[i, 1] != i else nearest[i, 0])
        return float(d[i, 1]), min(i, j), max(i, j)
    i, j = _pairs(n)
    d = np.linalg.norm(positions[i] - positions[j], axis=-1)
    m = int(np.argmin(d))
    return float(d[m]), int(i[m]), int(j[m])


@cache
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair ``i < j`` of n points, in order (made once per n: ``np.triu_indices``
    costs more than the distances); read-only."""
    pairs = np.triu_indices(n, 1)
    for a in pairs:
        a.flags.writeable = False
    return pairs


def cell_centers(views: dict, controllers: list) -> dict[int, np.ndarray]:
    """The Chebyshev centers of the agents whose mode uses their cell."""
    return {i: v.center for i, v in views.items() if uses_cell(controllers[i].mode)}
