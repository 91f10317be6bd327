"""What each agent knows at a sample (Section V, step 3): its Voronoi cell (19) among the
agents it knows of, the cell's Chebyshev center (21) and what it knows of a leaving agent,
as a :class:`~uavmpc.agent.controller.Neighbourhood`.

Every agent computes its own; :class:`Neighbourhoods` computes them for a whole swarm at
once, in one call of the generated code for the cells and one for the LPs:

* :meth:`Neighbourhoods.shared`: the one tessellation of the agents' measured positions
  (each agent's view when all agents see the same positions), or, with the ``"regions"``
  avoidance while faulty agents are inside W, the safety regions of ``uavmpc.agent.regions``;
* :meth:`Neighbourhoods.received`: each agent's cell from what its neighbour table holds
  (``uavmpc.agent.neighbours``: what reached it over a lossy, delayed network, senders gone
  silent dropped after the timeout);
* :meth:`Neighbourhoods.joining`: the cells of the joining agents with
  ``ControllerSettings.joining = "cells"`` (IV-C, not in the paper).

A harness watches the work through a :class:`Probe` (the simulator's timings, LP records
and event log); the computations do not depend on it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from uavmpc.agent.cells import coincident, receiver_sites, tessellate, tessellate_views
from uavmpc.agent.checks import MSG_LEAVING
from uavmpc.agent.controller import Leaving, Neighbourhood
from uavmpc.agent.neighbours import NeighbourTables, ghost_sites
from uavmpc.agent.regions import Corridors, SideMemory, safety_regions
from uavmpc.agent.settings import ControllerSettings, Mode
from uavmpc.geometry import EDGE_TOL, Workspace
from uavmpc.native import SolverLibrary
from uavmpc.solvers import LpStatus, chebyshev_centers
from uavmpc.voronoi import Tessellation

#: ``view(i)``: the agents i takes for members of the tessellation and their positions.
View = Callable[[int], tuple[np.ndarray, np.ndarray]]
#: ``ghosts_of(i, exclude=0)``: the ghosts i keeps (but those flagged ``exclude``), their ids
#: and last known positions in W.
GhostsOf = Callable[..., tuple[np.ndarray, np.ndarray]]
#: ``leaving_of(i)``: the outgoing agents i knows of, in the order they failed: each one's id,
#: where i takes it to be (not projected) and its exit target.
LeavingOf = Callable[[int], list[tuple[int, np.ndarray, np.ndarray]]]

#: Margin of the box of the joining agents' tessellation around them and W, as a share of W's
#: extent (the larger side of its bounding box): 5 m about the paper's 20 m square. A margin
#: fixed in metres (5 m about the Crazyflie's 4 m square) put a joiner's Chebyshev center, and
#: so its contracted cell, so far outside W near a corner that the cell never reached into W
#: (6 of 100 lab-scale trials ended with a joiner outside).
JOINING_BOX_SHARE = 0.25


def joining_box_margin(W: Workspace) -> float:
    """The margin [m] of the joining agents' box about them and W (``JOINING_BOX_SHARE``)."""
    return JOINING_BOX_SHARE * float(np.ptp(W.vertices, axis=0).max())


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
            first = (leaving[0], xm[leaving[0]], exit_targets[leaving[0]]) if leaving else None
            return self.own(
                members, xm, W, lambda i: (ids[ids != i], xm[ids[ids != i]]), lambda i: first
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
        tables: NeighbourTables,
        own: np.ndarray,
        W: Workspace,
        now: float,
        outgoing: set[int],
    ) -> dict[int, Neighbourhood]:
        """Every member's own cell from what its neighbour table holds (``tables``, each
        agent's own, as the onboard agent's): the members it keeps, where it takes them to
        be (``NeighbourTables.positions``), and the outgoing agents it knows of, the first
        to fail avoided (the barycenter rule) or all of them (the working regions; the
        ``outgoing`` members, faulty themselves, then have no cell). ``own`` (N, >= 2): each
        agent's own position, as it broadcasts it."""
        if not members:
            return {}
        regions = self.settings.avoidance == "regions"

        def view(i: int) -> tuple[np.ndarray, np.ndarray]:
            senders = tables.members(i)
            return senders, tables.positions(i, senders, now)

        def ghosts_of(i: int, exclude: int = 0) -> tuple[np.ndarray, np.ndarray]:
            ids = tables.ghosts(i, exclude)
            return ids, W.closest_point(tables.positions(i, ids, now))

        def leaving_of(i: int) -> list[tuple[int, np.ndarray, np.ndarray]]:
            found = tables.leaving(i)
            paths = tables.positions(i, np.array(found, dtype=int), now)
            return [(j, p, tables.exit_target[i, j]) for j, p in zip(found, paths, strict=True)]

        avoiding = [i for i in members if regions and i not in outgoing and tables.leaving(i)]
        views = self.own_regions(avoiding, own[:, :2], W, view, leaving_of, ghosts_of)
        plain = [i for i in members if i not in avoiding and not (regions and i in outgoing)]
        if not avoiding:
            self.memory.keep({})
        first = (lambda i: (leaving_of(i) or [None])[0]) if not regions else (lambda i: None)
        views |= self.own(plain, own[:, :2], W, view, first, ghosts_of)
        for i in views:
            views[i] = replace(views[i], alone=tables.alone(i))
        return views

    def own_regions(
        self,
        members: list[int],
        measured: np.ndarray,
        W: Workspace,
        view: View,
        leaving_of: LeavingOf,
        ghosts_of: GhostsOf,
    ) -> dict[int, Neighbourhood]:
        """With the ``"regions"`` avoidance, each cooperating member's safety region in its
        working region from its own view (:meth:`own`): the members it keeps but the faulty
        ones, which lie in no tessellation, and the corridors of the faulty agents it knows
        of, where it takes them to be. Each keeps its own sides with the hysteresis
        (``memory``); the other sites of its view are assigned afresh (it does not know what
        they kept)."""
        edges = self.library.design.max_workspace_edges
        views, kept = {}, {}
        for i in members:
            found = leaving_of(i)
            leaving = [j for j, _, _ in found]
            senders, received = view(i)
            keep = ~np.isin(senders, leaving)
            local = receiver_sites([i], measured[[i]], [senders[keep]], [received[keep]], W)
            self.probe.sites([i], local)
            _, sites, index, _ = self._with_ghosts(local[0], W, *ghosts_of(i, MSG_LEAVING))
            paths = np.array([p for _, p, _ in found])
            corridors = Corridors.through(paths, [t for _, _, t in found], self.settings.corridor)
            previous = np.full((len(sites), len(leaving)), -1, dtype=np.int8)
            previous[index] = self.memory.previous(i, leaving)
            margin = self.settings.side_margin
            found_regions = safety_regions(sites, W, corridors, self.library, previous, margin)
            kept[i] = (leaving, found_regions.sides[index])
            own = Tessellation.from_cells(
                [found_regions.cells.cell(index)], self.library.dims["max_faces"]
            )
            center = self._timed_centers([i], own)[0]
            objective = found_regions.target(index, sites[index], center, self.settings.lam)
            region = found_regions.workspace(index, sites[index], W, edges)
            cells = found_regions.cells
            views[i] = Neighbourhood(index, sites, cells, center, None, objective, region)
        if members:
            self.memory.keep(kept)
        return views

    def own(
        self,
        members: list[int],
        measured: np.ndarray,
        W: Workspace,
        view: View,
        leaving_of: Callable[[int], tuple[int, np.ndarray, np.ndarray] | None],
        ghosts_of: GhostsOf | None = None,
    ) -> dict[int, Neighbourhood]:
        """Each member's cell in the tessellation of its own view of the others: ``view(i)``
        gives the agents i takes for members and their positions, ``leaving_of(i)`` the
        leaving agent it avoids (its id, where it takes it to be, its exit target) or None.
        The sites are made safe by ``cells.receiver_sites``, and ``ghosts_of(i)`` adds the
        keep-outs of the ghosts i keeps (:meth:`_with_ghosts`); all the tessellations are
        one call of the generated code (``cells.tessellate_views``), all the LPs another."""
        if not members:
            return {}
        t0 = time.perf_counter()
        senders, received = zip(*(view(i) for i in members), strict=True)
        local = receiver_sites(members, measured[members], senders, received, W)
        self.probe.sites(members, local)
        ghosts = ghosts_of or (lambda i: (np.zeros(0, int), np.zeros((0, 2))))
        local = [self._with_ghosts(v, W, *ghosts(i)) for i, v in zip(members, local, strict=True)]
        tessellations = tessellate_views([sites for _, sites, _, _ in local], W, self.library)
        own = [t.cell(index) for t, (_, _, index, _) in zip(tessellations, local, strict=True)]
        cells = Tessellation.from_cells(own, self.library.dims["max_faces"])
        self.probe.geometry(time.perf_counter() - t0)
        centers = self._timed_centers(members, cells)
        views = {}
        for n, i in enumerate(members):
            (agents, _, index, positions), broadcast = local[n], None
            leaving = leaving_of(i)
            if leaving is not None:
                lv, where, exit_target = leaving
                hit = np.flatnonzero(agents == lv)
                if hit.size:
                    j = int(hit[0])
                else:  # not among its sites: an extra row, in no cell
                    positions, j = np.vstack([positions, W.closest_point(where)]), len(positions)
                broadcast = Leaving(j, positions[j], exit_target)
            views[i] = Neighbourhood(index, positions, tessellations[n], centers[n], broadcast)
        return views

    def _with_ghosts(self, local: tuple, W: Workspace, ids: np.ndarray, ghosts: np.ndarray):
        """An agent's view (``receiver_sites``' agents, sites, index) with the virtual sites
        of its ghosts (``neighbours.ghost_sites``: their bisectors are the keep-outs), which
        its cell is clipped with, and the points of its view (the sites, the ghosts where
        they are: the barycenter's points of IV-B)."""
        agents, sites, index = local
        if not len(ids):
            return agents, sites, index, sites
        tol = EDGE_TOL * W.diameter
        virtual, ok = ghost_sites(sites[index], ghosts, self.safety_distance, tol)
        agents = np.concatenate([agents, ids[ok]])
        return agents, np.vstack([sites, virtual]), index, np.vstack([sites, ghosts[ok]])

    def joining(
        self, joining: list[int], others: list[int], measured: np.ndarray, W: Workspace
    ) -> dict[int, Neighbourhood]:
        """With ``joining = "cells"``: each joining agent's cell among the joining agents
        and ``others`` (the present agents not yet LEFT), in a box around W and all of them
        (:func:`joining_box_margin`), buffered by half the safety distance on the faces it
        shares with another agent (its terminal set, ``ControllerSettings.joining``)."""
        if self.settings.joining != "cells" or not joining:
            return {}
        t0 = time.perf_counter()
        sites = joining + others
        positions = measured[sites, :2]
        corners = np.vstack([positions, W.vertices])
        margin = joining_box_margin(W)
        lo, hi = corners.min(axis=0) - margin, corners.max(axis=0) + margin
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


def joining_agents(modes: dict[int, Mode]) -> tuple[list[int], list[int]]:
    """The joining agents (``INCOMING``) among the present ones (``modes``: agent -> mode,
    in agent order) and the others not yet ``LEFT``: the sites of
    :meth:`Neighbourhoods.joining`."""
    joining = [i for i, m in modes.items() if m == Mode.INCOMING]
    others = [i for i, m in modes.items() if i not in joining and m != Mode.LEFT]
    return joining, others
