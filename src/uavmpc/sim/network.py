"""What reaches whom at every sample of a run (:class:`Deliveries`): the realism network
(delay, loss, the reliable alarm: ``uavmpc.sim.disturbances.Network``) or the perfect one,
the agents whose link is down (``lost_link`` faults), and the joining agents of
``joining = "cells"``, which hear every broadcast of the sample. The network only delivers:
each agent keeps what reached it in its own neighbour table (``uavmpc.agent.neighbours``,
or the onboard agent's own)."""

from __future__ import annotations

import numpy as np

from uavmpc.agent.checks import MSG_JOINING
from uavmpc.sim.disturbances import Disturbances, everyone_hears


class Deliveries:
    """The deliveries of one run of ``n`` agents.

    Parameters
    ----------
    realism : Disturbances
        Its ``network`` (None: the perfect network) records what it did.
    n : int
        Agents of the scenario.
    joining_cells : bool
        ``ControllerSettings.joining == "cells"``.

    Attributes
    ----------
    linked : (n,) bool array
        Whose radio works (False while a ``lost_link`` fault lasts).
    """

    def __init__(self, realism: Disturbances, n: int, joining_cells: bool) -> None:
        self.realism, self.joining_cells = realism, joining_cells
        self.linked = np.ones(n, dtype=bool)

    @property
    def perfect(self) -> bool:
        """Whether every broadcast reaches every other agent at once (no realism network,
        no link down)."""
        return self.realism.network is None and bool(self.linked.all())

    def __call__(
        self, k: int, msgs: np.ndarray, sent: np.ndarray, present: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sample k: the broadcasts ``msgs`` (a record per agent of the scenario), of which
        those ``sent`` go out from the ``present`` agents with a link; returns what arrived,
        ``(receivers, arrivals)`` sorted by receiver (agent indices)."""
        sent, listening = sent & self.linked, present & self.linked
        if self.realism.network is not None:
            receivers, arrivals = self.realism.exchange(k, msgs, sent, listening)
        else:
            receivers, arrivals = everyone_hears(msgs, sent, listening)
        if not self.joining_cells:
            return receivers, arrivals
        joining = np.flatnonzero(listening & ((msgs["flags"] & MSG_JOINING) != 0))
        if not joining.size:
            return receivers, arrivals
        keep = ~np.isin(receivers, joining)  # a joining agent hears all of this sample
        heard, all_of = everyone_hears(msgs, sent, np.isin(np.arange(len(msgs)), joining))
        receivers = np.concatenate([receivers[keep], heard])
        order = np.argsort(receivers, kind="stable")
        return receivers[order], np.concatenate([arrivals[keep], all_of])[order]
