"""The simulator's side of the onboard C agent (``uavmpc.agent.onboard``): whether it can
run a scenario (:func:`onboard_scope`, :func:`onboard_swarm`) and what a run records of its
outputs (:func:`account`)."""

from __future__ import annotations

import numpy as np

from uavmpc.agent.controller import SLACK_TOL, Fallback, Mode
from uavmpc.agent.onboard import LP_FALLBACK, TOO_MANY_FACES, OnboardSwarm
from uavmpc.native import SolverLibrary
from uavmpc.scenarios import Scenario
from uavmpc.sim.recording import Recorder
from uavmpc.solvers import LpStatus, QpStatus
from uavmpc.voronoi import check_faces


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
    n = len(scenario.agents)
    return OnboardSwarm(library, n, scenario.controller_settings) if onboard else None


def account(
    rec: Recorder,
    present: list[int],
    agents: list,
    outs: np.ndarray,
    swarm,
    eta: np.ndarray,
    params,
    x: np.ndarray,
    max_faces: int,
) -> None:
    """Sample ``rec.k`` of the C agents ``agents`` (of the ``present`` agents) from their
    outputs ``outs``: a cell beyond ``max_faces`` stops the run (``ValueError``); the mode
    changes, the LPs, the QPs and their fallbacks are logged and counted; the arrays filled
    (``eta``: the rotor effectiveness, ``x``: the true states, of all agents)."""
    flags, modes, idx = outs["flags"], outs["mode"], np.asarray(present)
    if np.any(flags & TOO_MANY_FACES):
        check_faces(np.where(flags & TOO_MANY_FACES, outs["nfaces"], 0), max_faces)
    for j in np.flatnonzero(modes != [a.mode for a in agents]):
        a, mode = agents[j], Mode(int(modes[j]))
        rec.log(present[j], "mode", f"{a.mode.name} -> {mode.name}")
        a.mode = mode
    _solves(rec, present, idx, outs, swarm, eta)
    k, arrays = rec.k, rec.rec
    arrays["u_bar"][k, idx] = params.hover_input(eta[idx])
    arrays["u"][k, idx] = outs["u"]
    arrays["target"][k, idx] = outs["target"]
    arrays["mode"][k, idx] = modes
    in_cell = modes <= Mode.AVOID  # DEPLOY or AVOID
    arrays["cell_center"][k, idx[in_cell]] = outs["center"][in_cell]
    arrays["x"][k, idx] = x[idx]


def _solves(
    rec: Recorder, present: list[int], idx: np.ndarray, outs: np.ndarray, swarm, eta: np.ndarray
) -> None:
    """Times, failures, slacks and the recorded instances of the C agents' sample."""
    cells = np.flatnonzero(outs["has_cell"])
    lp_times = outs["lp_time_s"][cells]
    rec.lp_times.extend(lp_times.tolist())
    rec.phase["lp"] += float(lp_times.sum())
    flags = outs["flags"]
    for j in np.flatnonzero(flags & LP_FALLBACK):
        rec.lp_failures += 1
        detail = f"{LpStatus(outs['lp_status'][j]).name}; using the mean of the cell's vertices"
        rec.log(present[j], "lp_failure", detail)
    if rec.recording is not None:
        rec.remember(
            lp_H=outs["cell_H"][cells],
            lp_theta=outs["cell_theta"][cells],
            lp_nfaces=outs["nfaces"][cells],
            qp_params=[swarm.qp_params(i) for i in present],
            qp_agent=present,
            qp_step=[rec.k] * len(present),
            qp_mode=outs["mode"],
            qp_effectiveness=eta[idx],
        )
    rec.qp_times.extend(outs["qp_info"]["time"].tolist())
    rec.slack_counts[idx] += outs["slacks"] > SLACK_TOL
    fallback = outs["fallback"]
    for j in np.flatnonzero(fallback >= 0):
        i, kind = present[j], Fallback(int(fallback[j]))
        rec.qp_failures[i] += 1
        rec.fallbacks[i, kind] += 1
        status = QpStatus(int(outs["qp_status"][j])).name
        rec.log(i, "qp_failure", f"QP {status}; applied {kind.name.lower()}")
