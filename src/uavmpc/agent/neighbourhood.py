"""What each agent knows at a sample (Section V, step 3): its Voronoi cell (19) among the
agents it knows of, the cell's Chebyshev center (21) and what it knows of a leaving agent,
as a :class:`~uavmpc.agent.controller.Neighbourhood`.

Every agent computes its own; :class:`Neighbourhoods` computes them for a whole swarm at
once, in one call of the generated code for the cells and one for the LPs:

* :meth:`Neighbourhoods.shared`: the one tessellation of the agents' measured positions
  (each agent's view when all agents see the same positions), or, with the ``"regions"``
  avoidance while faulty agents are inside W, the safety regions of ``uavmpc.agent.regions``;
* :meth:`Neighbourhoods.received`: each agent's cell from the positions it received (delay,
  packet loss: ``uavmpc.sim.disturbances.Network`` is every agent's inbox);
* :meth:`Neighbourhoods.joining`: the cells of the joining agents with
  ``ControllerSettings.joining = "cells"`` (IV-C, not in the paper).

A harness watches the work through a :class:`Probe` (the simulator's timings, LP records
and event log); the computations do not depend on it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from uavmpc.agent.cells import coincident, receiver_sites, tessellate, tessellate_views
from uavmpc.agent.controller import ControllerSettings, Leaving, Mode, Neighbourhood, uses_cell
from uavmpc.agent.regions import Corridors, SideMemory, safety_regions
from uavmpc.geometry import Workspace
from uavmpc.native import SolverLibrary
from uavmpc.solvers import LpStatus, chebyshev_centers
from uavmpc.voronoi import Tessellation

#: ``view(i)``: the agents i takes for members of the tessellation and their positions.
View = Callable[[int], tuple[np.ndarray, np.ndarray]]
#: ``leaving_position(i, j)``: where i takes the leaving agent j to be.
LeavingPosition = Callable[[int, int], np.ndarray]

#: Margin of the box of the joining agents' tessellation around them and W [m].
JOINING_BOX_MARGIN = 5.0


class Probe:
    """What a harness may watch of :class:`Neighbourhoods` (here: nothing)."""

    def geometry(self, seconds: float) -> None:
        """``seconds`` were spent on cells."""

    def lp(self, members: Sequence[int], cells: Tessellation, status: np.ndarray) -> None:
        """The Chebyshev LPs of ``cells`` (agent ``members[n]``'s in row n) were solved with
        the ``LpStatus`` codes ``status``; a failed one's center is the mean of its cell's
        vertices."""

    def lp_time(self, members: Sequence[int], seconds: float) -> None:
        """The LPs of ``members``' cells took ``seconds`` in all."""

    def sites(self, members: Sequence[int], local: list) -> None:
        """Each member's sites of its own tessellation (``receiver_sites``)."""


class Neighbourhoods:
    """The neighbourhoods of the agents of one swarm at one sample.

    Parameters
    ----------
    library : SolverLibrary
        The generated code (cells, LPs and the limits of the QP).
    settings : ControllerSettings
        The avoidance and joining rules, the corridor of the working regions.
    safety_distance : float
        The buffer of the joining agents' shared faces is half of it [m].
    probe : Probe, optional

    Attributes
    ----------
    memory : SideMemory
        With the ``"regions"`` avoidance, the side of every path each agent kept at the last
        sample (the hysteresis of ``uavmpc.agent.regions``); forgotten at a sample without
        the working regions.
    """

    def __init__(
        self,
        library: SolverLibrary,
        settings: ControllerSettings,
        safety_distance: float,
        probe: Probe | None = None,
    ) -> None:
        self.library = library
        self.settings = settings
        self.safety_distance = safety_distance
        self.probe = probe or Probe()
        self.memory = SideMemory()

    def chebyshev(self, members: Sequence[int], cells: Tessellation) -> np.ndarray:
        """The Chebyshev centers (21) of all cells; a failed LP falls back to the mean of the
        cell's vertices (the probe hears of it)."""
        centers, _, status = chebyshev_centers(cells.H, cells.theta, cells.nfaces, self.library)
        self.probe.lp(members, cells, status)
        for n in np.flatnonzero(status != LpStatus.OPTIMAL):
            centers[n] = cells.vertices[n, : cells.nfaces[n]].mean(axis=0)
        return centers

    def _timed_centers(self, members: Sequence[int], cells: Tessellation) -> np.ndarray:
        t0 = time.perf_counter()
        centers = self.chebyshev(members, cells)
        self.probe.lp_time(members, time.perf_counter() - t0)
        return centers

    def shared(
        self,
        members: list[int],
        measured: np.ndarray,
        W: Workspace,
        leaving: list[int],
        exit_targets: dict[int, np.ndarray],
        regions: bool,
    ) -> dict[int, Neighbourhood]:
        """Each member's cell among all of them in W, from the measured positions
        ``measured`` (N, >= 2) of the whole swarm; with ``regions`` (the ``"regions"``
        avoidance while the faulty agents ``leaving`` are inside W) its safety region in its
        working region, the faulty agents then in no tessellation. A member its soft W
        constraint let drift out takes part with its projection onto W; if two projections
        coincide, each member computes its cell without the points on its own
        (:meth:`own`)."""
        if not (members and regions):
            self.memory.keep({})
        if not members:
            return {}
        t0 = time.perf_counter()
        xm = measured[:, :2]
        positions = W.closest_point(xm[members])
        beyond = coincident(positions, W) and not coincident(xm[members], W)
        if beyond and not regions:  # distinct agents projected onto one point of W's border
            ids = np.asarray(members)
            return self.own(
                members,
                xm,
                W,
                lambda i: (ids[ids != i], xm[ids[ids != i]]),
                lambda i, j: xm[j],
                leaving[0] if leaving else None,
                exit_targets,
            )
        if regions:
            targets = [exit_targets[j] for j in leaving]
            corridors = Corridors.through(xm[leaving], targets, self.settings.corridor)
            kept = np.array([self.memory.previous(i, leaving) for i in members])
            margin = self.settings.side_margin
            found = safety_regions(positions, W, corridors, self.library, kept, margin)
            self.memory.keep({i: (leaving, found.sides[n]) for n, i in enumerate(members)})
            cells = found.cells
        else:
            cells = tessellate(positions, W, self.library)
        self.probe.geometry(time.perf_counter() - t0)
        centers = self._timed_centers(members, cells)
        if regions:
            objectives = found.targets(positions, centers, self.settings.lam)
            edges = self.library.design.max_workspace_edges
            return {
                i: Neighbourhood(
                    n,
                    positions,
                    cells,
                    centers[n],
                    None,
                    objectives[n],
                    found.workspace(n, positions[n], W, edges),
                )
                for n, i in enumerate(members)
            }
        broadcast = None
        if leaving:
            j = members.index(leaving[0])
            broadcast = Leaving(j, positions[j], exit_targets[leaving[0]])
        return {
            i: Neighbourhood(n, positions, cells, centers[n], broadcast)
            for n, i in enumerate(members)
        }

    def received(
        self,
        members: list[int],
        measured: np.ndarray,
        W: Workspace,
        inbox,
        now: float,
        leaving: int | None,
        exit_targets: dict[int, np.ndarray],
    ) -> dict[int, Neighbourhood]:
        """Every member's own cell from the positions it received: ``inbox`` (a
        ``uavmpc.sim.disturbances.Network`` after its exchange) holds what each agent last
        received of each other; the flight design predicts each broadcast to ``now``, the
        paper's uses it as it is. The fault alarm is reliable; the leaving agent's position
        is the last one received, if any."""
        if not members:
            return {}
        predict = self.settings.design == "flight"

        def received(i: int, senders: np.ndarray) -> np.ndarray:
            if predict:
                return inbox.predicted(i, senders, now)
            return inbox.position[i, senders]

        def view(i: int) -> tuple[np.ndarray, np.ndarray]:
            senders = inbox.neighbours(i)
            senders = senders[senders != i]
            return senders, received(i, senders)

        def leaving_position(i: int, j: int) -> np.ndarray:
            return received(i, np.array([j]))[0] if inbox.known[i, j] else measured[j, :2]

        if self.settings.avoidance == "regions" and leaving is not None:
            return self.own_regions(
                members, measured[:, :2], W, view, leaving_position, exit_targets
            )
        self.memory.keep({})
        return self.own(members, measured[:, :2], W, view, leaving_position, leaving, exit_targets)

    def own_regions(
        self,
        members: list[int],
        measured: np.ndarray,
        W: Workspace,
        view: View,
        leaving_position: LeavingPosition,
        exit_targets: dict[int, np.ndarray],
    ) -> dict[int, Neighbourhood]:
        """With the ``"regions"`` avoidance, each cooperating member's safety region in its
        working region from its own view (:meth:`own`): the members it received but the
        faulty ones, which lie in no tessellation, and the corridors of the faulty agents
        where it takes them to be (their last received positions, else where they are: the
        alarm is reliable). Each keeps its own sides with the hysteresis (``memory``); the
        other sites of its view are assigned afresh (it does not know what they kept)."""
        leaving, edges = list(exit_targets), self.library.design.max_workspace_edges
        views, kept = {}, {}
        for i in (i for i in members if i not in exit_targets):
            senders, received = view(i)
            keep = ~np.isin(senders, leaving)
            local = receiver_sites([i], measured[[i]], [senders[keep]], [received[keep]], W)
            _, sites, index = local[0]
            paths = np.array([leaving_position(i, j) for j in leaving])
            targets = [exit_targets[j] for j in leaving]
            corridors = Corridors.through(paths, targets, self.settings.corridor)
            previous = np.full((len(sites), len(leaving)), -1, dtype=np.int8)
            previous[index] = self.memory.previous(i, leaving)
            margin = self.settings.side_margin
            found = safety_regions(sites, W, corridors, self.library, previous, margin)
            kept[i] = (leaving, found.sides[index])
            self.probe.sites([i], local)
            own = Tessellation.from_cells([found.cells.cell(index)], self.library.dims["max_faces"])
            center = self._timed_centers([i], own)[0]
            objective = found.target(index, sites[index], center, self.settings.lam)
            region = found.workspace(index, sites[index], W, edges)
            views[i] = Neighbourhood(index, sites, found.cells, center, None, objective, region)
        self.memory.keep(kept)
        return views

    def own(
        self,
        members: list[int],
        measured: np.ndarray,
        W: Workspace,
        view: View,
        leaving_position: LeavingPosition,
        leaving: int | None,
        exit_targets: dict[int, np.ndarray],
    ) -> dict[int, Neighbourhood]:
        """Each member's cell in the tessellation of its own view of the others: ``view(i)``
        gives the agents i takes for members and their positions, ``leaving_position(i, j)``
        where i takes the leaving agent j to be if it is not among them. The sites are made
        safe by ``cells.receiver_sites``; all the tessellations are one call of the
        generated code (``cells.tessellate_views``), all the LPs another."""
        t0 = time.perf_counter()
        senders, received = zip(*(view(i) for i in members), strict=True)
        local = receiver_sites(members, measured[members], senders, received, W)
        tessellations = tessellate_views([sites for _, sites, _ in local], W, self.library)
        own = [t.cell(index) for t, (_, _, index) in zip(tessellations, local, strict=True)]
        cells = Tessellation.from_cells(own, self.library.dims["max_faces"])
        self.probe.sites(members, local)
        self.probe.geometry(time.perf_counter() - t0)
        centers = self._timed_centers(members, cells)
        views = {}
        for n, i in enumerate(members):
            (agents, positions, index), broadcast = local[n], None
            if leaving is not None:
                hit = np.flatnonzero(agents == leaving)
                if hit.size:
                    j = int(hit[0])
                else:  # not among its sites: an extra row, in no cell
                    p = W.closest_point(leaving_position(i, leaving))
                    positions, j = np.vstack([positions, p]), len(positions)
                broadcast = Leaving(j, positions[j], exit_targets[leaving])
            views[i] = Neighbourhood(index, positions, tessellations[n], centers[n], broadcast)
        return views

    def joining(
        self, joining: list[int], others: list[int], measured: np.ndarray, W: Workspace
    ) -> dict[int, Neighbourhood]:
        """With ``joining = "cells"``: each joining agent's cell among the joining agents
        and ``others`` (the present agents not yet LEFT), in a box ``JOINING_BOX_MARGIN``
        around W and all of them, buffered by half the safety distance on the faces it
        shares with another agent (its terminal set, ``ControllerSettings.joining``)."""
        if self.settings.joining != "cells" or not joining:
            return {}
        t0 = time.perf_counter()
        sites = joining + others
        positions = measured[sites, :2]
        corners = np.vstack([positions, W.vertices])
        lo = corners.min(axis=0) - JOINING_BOX_MARGIN
        hi = corners.max(axis=0) + JOINING_BOX_MARGIN
        box = Workspace.from_vertices([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])
        cells = tessellate(positions, box, self.library)
        n = len(joining)
        # buffered: the faces shared with another agent move in by half the safety distance
        shared = (cells.face_owner[:n] >= 0) & (
            np.arange(cells.theta.shape[1]) < cells.nfaces[:n, None]
        )
        theta = cells.theta[:n] - np.where(shared, 0.5 * self.safety_distance, 0.0)
        sub = Tessellation(
            cells.H[:n], theta, cells.vertices[:n], cells.face_owner[:n], cells.nfaces[:n]
        )
        self.probe.geometry(time.perf_counter() - t0)
        centers = self.chebyshev(joining, sub)
        return {
            i: Neighbourhood(j, positions, sub, centers[j], None) for j, i in enumerate(joining)
        }


def uses_neighbourhood(mode: Mode) -> bool:
    """Whether an agent in ``mode`` reads a neighbourhood: its own cell (``uses_cell``), or
    a joining agent's cell (``joining = "cells"``)."""
    return uses_cell(mode) or mode == Mode.INCOMING


def joining_agents(modes: dict[int, Mode]) -> tuple[list[int], list[int]]:
    """The joining agents (``INCOMING``) among the present ones (``modes``: agent -> mode,
    in agent order) and the others not yet ``LEFT``: the sites of
    :meth:`Neighbourhoods.joining`."""
    joining = [i for i, m in modes.items() if m == Mode.INCOMING]
    others = [i for i, m in modes.items() if i not in joining and m != Mode.LEFT]
    return joining, others
