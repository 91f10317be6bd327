"""What each agent remembers of the others: its neighbour table, the Python twin of the
onboard agent's ``neighbours.h`` (the reference the C agent is tested against).

An agent keeps, per sender, the last message it accepted and drops a sender it has not heard
for ``ControllerSettings.neighbour_timeout``. What arrives at a sample is checked first
(``uavmpc.agent.checks``): a message with a sender id outside ``[0, max_agents)``, its own
id, a field that is not finite or out of range (or flags no agent sends), a stamp in the
future or older than the timeout, or one not newer than the message kept of its sender is
rejected and counted by kind. A stale message is taken where its sender has moved since:
the flight design moves it on at its velocity for its age, at most ``prediction_limit``;
the paper design takes it where it was.

:class:`NeighbourTables` holds the tables of a whole swarm, row ``r`` agent ``r``'s.
"""

from __future__ import annotations

import numpy as np

from uavmpc.agent.checks import CHECKS, MSG_LEAVING, MSG_MEMBER, message_checks

#: Step flags (``UAVMPC_AGENT_*``): an agent that heard others, but none for the timeout,
#: holds its position (``Neighbourhood.alone``); a neighbour silent longer than the timeout
#: was dropped at this step
ALONE, NEIGHBOUR_LOST = 1 << 22, 8

_FIELDS = ("flags", "stamp", "position", "velocity", "site", "exit_target", "fault_time")


def message_type(real: type = np.float64) -> np.dtype:
    """``uavmpc_agent_message`` (``neighbours.h``) as a numpy record type; ``real`` is
    ``uavmpc_real`` (float32 in a single-precision build). Times stay double."""
    f8, i4 = np.float64, np.intc
    fields = [("id", i4), ("flags", i4), ("stamp", f8), ("position", real, 2)]
    fields += [("velocity", real, 2), ("site", real, 2), ("exit_target", real, 2)]
    return np.dtype([*fields, ("fault_time", f8)], align=True)


#: The message as the Python agents send it
MESSAGE = message_type()


class NeighbourTables:
    """The neighbour tables of ``n`` agents.

    Parameters
    ----------
    n : int
        Agents of the swarm (the receivers).
    settings : ControllerSettings
        ``neighbour_timeout``, ``prediction_limit``, and the design: the flight design
        predicts stale messages.
    max_agents : int
        The generated limit on sender ids (``MpcDesign.max_agents``): the senders.

    Attributes
    ----------
    live : (n, max_agents) bool array
        ``live[r, s]``: r keeps a message of s.
    flags, stamp, fault_time : (n, max_agents) arrays
    position, velocity, site, exit_target : (n, max_agents, 2) arrays
        The message r keeps of s (meaningless where not live).
    ghost : (n, max_agents) bool array
        ``ghost[r, s]``: r dropped member s for its silence and has not heard it since.
    heard : (n,) bool array
        Whether r ever accepted a message.
    rejections : (n, len(CHECKS)) int array
        The messages r rejected, by kind (the own inputs' kinds are the agent's).
    """

    def __init__(self, n: int, settings, max_agents: int) -> None:
        self.n, self.max_agents = n, max_agents
        self.timeout, self.limit = settings.neighbour_timeout, settings.prediction_limit
        # the designs that estimate their own state predict the others' (agent_cell.c's
        # UAVMPC_ESTIMATOR): all but the paper's
        self.predict = settings.design != "paper"
        shape = (n, max_agents)
        self.live = np.zeros(shape, dtype=bool)
        self.flags = np.zeros(shape, dtype=int)
        self.stamp = np.full(shape, -np.inf)
        self.fault_time = np.zeros(shape)
        self.position, self.velocity = np.zeros((*shape, 2)), np.zeros((*shape, 2))
        self.site, self.exit_target = np.zeros((*shape, 2)), np.zeros((*shape, 2))
        self.ghost = np.zeros(shape, dtype=bool)
        self.heard = np.zeros(n, dtype=bool)
        self.rejections = np.zeros((n, len(CHECKS)), dtype=np.int64)

    def merge(self, t: float, receivers: np.ndarray, msgs: np.ndarray) -> np.ndarray:
        """The messages ``msgs`` (records with the fields of ``agent.h``'s message) arriving
        at ``receivers`` at time ``t``, each in its receiver's arrival order; returns the kind
        of rejection of each (-1: accepted)."""
        receivers = np.asarray(receivers, dtype=int)
        kinds = message_checks(msgs, receivers, t, self.timeout, self.max_agents)
        ok = np.flatnonzero(kinds < 0)
        pairs = receivers[ok] * self.max_agents + msgs["id"][ok]
        if len(np.unique(pairs)) == len(ok):
            self._accept(receivers[ok], msgs[ok], kinds, ok)
        else:  # a receiver heard a sender twice: in arrival order, each sees the one before
            for k in ok:
                self._accept(receivers[[k]], msgs[[k]], kinds, np.array([k]))
        bad = kinds >= 0
        np.add.at(self.rejections, (receivers[bad], kinds[bad]), 1)
        return kinds

    def _accept(self, r: np.ndarray, m: np.ndarray, kinds: np.ndarray, at: np.ndarray) -> None:
        s = m["id"]
        stale = self.live[r, s] & ~(m["stamp"] > self.stamp[r, s])
        kinds[at[stale]] = CHECKS.index("msg_duplicate")
        r, s, m = r[~stale], s[~stale], m[~stale]
        self.live[r, s], self.ghost[r, s] = True, False
        for name in _FIELDS:
            getattr(self, name)[r, s] = m[name]
        self.heard[r] = True

    def expire(self, t: float, receivers: np.ndarray) -> np.ndarray:
        """Drop every sender that ``receivers`` last heard more than the timeout before
        ``t``; returns, per receiver, whether it dropped one (``NEIGHBOUR_LOST``)."""
        r = np.asarray(receivers, dtype=int)
        old = self.live[r] & (t - self.stamp[r] > self.timeout)
        self.live[r] &= ~old
        self.ghost[r] |= old & ((self.flags[r] & MSG_MEMBER) != 0)
        return old.any(axis=1)

    def alone(self, r: int) -> bool:
        """Whether r heard others but has none left in its table (``UAVMPC_AGENT_ALONE``)."""
        return bool(self.heard[r] and not self.live[r].any())

    def positions(self, r: int, senders: np.ndarray, t: float) -> np.ndarray:
        """Where r takes ``senders`` to be at ``t``, not projected: their positions, with
        the flight design moved on at their velocity for their age, at most the limit."""
        p = self.position[r, senders]
        if not self.predict:
            return p
        age = np.clip(t - self.stamp[r, senders], 0.0, self.limit)
        return p + self.velocity[r, senders] * age[:, None]

    def ghosts(self, r: int, exclude: int = 0) -> np.ndarray:
        """The ghosts r keeps (sorted), but those flagged ``exclude``."""
        return np.flatnonzero(self.ghost[r] & ((self.flags[r] & exclude) == 0))

    def members(self, r: int) -> np.ndarray:
        """The senders r takes for members of the tessellation (sorted)."""
        return np.flatnonzero(self.live[r] & ((self.flags[r] & MSG_MEMBER) != 0))

    def leaving(self, r: int) -> list[int]:
        """The outgoing agents r knows of inside W, in the order they failed (then by id)."""
        s = np.flatnonzero(self.live[r] & ((self.flags[r] & MSG_LEAVING) != 0))
        return [int(j) for j in sorted(s, key=lambda j: (self.fault_time[r, j], j))]


def ghost_sites(self_site: np.ndarray, ghosts: np.ndarray, keep_out: float, tol: float):
    """The virtual sites of ``ghosts`` (k, 2: last known positions in W) for the agent at
    ``self_site``: each one's bisector with it is the keep-out face, ``keep_out`` from the
    ghost and facing the agent (half way where the agent is nearer); ghosts within ``tol`` of
    it give none. Returns the sites and which ghosts gave one (``ghost_site`` in
    ``agent_cell.c``)."""
    gap = self_site - ghosts
    d = np.linalg.norm(gap, axis=1)
    ok = d > tol
    q = np.where(d > keep_out, keep_out, 0.5 * d)[ok]
    return 2 * (ghosts[ok] + q[:, None] * gap[ok] / d[ok, None]) - self_site, ok
