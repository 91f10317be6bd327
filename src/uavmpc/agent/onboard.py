"""The onboard agent in generated C (``generated/agent.h``): the C agents of a swarm and the
harness's handle on each (the simulator drives them: ``uavmpc.sim.onboard``).

What one UAV runs at a sample (Section IV: its modes, its cell from the broadcasts it
received, the Chebyshev LP, its objective, the QP and the fallback) is C code that a flight
computer compiles as it is. Here it runs for the whole simulated swarm in two foreign calls
per sample, one per phase of a decentralised swarm: every agent broadcasts (after its own
mode switches), then every agent steps on what it received. The simulator keeps what only a
simulation has: the events, the network (who hears whom), the plant and the recording.

The structures below mirror ``agent.h`` as numpy record types (checked against the C
``sizeof`` at load), so that a whole swarm's inputs are written with array operations; the
foreign calls go through ``uavmpc.native``.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable
from functools import cache

import numpy as np

from uavmpc.agent.cells import coincident
from uavmpc.agent.controller import Mode
from uavmpc.geometry import Workspace
from uavmpc.model import NU, QuadrotorParams, rotor_effectiveness
from uavmpc.native import Address, agent_qp_params, agent_struct_sizes, bind, call
from uavmpc.voronoi import check_agents

#: ``UAVMPC_MSG_*``
MSG_MEMBER, MSG_LEAVING, MSG_JOINING, MSG_LEFT = 1, 2, 4, 8
#: ``UAVMPC_AGENT_*`` step flags
LP_FALLBACK, TOO_MANY_FACES, COINCIDENT, BAD_WORKSPACE = 1, 2, 4, 8
TOO_MANY_OUTGOING, NO_REGION, BLOCKED, NO_JOINING_TARGET = 16, 32, 64, 128
#: ``UAVMPC_AVOID_*``, ``UAVMPC_JOIN_*``: the C codes of ``ControllerSettings.avoidance`` and
#: ``.joining``
AVOIDANCE_CODES = {"barycenter": 0, "regions": 1}
JOINING_CODES = {"direct": 0, "cells": 1}


def _record(fields: list[tuple]) -> np.dtype:
    return np.dtype(fields, align=True)


@cache  # a swarm's set-up: making the record types costs more than ten agents' sample
def layouts(max_faces: int, n_slacks: int, real: type = np.float64) -> dict[str, np.dtype]:
    """The record types of ``agent.h`` for the generated sizes; ``real`` is
    ``uavmpc_real`` (float32 in a single-precision build). Times stay double."""
    f8, r, i4, ptr = np.float64, real, np.intc, np.uintp
    qp_info = _record([("status", i4), ("iterations", i4), ("n_active", i4), ("time", f8)])
    return {
        "message": _record(
            [
                ("id", i4),
                ("flags", i4),
                ("stamp", f8),
                ("position", r, 2),
                ("velocity", r, 2),
                ("site", r, 2),
                ("exit_target", r, 2),
                ("fault_time", f8),
            ]
        ),
        "config": _record(
            [
                ("id", i4),
                ("initial_mode", i4),
                ("lam", r),
                ("w", r),
                ("kappa", r),
                ("exit_radius", r),
                ("max_iter", i4),
                ("time_budget_s", f8),
                ("avoidance", i4),
                ("corridor", r),
                ("joining", i4),
                ("safety_distance", r),
                ("side_margin", r),
            ]
        ),
        "input": _record(
            [
                ("t", f8),
                ("x", ptr),
                ("W_v", ptr),
                ("W_H", ptr),
                ("W_theta", ptr),
                ("m_W", i4),
                ("altitude", r),
                ("fault", i4),
                ("effectiveness", r, NU),
                ("exit_target", r, 2),
                ("inbox", ptr),
                ("n", i4),
                ("sorted", i4),
            ]
        ),
        "output": _record(
            [
                ("mode", i4),
                ("flags", i4),
                ("u", r, NU),
                ("u_tilde", r, NU),
                ("target", r, 2),
                ("has_cell", i4),
                ("nfaces", i4),
                ("cell_H", r, (max_faces, 2)),
                ("cell_theta", r, max_faces),
                ("cell_vertices", r, (max_faces, 2)),
                ("cell_owner", i4, max_faces),
                ("center", r, 2),
                ("radius", r),
                ("lp_status", i4),
                ("lp_time_s", f8),
                ("qp_status", i4),
                ("fallback", i4),
                ("slacks", r, n_slacks),
                ("qp_info", qp_info),
            ]
        ),
    }


def _addr(a: np.ndarray) -> int:
    return a.ctypes.data


def _frozen_copy(a: np.ndarray) -> np.ndarray:
    """A read-only copy of a record array, byte for byte (numpy's own copy of an aligned
    record type goes field by field, ten times slower)."""
    return np.frombuffer(a.tobytes(), dtype=a.dtype)


#: The workspace buffers of swarms that are gone, by size, for the next swarm of that size:
#: a large swarm's (70 MB for 1000 agents) would otherwise be mapped and zeroed by the kernel
#: anew every run, as the allocator returns blocks that large to it. Every agent's workspace
#: is initialised by ``uavmpc_agent_init`` before its first step.
_SPARE: dict[int, list[np.ndarray]] = {}


def _workspace_buffer(nbytes: int) -> np.ndarray:
    spare = _SPARE.get(nbytes)
    return spare.pop() if spare else np.zeros(nbytes, np.uint8)


def _spare(buffer: np.ndarray) -> None:
    kept = _SPARE.setdefault(len(buffer), [])
    if len(kept) < 2:  # two swarms of a size at once at most: a campaign's trial and a test
        kept.append(buffer)


class OnboardSwarm:
    """The C agents of up to ``capacity`` UAVs, one workspace each (no heap in the C).

    Parameters
    ----------
    library : SolverLibrary
        A generated tree with the onboard agent (either design).
    capacity : int
    settings : ControllerSettings
    max_iter : int
        The QP's iteration cap (active-set changes per solve).
    time_budget_s : float
        The QP's time budget per solve [s]; 0: none. Past either the agent falls back to the
        rest of its last plan, then to hover.
    safety_distance : float
        With ``joining = "cells"`` the shared faces of a joining agent's cell move in by half
        of it [m] (``Scenario.safety_distance``).
    """

    def __init__(
        self,
        library,
        capacity: int,
        settings,
        *,
        max_iter: int = 1000,
        time_budget_s: float = 0.0,
        safety_distance: float = 1.0,
    ) -> None:
        if "agent.c" not in library.manifest.get("onboard", []):
            raise ValueError(
                f"the generated tree {library.src} has no onboard agent (generated before it "
                "existed); run `uavmpc-codegen`"
            )
        dims = library.dims
        self.library = library
        self.real = np.float32 if library.precision == "single" else np.float64
        n_slacks = dims["nz"] - NU * dims["horizon"]
        self.types = t = layouts(dims["max_faces"], n_slacks, self.real)
        sizes = agent_struct_sizes(library)
        mine = [t[k].itemsize for k in ("message", "config", "input", "output")]
        if list(sizes)[:4] != mine:
            raise RuntimeError(
                f"agent.h layouts {list(sizes)[:4]} differ from the binding's {mine}"
            )
        self.work_size = int(sizes[4])
        self.capacity = capacity
        self.settings = settings
        self.limits = (max_iter, time_budget_s)
        self.safety_distance = safety_distance
        self._works = _workspace_buffer(self.work_size * capacity + 64)
        weakref.finalize(self, _spare, self._works)
        self._base = _addr(self._works) + (-_addr(self._works)) % 64
        self._np = dims["nparams"]
        self.max_faces = dims["max_faces"]
        #: seconds spent inside the C agents' calls so far
        self.c_time = 0.0
        self._last: _Batch | None = None  # the last sample's agents, buffers and calls

    def work(self, slot: int) -> int:
        """Address of agent ``slot``'s workspace."""
        return self._base + slot * self.work_size

    def init(self, slot: int, mode: int) -> None:
        """Initialise agent ``slot`` (its id) in ``mode`` (DEPLOY or INCOMING)."""
        s = self.settings
        config = np.zeros(1, self.types["config"])
        rules = (AVOIDANCE_CODES[s.avoidance], s.corridor, JOINING_CODES[s.joining])
        config[0] = (slot, mode, s.lam, s.w, s.kappa, s.exit_radius, *self.limits, *rules,
                     self.safety_distance, s.side_margin)  # fmt: skip
        if call(self.library, "agent_init", self.work(slot), _addr(config)) != 0:
            raise ValueError(f"agent {slot}: the onboard agent refused its config {config[0]}")

    def qp_params(self, slot: int) -> np.ndarray:
        """A copy of the parameters of agent ``slot``'s last QP."""
        return agent_qp_params(self.library, self.work(slot), self._np)

    def sample(
        self,
        t: float,
        x: np.ndarray,
        agents: list[OnboardAgent],
        workspace: Workspace,
        altitude: float | None = None,
        deliver: Deliver | None = None,
        *,
        copy: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sample of ``agents`` at their measured states ``x`` (n, 12) in W: the messages
        they broadcast and their outputs (read-only copies; with ``copy=False`` read-only
        views of the swarm's own buffers, valid until its next sample); ``altitude`` [m] to
        hold, None: ``z_bar``. The network is ``deliver(messages)``: each agent's inbox (it
        copies what it keeps); None, a perfect one (every agent receives every broadcast of
        this sample; each clips its cell with the nearest ones it needs)."""
        b = self._batch(agents)
        x = x if isinstance(x, np.ndarray) else np.asarray(x, dtype=float)
        if x.shape != (len(agents), 12):
            raise ValueError(f"x must be ({len(agents)}, 12): one state per agent, got {x.shape}")
        np.copyto(b.x, x, casting="same_kind")
        inp = b.inp
        b.t.fill(t)
        if workspace is not b.W:  # the same object while W does not change
            b.set_workspace(workspace, self.real)
        if altitude != b.altitude:
            b.altitude, inp["altitude"] = altitude, np.nan if altitude is None else altitude
        faulty = [j for j, a in enumerate(agents) if a.fault_pending]
        for j in faulty:
            a = agents[j]
            a.fault_pending, inp[j]["fault"] = False, 1
            inp[j]["effectiveness"], inp[j]["exit_target"] = a.effectiveness, a.exit_target
        sorted_ = self._timed(b.broadcast) == 0
        if faulty:
            inp["fault"][faulty] = 0
        msgs = _frozen_copy(b.msgs) if copy else b.views[0]
        if deliver is None:
            b.hear_all(sorted_)
        else:
            inbox, start, count = deliver(msgs)
            b.inbox = inbox  # alive while the C agents read it
            inp["inbox"] = _addr(inbox) + start.astype(np.uintp) * np.uintp(inbox.itemsize)
            inp["n"], inp["sorted"] = count, 0
        self._timed(b.step)
        outs = _frozen_copy(b.outs) if copy else b.views[1]
        check_distinct(msgs, outs, workspace)
        return msgs, outs

    def _timed(self, call_c: Callable[[], int]) -> int:
        t0 = time.perf_counter()
        status = call_c()
        self.c_time += time.perf_counter() - t0
        return status

    def _batch(self, agents: list[OnboardAgent]) -> _Batch:
        """The buffers and bound calls of the sample of ``agents`` (made again when the
        agents change: a join)."""
        b = self._last
        if b is None or b.agents != agents:
            b = self._last = _Batch(self, agents)
        return b


class _Batch:
    """One swarm sample's inputs, messages and outputs, kept from sample to sample while the
    agents stay the same, and the two batch calls bound to them (making the input records
    and the ctypes arguments anew cost more than ten agents' C). Its calls point into its
    swarm's workspaces, which go back to the pool with the swarm: only the swarm holds it."""

    def __init__(self, swarm: OnboardSwarm, agents: list[OnboardAgent]) -> None:
        n, t = len(agents), swarm.types
        self.agents = list(agents)
        self.slots = np.array([a.slot for a in agents], dtype=np.intc)
        self.x = np.zeros((n, 12), swarm.real)
        self.inp = np.zeros(n, t["input"])
        self.inp["x"] = _addr(self.x) + np.arange(n, dtype=np.uintp) * self.x.strides[0]
        self.t = self.inp["t"]  # a view, set every sample
        self.msgs, self.outs = np.zeros(n, t["message"]), np.zeros(n, t["output"])
        self.views = (self.msgs.view(), self.outs.view())  # for sample(copy=False)
        for v in self.views:
            v.flags.writeable = False
        lib, base, args = swarm.library, Address(swarm.work(0)), (self.slots, self.inp)
        # the messages sorted by site (uavmpc_agent_sort_inbox), from the last sample's order
        self.order, self.sorted = np.arange(n, dtype=np.intc), np.zeros(n, t["message"])
        sorting = (self.msgs, self.order, self.sorted)
        self.broadcast = bind(lib, "agent_broadcast_batch", n, base, *args, *sorting)
        self.step = bind(lib, "agent_step_batch", n, base, *args, self.outs)
        self.W: Workspace | None = None
        self.altitude: float | None | str = "unset"
        self.inbox: np.ndarray | None = None

    def hear_all(self, sorted_: bool) -> None:
        """Every agent's inbox: every message of the sample, the sorted copy if it was made."""
        box = self.sorted if sorted_ else self.msgs
        if self.inbox is not box:
            self.inbox, inp = box, self.inp
            inp["inbox"], inp["n"], inp["sorted"] = _addr(box), len(box), int(sorted_)

    def set_workspace(self, W: Workspace, real: type) -> None:
        self.W = W
        self.W_arrays = [np.ascontiguousarray(a, dtype=real) for a in (W.vertices, W.H, W.theta)]
        inp = self.inp
        inp["W_v"], inp["W_H"], inp["W_theta"] = (_addr(a) for a in self.W_arrays)
        inp["m_W"] = len(W.theta)


#: A network for :meth:`OnboardSwarm.sample`: from the sample's messages, every agent's
#: inbox as ``(messages, start, count)``: agent j received ``messages[start[j]:][:count[j]]``.
Deliver = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


class OnboardAgent:
    """The simulator's handle on one C agent: what the harness must know of it (its mode
    after the last sample, its rotors, its exit target) and the fault command it passes on.

    Parameters
    ----------
    slot : int
        The agent's id and its workspace in :class:`OnboardSwarm`.
    mode : Mode
        DEPLOY or INCOMING.
    params : QuadrotorParams
    """

    def __init__(self, slot: int, mode: Mode, params: QuadrotorParams) -> None:
        self.slot, self.mode, self.params = slot, mode, params
        self.effectiveness = np.ones(NU)
        self.exit_target: np.ndarray | None = None
        self.fault_pending = False
        self.workspace: Workspace | None = None
        #: Flight altitude to hold [m]; None: ``z_bar``.
        self.altitude: float | None = None

    def fail(self, effectiveness: np.ndarray, exit_target: np.ndarray) -> None:
        """A rotor fault, diagnosed: passed to the C agent at the next sample."""
        self.effectiveness = rotor_effectiveness(effectiveness)
        self.exit_target = np.asarray(exit_target, dtype=float).reshape(2)
        self.mode, self.fault_pending = Mode.OUTGOING, True


def check_distinct(msgs: np.ndarray, outs: np.ndarray, W: Workspace) -> None:
    """Stop the run as the Python agent's tessellation does when two members are at one
    point (ValueError naming them); two that only project onto one point of W (pushed beyond
    one corner) each clip without the other, flagged ``COINCIDENT``. Also stop it, as the
    Python agent does, where a C agent had no working region, no joining target, or more
    outgoing agents to avoid than it was built for (ValueError, :func:`check_rules`)."""
    flags = outs["flags"]
    if not flags.any():  # the common case, tested first: each test costs a few us
        return
    check_rules(msgs, outs)
    if not (flags & COINCIDENT).any():
        return
    members = np.flatnonzero(msgs["flags"] & MSG_MEMBER)
    raw = msgs["position"][members]
    if coincident(raw, W):
        check_agents(W.closest_point(raw), W)


def check_rules(msgs: np.ndarray, outs: np.ndarray) -> None:
    """ValueError where the working regions or the joining cells failed a C agent: a side of
    an outgoing agent's path without interior in W and an empty contracted joining cell (the
    Python agent stops there too), more outgoing agents at once than
    ``UAVMPC_AGENT_MAX_OUTGOING`` (the message names the ``-D`` that raises it)."""
    failed = np.flatnonzero(outs["flags"] & (TOO_MANY_OUTGOING | NO_REGION | NO_JOINING_TARGET))
    if not failed.size:
        return
    agent, flags = int(msgs["id"][failed[0]]), int(outs["flags"][failed[0]])
    if flags & TOO_MANY_OUTGOING:
        leaving = int(np.count_nonzero(msgs["flags"] & MSG_LEAVING))
        raise ValueError(
            f"agent {agent} has {leaving} outgoing agents inside W to keep clear of, more than "
            "the onboard agent was built for (UAVMPC_AGENT_MAX_OUTGOING); rebuild its sources "
            f"with -DUAVMPC_AGENT_MAX_OUTGOING={leaving} (for the simulator: "
            f"CC='cc -DUAVMPC_AGENT_MAX_OUTGOING={leaving}')"
        )
    if flags & NO_REGION:
        raise ValueError(
            f"safety_regions: agent {agent} lies on a side of an outgoing agent's path that "
            "has no interior in W (a path along the border of W)"
        )
    raise ValueError(f"agent {agent}: its contracted joining cell has no interior")


__all__ = ["OnboardAgent", "OnboardSwarm", "check_distinct", "check_rules", "layouts"]
