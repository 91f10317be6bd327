"""Working regions for several outgoing agents (the ``"regions"`` avoidance of IV-B).

T. Chevet, C. Stoica Maniu, C. Vlad and Y. Zhang, *Decentralized MPC for UAVs formation
deployment and reconfiguration with multiple outgoing agents*, J. Intell. Robot. Syst. 2020,
doi:10.1007/s10846-019-01025-x, extends Section IV-B of the ICUAS 2018 paper to several
agents leaving at once. Its abstract (the full text was not available to this project) says:
the outgoing agents and their objective positions partition the workspace into *working
regions*; each remaining agent tracks a new objective point that keeps it off the outgoing
agents' trajectories, computed from its *safety region*, "the intersection of the
contracted Voronoi cell and the contracted working region"; deployment resumes once the
outgoing agents have left. How the regions are built and contracted, how the agents are
assigned to them, their objectives and what happens where two paths cross are this
module's choices:

* **Paths and corridors.** Outgoing agent ``j`` inside W broadcasts its position ``p_j`` and
  exit target ``e_j`` (as in IV-B). With ``u_j`` the unit vector from ``p_j`` to ``e_j`` and
  ``n_j`` the unit normal to its left, a point ``x`` has the coordinates
  ``s_j = n_j . (x - p_j)`` (beside the path, > 0 on the left) and ``t_j = u_j . (x - p_j)``
  (along it, < 0 behind the agent). The corridor of path ``j`` is the half-strip the agent
  sweeps on its way out, widened by ``d = ControllerSettings.corridor`` (default 1.5 m: the
  1.0 m safety distance and a 0.5 m margin) on both sides and behind it:
  ``C_j = {|s_j| < d, t_j > -d}``. It is redrawn from the agent's current position at every
  sample, so it always holds the agent.
* **Working regions.** Outside its corridor a point is on one of three *sides* of path
  ``j``: left ``s_j >= d``, right ``s_j <= -d`` or behind ``t_j <= -d``, each a half-plane. A
  working region is W on one side of every path: convex (W and one half-plane per path,
  eq. 20), clear of every corridor, and together the working regions cover W minus the
  corridors. Crossing paths need no special case: the squares where two corridors cross
  belong to no region. Unlike the regions of the paper's abstract, which partition W, these
  overlap behind the agents; what keeps the cooperating agents apart is their Voronoi cells.
  Two alternatives failed in the ``multi-outgoing`` built-in (seed 4), where agent 5 lies
  0.24 m beside the path of agent 2 flying at it and 1.21 m beside the line of agent 1,
  which flies away from it: the whole line through ``p_j`` and ``e_j`` (the hyperplane H
  of IV-B, two regions per path, a partition of W) leaves agent 5 no room between the two
  lines, 1.45 m apart, and so does a partition into pieces whose "behind" is only the strip
  ``|s_j| <= d`` behind the agent (at ``d = 1``); agent 2 passed it at 0.55 m and 0.54 m.
* **Assignment.** For every path a cooperating agent keeps to the side it lies deepest in
  (the largest of the *depths* ``s_j - d``, ``-s_j - d``, ``-t_j - d``; the first of left,
  right, behind on a tie); inside a corridor that is the side nearest to it, so it leaves
  the corridor by the shortest way, sideways or backwards.
* **Hysteresis.** Once it has chosen a side of path ``j`` the agent keeps it (the side it
  kept at the previous sample) unless another side is deeper by more than ``m =
  ControllerSettings.side_margin`` (default 0.25 m); a path it did not keep clear of at the
  previous sample (a new outgoing agent, or none the sample before) is assigned afresh, and
  a path gone (its agent out of W) is forgotten (:class:`SideMemory`). Without it an agent
  lying on a path's line (in the Qball-X4 campaign of ``uavmpc-sweep``, seeds 120 and 444:
  0.04 m and 0.01 m from it, 5.5 m and 3.9 m ahead of the faulty agent) took its side
  afresh from noisy, delayed positions at every sample, went back and forth between left
  and right for 1-2 s and left the corridor too late: the faulty agent came within 0.13 m
  and 0.80 m. The margin is the uncertainty of the depths on the Qball-X4
  (``examples/qball-realism.toml``): ``s_j`` is off by at most about 0.125 m (3 sigma of the
  0.01 m noise on the agent's own position and on the faulty agent's, 0.03 m each; that
  agent's broadcast predicted over its 0.2 s age with a velocity 3 x 0.02 m/s off, 0.012 m,
  while it accelerates up to g tan(pi/12) = 2.6 m/s^2, 0.053 m), so the difference of two
  depths (``2 s_j`` between left and right, ``-s_j - t_j`` between left and behind) by about
  0.25 m. Its cost: an agent within ``m / 2`` = 0.125 m of a path's line may leave the
  corridor by its far side, at most ``m`` further.
* **Safety region.** ``Sigma_i = V_i ∩ R_i``: the agent's Voronoi cell (19) among all the
  cooperating agents in W (the outgoing ones are in no tessellation) cut by its working
  region. The safety regions are pairwise disjoint (the cells are), each at least ``d`` from
  every path (the segment from ``p_j`` towards ``e_j``), and ``Sigma_i`` holds ``x_i`` when the
  agent is in its region. The terminal set (23f) is ``Sigma_i,lambda``, the contraction about
  its Chebyshev center (21), a subset of ``Sigma_i`` (the abstract's "contracted Voronoi cell
  and contracted working region", with the corridor as the region's contraction and lambda
  as the cell's).
* **Objective.** The point of ``Sigma_i,lambda`` closest to the agent: an agent already in
  it stays where it is, one in a corridor leaves it by the shortest way, and the deployment
  towards the Chebyshev centers resumes once all outgoing agents are out of W. (Tracking
  the Chebyshev center of ``Sigma_i`` instead sent agents racing along the long thin
  regions between a path and W's border, whose Chebyshev center jumps from one end to the
  other as the path turns: 0.036 rad over the tilt bound in the ``outgoing`` built-in,
  seed 7.)
* **Blocked agents.** An agent in a corridor whose cell lies wholly in it (``Sigma_i`` empty:
  another agent stands between it and its region) takes as objective the closest point of
  its working region and as terminal set its cell ``V_i``: it follows the agent in front as
  that one makes room.
* **The workspace of (23d).** The working region for an agent inside it, so that the whole
  predicted trajectory keeps clear of every corridor; for an agent still in a corridor the
  same sides at margin 0 (``s_j >= 0``, ``s_j <= 0``, ``t_j <= 0``), which hold it (the soft
  constraint is not violated from the first step on) and keep its prediction from crossing
  the path. A polygon with more edges than the generated ``max_workspace_edges`` is replaced
  by W, the region then acting only through the terminal set; ``Sigma_i`` must fit in
  ``max_faces`` (the error names ``uavmpc-codegen --max-faces``).
* **Empty regions.** A working region with no interior (an agent hemmed in between two
  paths closer than ``2 d``, or between a path and W's border) is replaced by the same sides
  at margin 0: the agent keeps off the paths by whatever room there is.
* **Outgoing agents** are in no tessellation and, as in IV-B, their QP has neither a cell nor
  W: two outgoing agents whose paths cross are not kept apart by this method.

Measured (seeds 0-19 of the ``outgoing`` and ``multi-outgoing`` built-ins): the closest
approach of a cooperating agent to an outgoing one is about ``d`` + 0.1 m (``d`` = 1.0, 1.5,
2.0 m: 1.13, 1.61, 2.08 m), all 40 runs meeting their success criteria for each ``d``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from uavmpc.agent.cells import tessellate
from uavmpc.geometry import (
    EDGE_TOL,
    ON_LINE_TOL,
    FloatArray,
    IntArray,
    Workspace,
    _clip,
    _cyclic,
    _long_edges,
    _points,
    _signed_area,
)
from uavmpc.native import load_library
from uavmpc.voronoi import Tessellation, check_faces, contract_cell

#: The side of a path an agent keeps to: ``s >= d`` (left), ``s <= -d`` (right), ``t <= -d``.
LEFT, RIGHT, BEHIND = 0, 1, 2


def _cut(
    P: FloatArray, owner: IntArray, n: IntArray, H: FloatArray, theta: FloatArray, first: int
) -> tuple[FloatArray, IntArray, IntArray]:
    """Clip padded convex polygons ``P[b, :n[b]]`` (edge owners ``owner``) by every row
    ``H[j] . x <= theta[j]``; the edges the cuts create get the owners ``first + j``."""
    b, L = len(n), len(theta)
    valid = _cyclic(n, P.shape[1])[0]
    P = np.pad(np.where(valid[..., None], P, 0.0), ((0, 0), (0, L), (0, 0)))
    owner = np.pad(np.where(valid, owner, 0), ((0, 0), (0, L)))
    for j in range(L):
        h, t = np.broadcast_to(H[j], (b, 2)), np.full(b, theta[j])
        P, owner, n = _clip(P, owner, n, h, t, np.full(b, first + j), 0.0)
    return P, owner, n


def _intersect(W: Workspace, H: FloatArray, theta: FloatArray) -> Workspace | None:
    """``W ∩ {x : H x <= theta}`` as a Workspace (rows sorted as its edges), None if it has
    no interior (edges and area below ``EDGE_TOL`` of W's diameter)."""
    E, tol = len(W.theta), EDGE_TOL * W.diameter
    P, owner, n = _cut(W.vertices[None], np.arange(E)[None], np.array([E]), H, theta, E)
    keep = _long_edges(P, n, tol)[0]
    V = P[0, keep]
    if len(V) < 3 or _signed_area(V) <= tol * W.diameter:
        return None
    rows = owner[0, keep]  # edge e of W, or E + j: row j
    return Workspace(np.vstack([W.H, H])[rows], np.concatenate([W.theta, theta])[rows], V)


@dataclass(frozen=True, eq=False)
class Corridors:
    """The outgoing agents' paths and the corridors around them.

    Attributes
    ----------
    starts : (L, 2) ndarray
        The agents' positions ``p_j``.
    directions : (L, 2) ndarray
        Unit vectors ``u_j`` towards their exit targets.
    half_width : float
        ``d`` [m].
    """

    starts: FloatArray
    directions: FloatArray
    half_width: float

    @classmethod
    def through(cls, positions: ArrayLike, targets: ArrayLike, half_width: float) -> Corridors:
        """The paths of outgoing agents at ``positions`` (L, 2) towards ``targets`` (L, 2)."""
        p = _points(positions, "Corridors.through: positions").reshape(-1, 2)
        u = _points(targets, "Corridors.through: targets").reshape(-1, 2) - p
        length = np.linalg.norm(u, axis=1)
        if np.any(length <= ON_LINE_TOL):
            raise ValueError("Corridors.through: an outgoing agent is at its exit target")
        if not half_width > 0:
            raise ValueError(f"Corridors.through: half_width must be > 0, got {half_width!r}")
        return cls(p, u / length[:, None], float(half_width))

    @property
    def normals(self) -> FloatArray:
        """(L, 2) unit normals ``n_j``, to the left of the directions."""
        return np.column_stack([-self.directions[:, 1], self.directions[:, 0]])

    def coordinates(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``s`` and ``t`` (..., L) of ``points`` (..., 2): beside and along each path."""
        r = _points(points, "Corridors.coordinates: points")[..., None, :] - self.starts
        return np.sum(r * self.normals, axis=-1), np.sum(r * self.directions, axis=-1)

    def sides(
        self, points: ArrayLike, previous: ArrayLike | None = None, margin: float = 0.0
    ) -> NDArray[np.int8]:
        """(..., L) side (``LEFT``, ``RIGHT``, ``BEHIND``) of each path that each point lies
        deepest in, or, inside the corridor, nearest to; with ``previous`` (..., L), the side
        each point kept of each path at the previous sample (-1: none, a new path), that side
        unless another is deeper by more than ``margin`` [m] (the hysteresis of the module
        docstring)."""
        s, t = self.coordinates(points)
        d = self.half_width
        depth = np.stack([s - d, -s - d, -t - d], axis=-1)
        best = np.argmax(depth, axis=-1)
        if previous is None:
            return best.astype(np.int8)
        kept = np.broadcast_to(np.asarray(previous, dtype=np.intp), best.shape)
        known = kept >= 0
        at = np.where(known, kept, best)[..., None]
        deepest = np.take_along_axis(depth, best[..., None], axis=-1)[..., 0]
        stay = known & (deepest - np.take_along_axis(depth, at, axis=-1)[..., 0] <= margin)
        return np.where(stay, kept, best).astype(np.int8)

    def half_planes(self, sides: ArrayLike, margin: float) -> tuple[FloatArray, FloatArray]:
        """Rows ``H x <= theta`` of the given side of every path, ``margin`` from it
        (``d``: the working region; 0: clear of the path itself)."""
        u, n, p = self.directions, self.normals, self.starts
        rows = {LEFT: -n, RIGHT: n, BEHIND: u}
        H = np.array([rows[k][j] for j, k in enumerate(np.asarray(sides).tolist())])
        return H.reshape(-1, 2), np.einsum("ij,ij->i", H.reshape(-1, 2), p) - margin

    def region(self, workspace: Workspace, sides: ArrayLike, margin: float) -> Workspace | None:
        """W on the given side of every path, ``margin`` from it; None if empty."""
        return _intersect(workspace, *self.half_planes(sides, margin))

    def corridor(self, workspace: Workspace, j: int) -> Workspace | None:
        """``C_j ∩ W`` (closed), None if the corridor misses W."""
        u, n, p, d = self.directions[j], self.normals[j], self.starts[j], self.half_width
        H = np.array([n, -n, -u])
        return _intersect(workspace, H, H @ p + np.array([d, d, d]))


class SideMemory:
    """The side of every path each cooperating agent kept at the previous sample (the
    hysteresis of the module docstring), by agent and by the outgoing agent of the path.

    Every sample's sides replace the previous ones (:meth:`keep`): an agent that did not
    choose its sides at a sample, and a path gone, are forgotten.
    """

    def __init__(self) -> None:
        self.kept: dict[int, dict[int, int]] = {}

    def previous(self, agent: int, paths: Sequence[int]) -> NDArray[np.int8]:
        """(L,) the side ``agent`` kept of the paths of the outgoing agents ``paths`` at the
        previous sample, -1 where it kept none."""
        kept = self.kept.get(agent, {})
        return np.array([kept.get(j, -1) for j in paths], dtype=np.int8).reshape(-1)

    def keep(self, sides: dict[int, tuple[Sequence[int], ArrayLike]]) -> None:
        """This sample's sides: agent -> (the outgoing agents of the paths, their sides)."""
        self.kept = {
            i: dict(zip(map(int, paths), np.asarray(k).tolist(), strict=True))
            for i, (paths, k) in sides.items()
        }


@dataclass(frozen=True, eq=False)
class SafetyRegions:
    """The cooperating agents' safety regions (see the module docstring).

    Attributes
    ----------
    corridors : Corridors
    sides : (n, L) ndarray of int8
        The side of every path each agent keeps to (``Corridors.sides``).
    working, clear : tuple of Workspace
        Each agent's working region (at least ``d`` from every path on its sides), and the
        same sides at margin 0 (clear of the paths themselves).
    cells : Tessellation
        Row ``i``: ``Sigma_i``, or the cell ``V_i`` of a blocked agent. ``face_owner`` as in
        :class:`~uavmpc.voronoi.VoronoiCell`, and ``-(E + 1 + j)`` for a face on the side of
        path j, E the edges of W.
    blocked : (n,) ndarray of bool
        ``Sigma_i`` is empty (no part of the cell is in the agent's working region).
    """

    corridors: Corridors
    sides: NDArray[np.int8]
    working: tuple[Workspace, ...]
    clear: tuple[Workspace, ...]
    cells: Tessellation
    blocked: NDArray[np.bool_]

    def targets(self, positions: ArrayLike, centers: ArrayLike, lam: float) -> FloatArray:
        """(n, 2) objectives: the point of the contracted safety region ``Sigma_i,lambda``
        (about the Chebyshev center, ``centers``) closest to the agent, and for a blocked
        agent the closest point of its working region."""
        x, c = np.asarray(positions, dtype=float), np.asarray(centers, dtype=float)
        return np.array([self.target(i, x[i], c[i], lam) for i in range(len(x))])

    def target(self, i: int, position: FloatArray, center: FloatArray, lam: float) -> FloatArray:
        """Agent ``i``'s objective of :meth:`targets`, from its own ``center`` alone."""
        if self.blocked[i]:
            return self.working[i].closest_point(position)
        k, cells = self.cells.nfaces[i], self.cells
        H, theta = contract_cell(cells.H[i, :k], cells.theta[i, :k], center, lam)
        V = center + lam * (cells.vertices[i, :k] - center)
        return Workspace(H, theta, V).closest_point(position)

    def workspace(
        self, i: int, position: ArrayLike, workspace: Workspace, max_edges: int
    ) -> Workspace:
        """The polygon of (23d) for agent ``i`` at ``position``: its working region if it is
        inside it, else ``clear``; ``workspace`` (W) if that has more than ``max_edges``."""
        polygon = self.working[i] if self.working[i].contains(position) else self.clear[i]
        return polygon if len(polygon.theta) <= max_edges else workspace


def safety_regions(
    positions: ArrayLike,
    workspace: Workspace,
    corridors: Corridors,
    library=None,
    previous: ArrayLike | None = None,
    margin: float = 0.0,
) -> SafetyRegions:
    """The safety regions of the cooperating agents at ``positions`` (n, 2), inside W.

    One tessellation (19) of W in the generated C (:func:`~uavmpc.agent.cells.tessellate`),
    then each cell cut by its agent's working region. ``previous`` (n, L) and ``margin``:
    the sides kept at the previous sample and the hysteresis (:meth:`Corridors.sides`).

    Raises
    ------
    ValueError
        As :func:`~uavmpc.agent.cells.tessellate` (coincident agents, a cell beyond the
        generated ``max_faces``, naming ``uavmpc-codegen --max-faces``), or an agent on a
        side with no interior (a path along W's border).
    """
    lib = library or load_library()
    m, E = lib.dims["max_faces"], len(workspace.theta)
    x = _points(positions, "safety_regions: positions").reshape(-1, 2)
    cells = tessellate(x, workspace, lib)
    sides = corridors.sides(x, previous, margin)
    keys, group = np.unique(sides, axis=0, return_inverse=True)
    group = group.reshape(len(x))
    c = m + len(corridors.starts)  # a cut adds at most one face; checked below
    H, V = np.zeros((len(x), c, 2)), np.zeros((len(x), c, 2))
    theta, owner = np.full((len(x), c), np.inf), np.full((len(x), c), -1, dtype=np.intc)
    nfaces, blocked = np.zeros(len(x), dtype=np.intc), np.zeros(len(x), dtype=bool)
    working: list[Workspace] = [workspace] * len(x)
    clear: list[Workspace] = [workspace] * len(x)
    for r, key in enumerate(keys):
        members = np.flatnonzero(group == r)
        S = corridors.region(workspace, key, 0.0)
        if S is None:
            raise ValueError(
                f"safety_regions: agents {members.tolist()} lie on a side of an outgoing "
                "agent's path that has no interior in W (a path along the border of W)"
            )
        R = corridors.region(workspace, key, corridors.half_width)
        margin = 0.0 if R is None else corridors.half_width
        hs, ts = corridors.half_planes(key, margin)
        slots = np.broadcast_to(np.arange(m), (len(members), m))
        P, own, k = _cut(cells.vertices[members], slots, cells.nfaces[members], hs, ts, m)
        keep = _long_edges(P, k, EDGE_TOL * workspace.diameter)
        for b, i in enumerate(members):
            working[i], clear[i] = (S if R is None else R), S
            f = cells.nfaces[i]
            rows_H = np.vstack([cells.H[i], hs])
            rows_t = np.concatenate([cells.theta[i], ts])
            corridor = -1 - E - np.arange(len(ts))
            faces = np.concatenate([cells.face_owner[i, :f], np.full(m - f, -1), corridor])
            slot, vertices = own[b, keep[b]], P[b, keep[b]]
            if len(slot) < 3:  # blocked: no part of the cell in the region, keep it whole
                slot, vertices, blocked[i] = np.arange(f), cells.vertices[i, :f], True
            f = nfaces[i] = len(slot)
            H[i, :f], theta[i, :f] = rows_H[slot], rows_t[slot]
            V[i, :f], owner[i, :f] = vertices, faces[slot]
    check_faces(nfaces, m)
    safe = Tessellation(H[:, :m], theta[:, :m], V[:, :m], owner[:, :m], nfaces)
    return SafetyRegions(corridors, sides, tuple(working), tuple(clear), safe, blocked)
