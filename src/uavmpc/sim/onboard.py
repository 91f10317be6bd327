"""The simulator's side of the onboard C agent (``uavmpc.agent.onboard``): whether it can
run a scenario (:func:`onboard_scope`, :func:`onboard_swarm`) and what a run records of its
outputs (:class:`Account`)."""

from __future__ import annotations

import numpy as np

from uavmpc.agent.controller import SLACK_TOL, ControllerSettings, Fallback, Mode
from uavmpc.agent.onboard import (
    LP_FALLBACK,
    MSG_JOINING,
    MSG_LEAVING,
    MSG_MEMBER,
    TOO_MANY_FACES,
    Deliver,
    OnboardSwarm,
)
from uavmpc.geometry import Workspace
from uavmpc.native import SolverLibrary, agent_limits, bind
from uavmpc.scenarios import Scenario
from uavmpc.sim.disturbances import Disturbances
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
    faulty = len({f.agent for f in scenario.faults})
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


def network_delivery(
    realism: Disturbances,
    rec: Recorder,
    xm: np.ndarray,
    present: list[int],
    W: Workspace,
    now: float,
    settings: ControllerSettings,
    message: np.dtype,
) -> Deliver:
    """The realism network (``Disturbances.network``: delay and loss) for the C agents'
    sample: every broadcast enters the network, and each agent's inbox holds the last message
    it received from each agent it takes for a member, plus every fault alarm (reliable: the
    faulty agent's last received position, else its current one), as the Python agents'
    ``Neighbourhoods.received``. With ``joining = "cells"`` a joining agent's inbox is every
    broadcast of the sample, as the Python agents' ``Neighbourhoods.joining`` reads the
    measured positions. ``rec.seen`` keeps where each member took the others to be (the
    flight design moves them on at their velocity for their age; with the working regions
    the outgoing agents, in no tessellation, take part in no view)."""
    predict = settings.design == "flight"
    regions = settings.avoidance == "regions"
    joining = settings.joining == "cells"

    def deliver(msgs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        net, n, P = realism.network, len(xm), np.asarray(present)
        sent, member = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        sent[present] = True
        member[msgs["id"][(msgs["flags"] & MSG_MEMBER) != 0]] = True
        realism.exchange(rec.k, xm, member, sent, now)
        box, rows = _inboxes(net, P, xm, now, msgs[(msgs["flags"] & MSG_LEAVING) != 0], message)
        box["site"] = W.closest_point(box["position"])  # as each sender sent it
        if joining:
            box, rows = _joining_inboxes(box, rows, msgs)
        if rec.seen is not None:
            _see(rec, P, msgs, box, rows, xm, W, now, predict, regions)
        count = np.bincount(rows, minlength=len(P)).astype(np.intc)
        start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.intp)
        return np.concatenate([box, np.zeros(1, message)]), start, count

    return deliver


def _inboxes(net, P: np.ndarray, xm, now: float, alarms: np.ndarray, message: np.dtype):
    """Every receiver's inbox, in one array by receiver (``rows``) then sender: the last
    message from each agent it takes for a member, and the alarms' senders (their last
    received message, else where they are now)."""
    heard = net.known[P] & net.member[P]
    heard[np.arange(len(P)), P] = False
    listed = heard.copy()
    for alarm in alarms:
        listed[:, int(alarm["id"])] = P != int(alarm["id"])
    rows, cols = np.nonzero(listed)
    box = np.zeros(len(rows), message)
    known = net.known[P[rows], cols]
    box["id"], box["flags"] = cols, np.where(heard[rows, cols], MSG_MEMBER, 0)
    box["stamp"] = np.where(known, net.stamp[P[rows], cols], now)
    box["position"] = np.where(known[:, None], net.position[P[rows], cols], xm[cols, :2])
    box["velocity"] = np.where(known[:, None], net.velocity[P[rows], cols], xm[cols, 6:8])
    for alarm in alarms:
        a = cols == int(alarm["id"])
        box["flags"][a] |= MSG_LEAVING
        box["exit_target"][a], box["fault_time"][a] = alarm["exit_target"], alarm["fault_time"]
    return box, rows


def _joining_inboxes(box: np.ndarray, rows: np.ndarray, msgs: np.ndarray):
    """The inboxes with every joining agent's (``MSG_JOINING``) replaced by all of this
    sample's broadcasts (its own among them: the C agent skips it)."""
    joining = np.flatnonzero(msgs["flags"] & MSG_JOINING)
    if not joining.size:
        return box, rows
    keep = ~np.isin(rows, joining)
    rows = np.concatenate([rows[keep], np.repeat(joining, len(msgs))])
    order = np.argsort(rows, kind="stable")
    return np.concatenate([box[keep], np.tile(msgs, len(joining))])[order], rows[order]


def _see(rec: Recorder, P, msgs, box, rows, xm, W: Workspace, now, predict, regions) -> None:
    """Where each member took the others (and itself) to be, as the Python agents record;
    with the working regions an outgoing agent neither sees nor is seen."""
    viewer = (msgs["flags"] & MSG_MEMBER) != 0
    seen = (box["flags"] & MSG_MEMBER) != 0
    if regions and np.any(msgs["flags"] & MSG_LEAVING):
        viewer &= (msgs["flags"] & MSG_LEAVING) == 0
        seen &= (box["flags"] & MSG_LEAVING) == 0
    pick = viewer[rows] & seen
    m = box[pick]
    p = m["position"] + m["velocity"] * (now - m["stamp"])[:, None] if predict else m["position"]
    if len(m):
        rec.seen[rec.k, P[rows[pick]], m["id"]] = W.closest_point(p)
    own = P[viewer]
    if len(own):
        rec.seen[rec.k, own, own] = W.closest_point(xm[own, :2])
