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
from uavmpc.agent.checks import CHECK_BITS, CHECKS, MSG_LEAVING, MSG_MEMBER
from uavmpc.agent.measurement import HELD, NO_MEASUREMENT
from uavmpc.agent.neighbours import ALONE, NEIGHBOUR_LOST, message_type
from uavmpc.agent.settings import Mode
from uavmpc.geometry import Workspace
from uavmpc.model import NU, QuadrotorParams, rotor_effectiveness
from uavmpc.native import Address, agent_qp_params, agent_struct_sizes, bind, call
from uavmpc.voronoi import check_agents

#: ``UAVMPC_AGENT_*`` step flags (the input checks' are ``checks.CHECK_BITS``; ``HELD``,
#: ``NO_MEASUREMENT``: ``uavmpc.agent.measurement``; ``ALONE``: ``uavmpc.agent.neighbours``)
LP_FALLBACK, TOO_MANY_FACES, COINCIDENT = 1, 2, 4
TOO_MANY_OUTGOING, NO_REGION, BLOCKED, NO_JOINING_TARGET = 16, 32, 64, 128
#: every flag of a step: name -> bit (the log's names)
STEP_FLAGS = {
    "lp_fallback": LP_FALLBACK, "too_many_faces": TOO_MANY_FACES, "coincident": COINCIDENT,
    "neighbour_lost": NEIGHBOUR_LOST, "too_many_outgoing": TOO_MANY_OUTGOING,
    "no_region": NO_REGION, "blocked": BLOCKED, "no_joining_target": NO_JOINING_TARGET,
    **{f"rejected_{name}": bit for name, bit in CHECK_BITS.items()},
    "held": HELD, "no_measurement": NO_MEASUREMENT, "alone": ALONE,
}  # fmt: skip
#: ``UAVMPC_AVOID_*``, ``UAVMPC_JOIN_*``: the C codes of ``ControllerSettings.avoidance`` and
#: ``.joining``
AVOIDANCE_CODES = {"barycenter": 0, "regions": 1}
JOINING_CODES = {"direct": 0, "cells": 1}


#: ``uavmpc_setpoint`` (agent.h): the setpoint design's commands to the attitude loop
SETPOINT_FIELDS = ("roll", "pitch", "yaw", "yaw_rate", "thrust")


def _record(fields: list[tuple]) -> np.dtype:
    return np.dtype(fields, align=True)


@cache  # a swarm's set-up: making the record types costs more than ten agents' sample
def layouts(
    max_faces: int, n_slacks: int, real: type = np.float64, nu: int = NU
) -> dict[str, np.dtype]:
    """The record types of ``agent.h`` for the generated sizes (``nu``: the design's inputs);
    ``real`` is ``uavmpc_real`` (float32 in a single-precision build). Times stay double."""
    f8, r, i4, ptr = np.float64, real, np.intc, np.uintp
    qp_info = _record([("status", i4), ("iterations", i4), ("n_active", i4), ("time", f8)])
    setpoint = _record([(name, r) for name in SETPOINT_FIELDS])
    return {
        "message": message_type(real),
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
                ("neighbour_timeout", f8),
                ("prediction_limit", f8),
                ("hold_time", f8),
                ("gate", r),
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
            ]
        ),
        "output": _record(
            [
                ("mode", i4),
                ("flags", i4),
                ("u", r, nu),
                ("u_tilde", r, nu),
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
                ("neighbours", i4),
                ("rejections", np.uintc, len(CHECKS)),
                ("setpoint", setpoint),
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
        n_slacks = dims["nz"] - dims["nu"] * dims["horizon"]
        self.types = t = layouts(dims["max_faces"], n_slacks, self.real, dims["nu"])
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
        table = (s.neighbour_timeout, s.prediction_limit, s.hold_time, s.gate)
        config[0] = (slot, mode, s.lam, s.w, s.kappa, s.exit_radius, *self.limits, *rules,
                     self.safety_distance, s.side_margin, *table)  # fmt: skip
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
        unsent = self._timed(b.broadcast)
        if faulty:
            inp["fault"][faulty] = 0
        msgs = _frozen_copy(b.msgs) if copy else b.views[0]
        if deliver is None and not unsent:
            b.hear_all()
        else:
            sent = np.ones(len(agents), dtype=bool) if unsent == 0 else msgs["stamp"] > -np.inf
            inbox, start, count = (deliver or everyone)(msgs, sent)
            b.inbox = inbox  # alive while the C agents read it
            inp["inbox"] = _addr(inbox) + start.astype(np.uintp) * np.uintp(inbox.itemsize)
            inp["n"] = count
        self._timed(b.step)
        outs = _frozen_copy(b.outs) if copy else b.views[1]
        check_distinct(msgs, outs, workspace)
        return msgs, outs

    def seen(self, agents: list[OnboardAgent], msgs: np.ndarray, N: int) -> np.ndarray:
        """(N, N, 2): where each of ``agents`` (with their last broadcasts ``msgs``) that is
        a member takes the members of its table to be, and itself (NaN elsewhere; the
        realism record ``RealismRecord.seen``, ``uavmpc_agent_seen_batch``)."""
        seen = np.full((N, N, 2), np.nan)
        slots = np.array([a.slot for a in agents], dtype=np.intc)
        m = np.ascontiguousarray(msgs)
        base = Address(self.work(0))
        call(self.library, "agent_seen_batch", len(agents), base, slots, m, N, seen)
        return seen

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
        self.broadcast = bind(lib, "agent_broadcast_batch", n, base, *args, self.msgs)
        self.step = bind(lib, "agent_step_batch", n, base, *args, self.outs)
        #: every message twice: agent j reads twice[j + 1 : j + n], all but its own
        self.twice = np.zeros(2 * n, t["message"])
        self.W: Workspace | None = None
        self.altitude: float | None | str = "unset"
        self.inbox: np.ndarray | None = None

    def hear_all(self) -> None:
        """Every agent's inbox: every other agent's message of the sample (a window of the
        messages written twice, which starts after its own)."""
        n, twice = len(self.msgs), self.twice
        twice[:n], twice[n:] = self.msgs, self.msgs
        if self.inbox is not twice:
            self.inbox, inp = twice, self.inp
            after = np.arange(1, n + 1, dtype=np.uintp)
            inp["inbox"] = _addr(twice) + np.uintp(twice.itemsize) * after
            inp["n"] = n - 1

    def set_workspace(self, W: Workspace, real: type) -> None:
        self.W = W
        self.W_arrays = [np.ascontiguousarray(a, dtype=real) for a in (W.vertices, W.H, W.theta)]
        inp = self.inp
        inp["W_v"], inp["W_H"], inp["W_theta"] = (_addr(a) for a in self.W_arrays)
        inp["m_W"] = len(W.theta)


#: A network for :meth:`OnboardSwarm.sample`: from the sample's messages (and which were
#: sent), every agent's inbox as ``(messages, start, count)``: agent j received
#: ``messages[start[j]:][:count[j]]``, what arrived since its last step.
Deliver = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def inboxes(receivers: np.ndarray, arrivals: np.ndarray, n: int):
    """The inboxes of ``n`` agents (``Deliver``'s value) from what arrived, ``arrivals[j]``
    at agent index ``receivers[j]`` (sorted by receiver)."""
    count = np.bincount(receivers, minlength=n).astype(np.intc)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.intp)
    return np.concatenate([arrivals, np.zeros(1, arrivals.dtype)]), start, count


def everyone(msgs: np.ndarray, sent: np.ndarray):
    """The perfect network as a ``Deliver``: every message that was sent to every other agent."""
    n = len(msgs)
    rows, cols = np.nonzero(sent[None, :] & ~np.eye(n, dtype=bool))
    return inboxes(rows, msgs[cols], n)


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

    def fail(self, effectiveness: np.ndarray, exit_target: np.ndarray, t: float = 0.0) -> None:
        """A rotor fault, diagnosed (at ``t``: the C agent's clock says when): passed to the
        C agent at its next sample."""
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


__all__ = [
    "OnboardAgent", "OnboardSwarm", "check_distinct", "check_rules", "everyone", "inboxes",
    "layouts",
]  # fmt: skip
