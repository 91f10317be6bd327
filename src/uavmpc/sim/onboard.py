"""The simulator's side of the onboard C agent (``uavmpc.agent.onboard``): whether it can
run a scenario (:func:`onboard_scope`), the perfect network between its two phases
(:func:`ideal_delivery`), and what a run records of its outputs (:func:`account`)."""

from __future__ import annotations

import numpy as np

from uavmpc.agent.cells import coincident
from uavmpc.agent.controller import SLACK_TOL, Fallback, Mode
from uavmpc.agent.onboard import LP_FALLBACK, MSG_LEAVING, MSG_MEMBER, TOO_MANY_FACES
from uavmpc.geometry import Workspace
from uavmpc.native import SolverLibrary
from uavmpc.scenarios import Scenario
from uavmpc.sim.recording import Recorder
from uavmpc.solvers import LpStatus, QpStatus
from uavmpc.voronoi import check_agents, check_faces, delaunay_neighbours


def onboard_scope(scenario: Scenario, library: SolverLibrary) -> str | None:
    """Why the onboard C agent cannot run ``scenario``, or None if it can."""
    s = scenario.controller_settings
    if "agent.c" not in library.manifest.get("onboard", []):
        return f"the {library.design.name!r} design's generated tree has no onboard agent"
    if s.avoidance != "barycenter" or s.joining != "direct":
        return f"avoidance {s.avoidance!r} and joining {s.joining!r} are the Python agent's"
    if scenario.realism.network:
        return "each agent's own view of a delayed, lossy network is the Python agent's"
    return None


def _candidates(raw: np.ndarray, W: Workspace) -> tuple[np.ndarray, np.ndarray] | None:
    """The members' Delaunay neighbours among their positions projected onto W, or None:
    every member hears every other (Qhull could not help, or two members beyond one corner
    of W project onto one point: each agent then clips without the sites at its own)."""
    x = np.ascontiguousarray(W.closest_point(raw))
    try:
        candidates = delaunay_neighbours(x, W)
        if candidates is None:
            check_agents(x, W)  # distinct sites, or the run stops (as tessellate)
    except ValueError:
        if coincident(raw, W):
            raise
        return None
    return candidates


def ideal_delivery(msgs: np.ndarray, W: Workspace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Who hears whom on a perfect network: each member of the tessellation receives its
    Delaunay neighbours among the members (all of them where Qhull cannot say), in Qhull's
    order, and every agent the broadcast of each faulty agent inside W (the alarm).

    Returns ``(pick, start, count)``: agent j received ``msgs[pick[start[j]:][:count[j]]]``.
    """
    n = len(msgs)
    members = np.flatnonzero(msgs["flags"] & MSG_MEMBER)
    leaving = np.flatnonzero(msgs["flags"] & MSG_LEAVING).astype(np.intc)
    lists = [leaving] * n
    if members.size:
        candidates = _candidates(msgs["position"][members], W)
        for a, j in enumerate(members):
            if candidates is None:
                heard = members[members != j]
            else:
                indptr, nbr = candidates
                heard = members[nbr[indptr[a] : indptr[a + 1]]]
            extra = leaving[~np.isin(leaving, heard) & (leaving != j)]
            lists[j] = np.concatenate([heard, extra]).astype(np.intc)
    count = np.array([len(v) for v in lists], dtype=np.intc)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.intp)
    pick = np.concatenate([*lists, np.zeros(1, np.intc)]).astype(np.intc)
    return pick, start, count


def account(
    rec: Recorder,
    present: list[int],
    agents: list,
    outs: np.ndarray,
    swarm,
    x: np.ndarray,
    max_faces: int,
) -> float:
    """Sample ``rec.k`` of the C agents ``agents`` (of the ``present`` agents) from their
    outputs ``outs``: a cell beyond ``max_faces`` stops the run (``ValueError``), the mode
    changes, the LPs, the QPs and their fallbacks are logged and counted, the arrays filled
    (``x``: the true states). Returns the seconds the agents spent in their LPs."""
    nfaces, too_many = outs["nfaces"], outs["flags"] & TOO_MANY_FACES
    if np.any(too_many):
        check_faces(np.where(too_many, nfaces, 0), max_faces)
    for j, (i, a) in enumerate(zip(present, agents, strict=True)):
        mode = Mode(int(outs["mode"][j]))
        if mode != a.mode:
            rec.log(i, "mode", f"{a.mode.name} -> {mode.name}")
        a.mode = mode
    cells = np.flatnonzero(outs["has_cell"])
    lp_times = outs["lp_time_s"][cells]
    rec.lp_times.extend(lp_times.tolist())
    rec.phase["lp"] += float(lp_times.sum())
    for j in np.flatnonzero(outs["flags"] & LP_FALLBACK):
        rec.lp_failures += 1
        detail = f"{LpStatus(outs['lp_status'][j]).name}; using the mean of the cell's vertices"
        rec.log(present[j], "lp_failure", detail)
    if rec.recording is not None:
        rec.remember(
            lp_H=outs["cell_H"][cells],
            lp_theta=outs["cell_theta"][cells],
            lp_nfaces=nfaces[cells],
            qp_params=[swarm.qp_params(i) for i in present],
            qp_agent=present,
            qp_step=[rec.k] * len(present),
            qp_mode=outs["mode"],
            qp_effectiveness=[a.effectiveness for a in agents],
        )
    rec.qp_times.extend(outs["qp_info"]["time"].tolist())
    rec.slack_counts[present] += outs["slacks"] > SLACK_TOL
    for j in np.flatnonzero(outs["fallback"] >= 0):
        i, fallback = present[j], Fallback(int(outs["fallback"][j]))
        rec.qp_failures[i] += 1
        rec.fallbacks[i, fallback] += 1
        status = QpStatus(int(outs["qp_status"][j])).name
        rec.log(i, "qp_failure", f"QP {status}; applied {fallback.name.lower()}")
    k, arrays = rec.k, rec.rec
    arrays["u_bar"][k, present] = np.array([a.hover_input for a in agents])
    arrays["u"][k, present] = outs["u"]
    arrays["target"][k, present] = outs["target"]
    arrays["mode"][k, present] = outs["mode"]
    in_cell = np.isin(outs["mode"], (Mode.DEPLOY, Mode.AVOID))
    arrays["cell_center"][k, np.asarray(present)[in_cell]] = outs["center"][in_cell]
    arrays["x"][k, present] = x[present]
    return float(lp_times.sum())
