"""The simulator's side of the onboard C agent (``uavmpc.agent.onboard``): whether it can
run a scenario (:func:`onboard_scope`, :func:`onboard_swarm`), its sample in a run
(:class:`OnboardAgents`) and what a run records of its outputs (:class:`Account`)."""

from __future__ import annotations

import time

import numpy as np

from uavmpc.agent.onboard import (
    LP_FALLBACK,
    TOO_MANY_FACES,
    Deliver,
    OnboardAgent,
    OnboardSwarm,
    inboxes,
)
from uavmpc.agent.settings import SLACK_TOL, Fallback, Mode
from uavmpc.geometry import Workspace
from uavmpc.native import SolverLibrary, agent_limits, bind
from uavmpc.scenarios import Scenario
from uavmpc.sim.recording import Recorder
from uavmpc.solvers import LpStatus, QpStatus
from uavmpc.voronoi import check_faces


def onboard_scope(scenario: Scenario, library: SolverLibrary) -> str | None:
    """Why the onboard C agent cannot run ``scenario``, or None if it can."""
    s, onboard = scenario.controller_settings, library.manifest.get("onboard", [])
    if "agent.c" not in onboard:
        return f"the {library.design.name!r} design's generated tree has no onboard agent"
    if (s.avoidance != "barycenter" or s.joining != "direct") and "regions.c" not in onboard:
        return (
            f"the {library.design.name!r} design's generated tree has no working regions nor "
            "joining cells (generated before they were onboard); run `uavmpc-codegen`"
        )
    faulty = len({f.agent for f in scenario.faults if f.kind == "rotor"})
    if s.avoidance == "regions" and faulty > (limit := agent_limits(library)["max_outgoing"]):
        return (
            f"{faulty} agents may be outgoing at once, but the onboard agent keeps clear of "
            f"{limit} at most (UAVMPC_AGENT_MAX_OUTGOING): rebuild with "
            f"-DUAVMPC_AGENT_MAX_OUTGOING={faulty} (CC='cc -DUAVMPC_AGENT_MAX_OUTGOING={faulty}')"
        )
    return None


def onboard_swarm(
    scenario: Scenario, library: SolverLibrary, onboard: bool | None
) -> OnboardSwarm | None:
    """The C agents of a run of ``scenario`` (``simulate(onboard=...)``): with ``onboard``
    None wherever they have it in scope, with True or an error saying why not, with False
    none (the Python agents)."""
    if onboard is None:
        onboard = onboard_scope(scenario, library) is None
    elif onboard and (reason := onboard_scope(scenario, library)) is not None:
        raise ValueError(f"the onboard C agent cannot run this scenario: {reason}")
    if not onboard:
        return None
    settings, n = scenario.controller_settings, len(scenario.agents)
    return OnboardSwarm(library, n, settings, safety_distance=scenario.safety_distance)


class Account:
    """What a run records of the C agents' outputs (:meth:`__call__`), each sample's rows of
    the records written by one call of the generated ``uavmpc_agent_record_batch``; the rest
    (the log, the failures, the recorded instances) only when the outputs call for it.

    Parameters
    ----------
    rec : Recorder
    library : SolverLibrary
    x, u_bar : (N, 12), (N, 4) float arrays
        Every agent's true state and hover input, read at every sample.
    inside : (N,) bool array
        Whether each agent is in W, updated at every sample (from ``x``, as
        ``Workspace.contains_finite``) and logged where it changes.
    """

    def __init__(
        self, rec: Recorder, library: SolverLibrary, x: np.ndarray, u_bar: np.ndarray,
        inside: np.ndarray,
    ) -> None:  # fmt: skip
        self.rec, self.library, self._all, self.inside = rec, library, (x, u_bar), inside
        self.known = np.full(len(x), -1, dtype=np.intc)  # the modes the harness knows
        self._bound: tuple = ()  # what the record call is bound to: present, outputs, W

    def _bind(self, present: list[int], outs: np.ndarray, W: Workspace) -> None:
        n, r = len(present), self.rec
        self._bound, self.agent = (present, outs, W), np.asarray(present, dtype=np.intc)
        self.qp_time, self.lp_time, self.n_lp = np.zeros(n), np.zeros(n), np.zeros(1, np.intc)
        self.crossed = np.zeros(n, np.uint8)
        self._W = [np.ascontiguousarray(a, dtype=float) for a in (W.H, W.theta)]
        arrays = [r.rec[k] for k in ("x", "u_bar", "u", "target", "cell_center", "mode")]
        self._record = bind(
            self.library, "agent_record_batch", n, self.agent, len(self.known), *self._all,
            *arrays, self.qp_time, self.lp_time, self.n_lp, r.slack_counts, SLACK_TOL, self.known,
            *self._W, len(W.theta), self.inside, self.crossed, outs,
        )  # fmt: skip

    def __call__(
        self, present: list[int], agents: list, outs: np.ndarray, swarm, W: Workspace
    ) -> None:
        """Sample ``rec.k`` of the C agents ``agents`` (of the ``present`` agents) in W from
        their outputs ``outs`` (the swarm's buffer, read in place: ``sample(copy=False)``):
        the agents that entered or left W, their mode changes, the LPs, the QPs and their
        fallbacks are logged and counted; a cell beyond ``max_faces`` stops the run
        (``ValueError``)."""
        bound = self._bound
        if not bound or present is not bound[0] or outs is not bound[1] or W is not bound[2]:
            self._bind(present, outs, W)
        rec = self.rec
        bits = self._record(rec.k)
        flags = outs["flags"] if bits & RECORD_FLAGS else None
        if flags is not None and np.any(flags & TOO_MANY_FACES):
            check_faces(np.where(flags & TOO_MANY_FACES, outs["nfaces"], 0), swarm.max_faces)
        if bits & RECORD_BORDER:
            for j in np.flatnonzero(self.crossed):
                rec.log(present[j], "enter_w" if self.inside[present[j]] else "exit_w", "")
        if bits & RECORD_MODE:
            for j in np.flatnonzero(outs["mode"] != [a.mode for a in agents]):
                a, mode = agents[j], Mode(int(outs["mode"][j]))
                rec.log(present[j], "mode", f"{a.mode.name} -> {mode.name}")
                a.mode = mode
        if flags is not None or rec.flags.any():
            rec.log_flags(self.agent, outs["flags"])
        if flags is not None:
            _lp_failures(rec, present, outs)
        if bits & RECORD_FALLBACK:
            _fallbacks(rec, present, outs)
        lp = self.lp_time[: self.n_lp[0]].tolist()
        rec.lp_times.extend(lp)
        rec.phase["lp"] += sum(lp)
        rec.qp_times.extend(self.qp_time.tolist())
        if rec.recording is not None:
            _remember(rec, present, agents, outs, swarm)


#: ``UAVMPC_RECORD_*`` of ``uavmpc_agent_record_batch``
RECORD_FLAGS, RECORD_FALLBACK, RECORD_MODE, RECORD_BORDER = 1, 2, 4, 8


def _lp_failures(rec: Recorder, present: list[int], outs: np.ndarray) -> None:
    for j in np.flatnonzero(outs["flags"] & LP_FALLBACK):
        rec.lp_failures += 1
        detail = f"{LpStatus(outs['lp_status'][j]).name}; using the mean of the cell's vertices"
        rec.log(present[j], "lp_failure", detail)


def _fallbacks(rec: Recorder, present: list[int], outs: np.ndarray) -> None:
    fallback = outs["fallback"]
    for j in np.flatnonzero(fallback >= 0):
        i, kind = present[j], Fallback(int(fallback[j]))
        rec.qp_failures[i] += 1
        rec.fallbacks[i, kind] += 1
        status = QpStatus(int(outs["qp_status"][j])).name
        rec.log(i, "qp_failure", f"QP {status}; applied {kind.name.lower()}")


def _remember(rec: Recorder, present: list[int], agents: list, outs: np.ndarray, swarm) -> None:
    """The sample's LP and QP instances (``record=True``)."""
    cells = outs["has_cell"] != 0
    rec.remember(
        lp_H=outs["cell_H"][cells],
        lp_theta=outs["cell_theta"][cells],
        lp_nfaces=outs["nfaces"][cells],
        qp_params=[swarm.qp_params(i) for i in present],
        qp_agent=present,
        qp_step=[rec.k] * len(present),
        qp_mode=outs["mode"],
        qp_effectiveness=[a.effectiveness for a in agents],
    )


class OnboardAgents:
    """The onboard C agents of a run (``uavmpc.agent.onboard``): each sample two foreign calls
    for the whole swarm (every agent checks its inputs and broadcasts, then every agent
    steps on what arrived since its last step) and one that writes their outputs into the
    records (:class:`Account`).

    Parameters
    ----------
    run : uavmpc.sim.simulator._Run
    swarm : OnboardSwarm
    """

    def __init__(self, run, swarm: OnboardSwarm) -> None:
        self.run, self.swarm = run, swarm
        self.account = Account(run.rec, run.library, run.x, run.u_bar, run.inside)

    def join(self, i: int, mode: Mode) -> OnboardAgent:
        self.swarm.init(i, mode)
        return OnboardAgent(i, mode, self.run.params)

    def sample(self, k: int) -> None:
        """Sample k up to the commands: the C agents' calls and their records."""
        run, swarm = self.run, self.swarm
        t0, c0, now = time.perf_counter(), swarm.c_time, float(run.t[k])
        deliver = None if run.deliveries.perfect else self.deliver(k)
        msgs, outs = swarm.sample(now, run.xm[run.rows], run.agents, run.W, run.altitude,
                                  deliver, copy=False)  # fmt: skip
        self.account(run.present, run.agents, outs, swarm, run.W)
        if run.rec.seen is not None:
            run.rec.seen[k] = swarm.seen(run.agents, msgs, len(run.x))
        inside = swarm.c_time - c0
        run.rec.phase["agents"] += inside
        run.rec.phase["qp"] += time.perf_counter() - t0 - inside

    def deliver(self, k: int) -> Deliver:
        """What reaches each present C agent at sample k (the run's ``Deliveries``), as the
        ``Deliver`` of :meth:`OnboardSwarm.sample`: its inbox, in its row."""
        run = self.run
        present, n = np.asarray(run.present), len(run.x)

        def deliver(msgs: np.ndarray, sent: np.ndarray):
            full = np.zeros(n, msgs.dtype)
            full[present] = msgs
            out, on = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
            out[present], on[present] = sent, True
            receivers, arrivals = run.deliveries(k, full, out, on)
            row = np.full(n, -1)
            row[present] = np.arange(len(present))
            return inboxes(row[receivers], arrivals, len(present))

        return deliver


__all__ = ["Account", "OnboardAgents", "onboard_scope", "onboard_swarm"]
