"""The Voronoi tessellation of Section III in a workspace W, and the cell helpers of
Section IV: agent ``i`` owns the cell (19) ``V_i = {w in W : |x_i - w| <= |x_j - w| for all
j != i}``, kept both as the H-representation (20) used by the Chebyshev LP (21) and the
terminal set (23f), and as its vertices (:func:`voronoi_cells`, :class:`Tessellation`); the
contracted cell of (23f) (:func:`contract_cell`) and the barycenter target of IV-B
(:func:`barycenter_target`). The tolerances are those of ``uavmpc.geometry``.

Pure numpy/scipy: the same cells in the generated C are ``uavmpc.agent.cells.tessellate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import Delaunay, QhullError, cKDTree

from uavmpc.geometry import (
    COINCIDENT_TOL,
    EDGE_TOL,
    ON_LINE_TOL,
    FloatArray,
    IntArray,
    Workspace,
    _clip,
    _cyclic,
    _floats,
    _frozen,
    _long_edges,
    _points,
    is_real,
)


def _bisectors(xi: FloatArray, xj: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Half-planes ``h . w <= t`` of the points closer to ``xi`` than to ``xj`` (eq. 19)."""
    d = xj - xi
    h = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return h, np.einsum("...k,...k->...", h, 0.5 * (xi + xj))


@dataclass(frozen=True, eq=False)
class VoronoiCell:
    """Voronoi cell ``V_i`` of eq. (19) in H-representation (20) and vertices.

    Every row supports an edge longer than ``EDGE_TOL * L``, so the faces are exactly the
    contiguous cells and the edges of W that the cell touches. The fields are read-only.

    Attributes
    ----------
    H : (k, 2) ndarray
        Outward unit normals; ``V_i = {w : H @ w <= theta}``.
    theta : (k,) ndarray
        Offsets.
    vertices : (k, 2) ndarray
        Counter-clockwise; edge j goes from ``vertices[j]`` to ``vertices[(j + 1) % k]`` and
        lies on row j.
    face_owner : (k,) ndarray of int
        For row j, the agent ``j' >= 0`` whose bisector with agent i it is, or ``-(e + 1)``
        for edge e of W.
    """

    H: FloatArray
    theta: FloatArray
    vertices: FloatArray
    face_owner: IntArray

    def __post_init__(self) -> None:
        for name in ("H", "theta", "vertices"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "face_owner", _frozen(self.face_owner, np.intp))

    @property
    def neighbours(self) -> IntArray:
        """Indices of the agents with a cell contiguous to this one, sorted."""
        return np.sort(self.face_owner[self.face_owner >= 0])

    @property
    def border_vertices(self) -> FloatArray:
        """Vertices on the border of W: those at an end of an edge lying on an edge of W."""
        on_w = self.face_owner < 0
        return self.vertices[on_w | np.roll(on_w, 1)]


@dataclass(frozen=True, eq=False)
class Neighbours:
    """The neighbours of an agent, Definition 1.

    Attributes
    ----------
    agents : (m,) ndarray of int
        Agents with a cell contiguous to the agent's cell, sorted.
    border_vertices : (p, 2) ndarray
        Vertices of the agent's cell lying on the border of W.
    """

    agents: IntArray
    border_vertices: FloatArray


def _candidate_pairs(x: FloatArray) -> tuple[IntArray, IntArray]:
    """Delaunay edges ``(agent, other)``, both ways, sorted by agent.

    Every face of a Voronoi cell is the bisector with a Delaunay neighbour. Qhull fails for
    collinear agents (and N <= 2), whose cells are parallel strips: the candidates are then
    the adjacent agents along the line. Qhull may also leave nearly cocircular agents out
    of the triangulation ("coplanar"); :func:`_violations` repairs those cells.
    """
    try:
        indptr, other = Delaunay(x).vertex_neighbor_vertices
    except QhullError:
        centred = x - x.mean(axis=0)
        order = np.argsort(centred @ np.linalg.svd(centred)[2][0])
        pairs = np.column_stack([order[:-1], order[1:]])
        pairs = np.unique(np.vstack([pairs, pairs[:, ::-1]]), axis=0)
        return pairs[:, 0], pairs[:, 1]
    return np.repeat(np.arange(len(x)), np.diff(indptr)), other


def _clip_by_bisectors(
    x: FloatArray,
    P: FloatArray,
    owner: IntArray,
    n: IntArray,
    agent: IntArray,
    other: IntArray,
    tol: float,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Clip polygon ``agent[k]`` by its bisector with ``other[k]`` for every k (agent sorted).

    Round r clips every agent by its r-th pair at once, so the Python loop runs over the
    largest number of pairs of one agent, not over agents.
    """
    rank = np.arange(len(agent)) - np.searchsorted(agent, agent)
    rounds = int(rank.max(initial=-1)) + 1
    extra = int(n.max()) + rounds - P.shape[1]  # a cut adds at most one vertex
    if extra > 0:
        P = np.pad(P, ((0, 0), (0, extra), (0, 0)))
        owner = np.pad(owner, ((0, 0), (0, extra)))
    for r in range(rounds):
        act, j = agent[rank == r], other[rank == r]
        h, t = _bisectors(x[act], x[j])
        P[act], owner[act], n[act] = _clip(P[act], owner[act], n[act], h, t, j, tol)
    return P, owner, n


def _violations(
    x: FloatArray, tree: cKDTree, P: FloatArray, n: IntArray, tol: float
) -> tuple[IntArray, IntArray]:
    """Pairs ``(i, j)`` where a vertex of polygon i is closer to x_j than to x_i by > 2 tol.

    The polygon contains V_i, as it is W cut by some of the half-planes (19); if no vertex
    is closer to another agent, the convex polygon lies in all of them and equals V_i. The
    gap of a pair's vertex to its bisector is at least half the distance gap, so each pair
    found makes the next clip cut.
    """
    agent, slot = np.nonzero(_cyclic(n, P.shape[1])[0])
    v = P[agent, slot]
    d, j = tree.query(v)
    bad = d < np.linalg.norm(v - x[agent], axis=1) - 2 * tol
    pairs = np.unique(np.column_stack([agent[bad], j[bad]]), axis=0)
    return pairs[:, 0], pairs[:, 1]


def _check_inside(positions: ArrayLike, workspace: Workspace) -> FloatArray:
    """Positions (N, 2), N >= 1, inside W."""
    x = _points(positions, "voronoi_cells: positions")
    if x.ndim != 2 or len(x) == 0:
        raise ValueError(f"voronoi_cells: positions must have shape (N, 2), N >= 1, got {x.shape}")
    outside = np.flatnonzero(~workspace.contains(x))
    if outside.size:
        raise ValueError(
            f"voronoi_cells: agents {outside.tolist()} lie outside W; all agents in the "
            "formation must be inside W (steer incoming ones to Workspace.closest_point)"
        )
    return x


def check_agents(positions: ArrayLike, workspace: Workspace) -> tuple[FloatArray, cKDTree]:
    """Positions (N, 2) inside W and pairwise distinct, and their k-d tree."""
    x = _check_inside(positions, workspace)
    tree = cKDTree(x)
    close = tree.query_pairs(COINCIDENT_TOL * workspace.diameter, output_type="ndarray")
    if close.size:
        raise ValueError(
            f"voronoi_cells: agents {[tuple(p) for p in close.tolist()]} coincide (closer than "
            f"{COINCIDENT_TOL * workspace.diameter:.3g}); agents must be at distinct positions"
        )
    return x, tree


def delaunay_neighbours(x: FloatArray, workspace: Workspace) -> tuple[IntArray, IntArray] | None:
    """Each site's Delaunay neighbours, CSR ``(indptr, nbr)`` as ``intc`` arrays (every face
    of its Voronoi cell is a bisector with one of them), or None where Qhull cannot give
    every site its neighbours (N <= 2, collinear sites, sites it leaves out as coplanar).

    Raises
    ------
    ValueError
        Two sites coincide (the message names them).
    """
    try:
        tri = Delaunay(x) if len(x) > 2 else None
    except QhullError:
        tri = None
    if tri is None or tri.coplanar.size:
        return None
    indptr, nbr = (np.ascontiguousarray(a, dtype=np.intc) for a in tri.vertex_neighbor_vertices)
    agent = np.repeat(np.arange(len(x)), np.diff(indptr))
    # the closest two agents are Delaunay neighbours
    if np.min(np.linalg.norm(x[nbr] - x[agent], axis=1)) <= COINCIDENT_TOL * workspace.diameter:
        check_agents(x, workspace)  # raises, naming the pair
    return indptr, nbr


def voronoi_cells(positions: ArrayLike, workspace: Workspace) -> list[VoronoiCell]:
    """Voronoi cells (19) of all agents, partitioning W (18), in H-representation (20).

    W is clipped by the bisector half-planes of each agent's Delaunay neighbours only
    (batched over agents), then every cell is certified against all agents with a k-d tree
    (its vertices must be no closer to another agent) and clipped further where Qhull
    missed a neighbour. Edges shorter than ``EDGE_TOL * L`` are dropped with their rows.
    Collinear agents give strip cells.

    Parameters
    ----------
    positions : (N, 2) array_like
        Agent positions ``x_i^r``, all inside W (to 1e-9), pairwise farther apart than
        ``COINCIDENT_TOL * L``.
    workspace : Workspace

    Returns
    -------
    list of VoronoiCell
        ``cells[i]`` is ``V_i``; for N = 1 it is W itself.
    """
    if not isinstance(workspace, Workspace):
        raise TypeError(
            "voronoi_cells: workspace must be a Workspace (from_vertices, from_halfspaces or "
            f"square; WorkspaceSchedule.at(t) for a moving W), got {type(workspace).__name__}"
        )
    x, tree = check_agents(positions, workspace)
    L = workspace.diameter
    E, tol = len(workspace.theta), EDGE_TOL * L
    P = np.repeat(workspace.vertices[None], len(x), axis=0)
    owner = np.repeat(-1 - np.arange(E)[None], len(x), axis=0)
    n = np.full(len(x), E)
    agent, other = _candidate_pairs(x)
    while agent.size:
        P, owner, n = _clip_by_bisectors(x, P, owner, n, agent, other, tol)
        agent, other = _violations(x, tree, P, n, tol)
    return _cells(x, workspace, P, owner, _long_edges(P, n, tol))


def _cells(
    x: FloatArray, workspace: Workspace, P: FloatArray, owner: IntArray, keep: NDArray[np.bool_]
) -> list[VoronoiCell]:
    """Cells from the clipped polygons, with rows taken from the exact bisectors and W."""
    agent, slot = np.nonzero(keep)
    face, vertices = owner[agent, slot], P[agent, slot]
    bis = face >= 0
    H, theta = np.empty((len(face), 2)), np.empty(len(face))
    H[bis], theta[bis] = _bisectors(x[agent[bis]], x[face[bis]])
    H[~bis], theta[~bis] = workspace.H[-1 - face[~bis]], workspace.theta[-1 - face[~bis]]
    end = np.cumsum(keep.sum(axis=1)).tolist()
    starts = [0, *end[:-1]]
    turns = (_canonical_order(H[a:b], a) for a, b in zip(starts, end, strict=True))
    turn = np.concatenate([np.zeros(0, dtype=np.intp), *turns])
    H, theta, vertices, face = H[turn], theta[turn], vertices[turn], face[turn]
    for a in (H, theta, vertices, face):
        a.setflags(write=False)  # the cells share slices of these instead of copying them
    return [
        VoronoiCell(H[a:b], theta[a:b], vertices[a:b], face[a:b])
        for a, b in zip(starts, end, strict=True)
    ]


def _comes_first(a: FloatArray, b: FloatArray) -> bool:
    """Whether normal ``a`` comes before ``b`` by angle in (-pi, pi] (voronoi_cell.c's)."""
    upper_a = a[1] > 0 or (a[1] == 0 and a[0] < 0)
    upper_b = b[1] > 0 or (b[1] == 0 and b[0] < 0)
    if upper_a != upper_b:
        return bool(upper_b)
    return bool(a[0] * b[1] - a[1] * b[0] > 0)


def _canonical_order(H: FloatArray, first: int) -> NDArray[np.intp]:
    """The rows ``first + j`` of one cell (CCW) turned to start at the normal of least
    angle, as the generated code writes its cells (``voronoi_cell.c``: the same polygon,
    the same rows in the same order, whatever order its sites were clipped in)."""
    start = 0
    for k in range(1, len(H)):
        if _comes_first(H[k], H[start]):
            start = k
    return first + (np.arange(len(H)) + start) % len(H)


@dataclass(frozen=True, eq=False)
class Tessellation:
    """The Voronoi cells (19) of all agents as padded arrays, the layout the generated
    solvers take (:func:`tessellate`).

    Row ``j < nfaces[i]`` of agent ``i`` is as in :class:`VoronoiCell`; the rows beyond are
    disabled (``H = 0``, ``theta = inf``). ``m`` is the generated code's ``max_faces``.

    Attributes
    ----------
    H : (n, m, 2) ndarray
    theta : (n, m) ndarray
    vertices : (n, m, 2) ndarray
    face_owner : (n, m) ndarray of int
    nfaces : (n,) ndarray of int
    """

    H: FloatArray
    theta: FloatArray
    vertices: FloatArray
    face_owner: IntArray
    nfaces: IntArray

    def cell(self, i: int) -> VoronoiCell:
        """``V_i`` as a :class:`VoronoiCell`."""
        k = self.nfaces[i]
        return VoronoiCell(
            self.H[i, :k], self.theta[i, :k], self.vertices[i, :k], self.face_owner[i, :k]
        )

    @classmethod
    def from_cells(cls, cells: list[VoronoiCell], max_faces: int) -> Tessellation:
        """Pad ``cells`` (e.g. from :func:`voronoi_cells`) to ``max_faces`` rows each."""
        n = len(cells)
        nfaces = np.array([len(c.theta) for c in cells], dtype=np.intc)
        check_faces(nfaces, max_faces)
        H, V = np.zeros((n, max_faces, 2)), np.zeros((n, max_faces, 2))
        theta, owner = np.full((n, max_faces), np.inf), np.zeros((n, max_faces), dtype=np.intc)
        for i, c in enumerate(cells):
            k = nfaces[i]
            H[i, :k], theta[i, :k], V[i, :k], owner[i, :k] = c.H, c.theta, c.vertices, c.face_owner
        return cls(H, theta, V, owner, nfaces)


def check_faces(nfaces: NDArray, max_faces: int) -> None:
    """Raises ValueError for a cell beyond the generated ``max_faces``, naming the option."""
    big = np.flatnonzero(nfaces > max_faces)
    if big.size:
        i = int(big[0])
        raise ValueError(
            f"the Voronoi cell of agent {i} has {nfaces[i]} faces but the generated solvers "
            f"allow at most {max_faces}; regenerate with `uavmpc-codegen --max-faces "
            f"{max(int(nfaces[i]), 2 * max_faces)}`"
        )


def neighbours(cells: list[VoronoiCell], i: int) -> Neighbours:
    """Neighbours of agent ``i`` (Definition 1): contiguous cells and border vertices of V_i."""
    if not 0 <= i < len(cells):
        raise ValueError(f"neighbours: agent index {i} out of range for {len(cells)} cells")
    return Neighbours(cells[i].neighbours, cells[i].border_vertices)


def contract_cell(
    H: ArrayLike, theta: ArrayLike, center: ArrayLike, lam: float
) -> tuple[FloatArray, FloatArray]:
    """H-representation of ``V_lam = c + lam (V - c)``, the terminal set of (23f).

    ``{w : H w <= theta}`` becomes ``{w : H w <= lam theta + (1 - lam) H c}``.

    Parameters
    ----------
    H : (k, 2) array_like
    theta : (k,) array_like
    center : (2,) array_like
        The contraction centre ``c``, the Chebyshev center (21) in the paper.
    lam : float
        Contraction factor, ``0 <= lam < 1``.
    """
    if not (is_real(lam) and 0.0 <= lam < 1.0):
        raise ValueError(f"contract_cell: lam must satisfy 0 <= lam < 1, got {lam!r}")
    H, theta = _floats(H, "contract_cell: H"), _floats(theta, "contract_cell: theta")
    c = _points(center, "contract_cell: center").reshape(2)
    if H.ndim != 2 or H.shape[1] != 2 or theta.shape != (len(H),):
        raise ValueError(
            f"contract_cell: H must be (k, 2) and theta (k,), got {H.shape} and {theta.shape}"
        )
    if not (np.all(np.isfinite(H)) and np.all(np.isfinite(theta))):
        raise ValueError("contract_cell: H and theta must be finite (no NaN or inf)")
    return H, lam * theta + (1.0 - lam) * (H @ c)


def barycenter_target(
    i: int,
    positions: ArrayLike,
    cell: VoronoiCell,
    leaving_position: ArrayLike,
    leaving_target: ArrayLike,
    leaving_index: int,
    w: float = 1.0,
    kappa: float = 3.0,
) -> FloatArray:
    """Weighted barycenter of agent i's neighbours while an agent leaves (Section IV-B).

    H is the line through the leaving agent's position and target. Each neighbour point of
    Definition 1 (the positions of the agents with contiguous cells, except the leaving
    agent, and the vertices of V_i on the border of W) weighs ``kappa * w`` if it lies on
    the same side of H as ``x_i`` and farther from H, else ``w``. A point closer than
    ``ON_LINE_TOL`` to H is on neither side, so it weighs ``w``, and if ``x_i`` is on H every
    point weighs ``w``.

    Parameters
    ----------
    i : int
        The agent computing its target.
    positions : (N, 2) array_like
        Positions of the agents, indexed like ``cell.face_owner``.
    cell : VoronoiCell
        ``V_i``.
    leaving_position, leaving_target : (2,) array_like
        Broadcast by the leaving agent; they must differ.
    leaving_index : int
        Index of the leaving agent, never averaged over; must differ from ``i``.
    w : float
        Base weight, ``w > 0``.
    kappa : float
        Weight multiplier, ``kappa > 1``.

    Returns
    -------
    (2,) ndarray
        ``c_bar``, the position part of the objective ``x_bar_i`` in (23).
    """
    x = _points(positions, "barycenter_target: positions")
    if x.ndim != 2 or not (isinstance(i, int | np.integer) and 0 <= i < len(x)):
        raise ValueError(
            f"barycenter_target: need positions (N, 2) and an integer 0 <= i < N, got i = {i!r} "
            f"and positions of shape {x.shape}"
        )
    if not (isinstance(leaving_index, int | np.integer) and 0 <= leaving_index < len(x)):
        raise ValueError(
            f"barycenter_target: leaving_index must be an integer 0 <= leaving_index < N = "
            f"{len(x)} (the leaving agent's row of positions), got {leaving_index!r}"
        )
    if i == leaving_index:
        raise ValueError(f"barycenter_target: agent {i} is the leaving agent; it has no barycenter")
    if not (is_real(w) and is_real(kappa) and np.isfinite(w * kappa) and w > 0 and kappa > 1):
        raise ValueError(
            f"barycenter_target: need finite w > 0 and kappa > 1, got w={w!r}, kappa={kappa!r}"
        )
    if not isinstance(cell, VoronoiCell):
        raise TypeError(
            f"barycenter_target: cell must be agent i's VoronoiCell (from voronoi_cells), got "
            f"{type(cell).__name__}"
        )
    if cell.neighbours.size and cell.neighbours.max() >= len(x):
        raise ValueError(
            f"barycenter_target: cell has agent {int(cell.neighbours.max())} as a neighbour but "
            f"positions has only {len(x)} rows; pass the positions the cells were computed from"
        )
    p0 = _points(leaving_position, "barycenter_target: leaving_position").reshape(2)
    d = _points(leaving_target, "barycenter_target: leaving_target").reshape(2) - p0
    if np.linalg.norm(d) <= ON_LINE_TOL:
        raise ValueError("barycenter_target: leaving_position and leaving_target must differ")
    agents = cell.neighbours[cell.neighbours != leaving_index]
    pts = np.vstack([x[agents], cell.border_vertices])  # never empty: a cell has >= 3 faces
    normal = np.array([-d[1], d[0]]) / np.linalg.norm(d)

    def side(p: FloatArray) -> FloatArray:
        s = (p - p0) @ normal
        return np.where(np.abs(s) <= ON_LINE_TOL, 0.0, s)

    s_i, s = side(x[i]), side(pts)
    farther = (np.sign(s) == np.sign(s_i)) & (s_i != 0) & (np.abs(s) > abs(s_i))
    weights = np.where(farther, kappa * w, w)
    return weights @ pts / weights.sum()
