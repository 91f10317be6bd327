"""An agent's Voronoi cell (19) in the generated C: the shared tessellation
(:func:`tessellate`, W clipped by the bisectors of each agent's Delaunay neighbours) and the
tessellations of what each agent received (:func:`receiver_sites`,
:func:`tessellate_views`). The numpy reference is :func:`uavmpc.voronoi.voronoi_cells`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from uavmpc.geometry import COINCIDENT_TOL, Workspace
from uavmpc.native import clip_cells, load_library
from uavmpc.voronoi import (
    Tessellation,
    _check_inside,
    check_faces,
    delaunay_neighbours,
    voronoi_cells,
)

#: A received position closer than this many ``COINCIDENT_TOL * L`` to one kept before is
#: dropped from the receiver's tessellation (:func:`receiver_sites`).
COINCIDENT_FACTOR = 10.0


def tessellate(positions: ArrayLike, workspace: Workspace, library=None) -> Tessellation:
    """The cells of :func:`voronoi_cells`, computed in the generated C and padded.

    W is clipped by the bisectors of each agent's Delaunay neighbours in one foreign call.
    Where Qhull cannot give every agent its neighbours (collinear agents, N <= 2, agents
    it leaves out as coplanar) the certified :func:`voronoi_cells` computes the cells.

    Parameters
    ----------
    positions : (N, 2) array_like
        As for :func:`voronoi_cells`.
    workspace : Workspace
    library : SolverLibrary, optional
        Generated code; default the packaged one.

    Raises
    ------
    ValueError
        As :func:`voronoi_cells`, or a cell with more faces than the generated ``max_faces``
        (the message names the ``uavmpc-codegen`` option).
    """
    lib = library or load_library()
    m = lib.dims["max_faces"]
    x = np.ascontiguousarray(_check_inside(positions, workspace))
    candidates = delaunay_neighbours(x, workspace)
    if candidates is None:
        return Tessellation.from_cells(voronoi_cells(x, workspace), m)
    cells = clip_cells(x, workspace, *candidates, lib)
    check_faces(cells.nfaces, m)
    return cells


def coincident(positions: np.ndarray, workspace: Workspace) -> bool:
    """Whether two of ``positions`` (n, 2) are closer than the tolerance of
    :func:`receiver_sites` (then the shared tessellation cannot be computed, and each agent
    computes its own cell without the points that coincide with its own)."""
    gap = positions[:, None] - positions[None]
    d2 = np.einsum("ijk,ijk->ij", gap, gap)
    np.fill_diagonal(d2, np.inf)
    tol = COINCIDENT_FACTOR * COINCIDENT_TOL * workspace.diameter
    return bool(d2.min(initial=np.inf) <= tol * tol)


def receiver_sites(
    receivers: list[int],
    own: np.ndarray,
    senders: list[np.ndarray],
    received: list[np.ndarray],
    workspace: Workspace,
) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The sites of each receiver's tessellation, made safe for
    :func:`tessellate_views` (or :func:`tessellate`).

    * Every position is projected onto W (``Workspace.closest_point``): a broadcast may come
      from an agent its soft W constraint let drift out, or be noisy; the ideal network
      does the same with the true positions.
    * A received position within ``COINCIDENT_FACTOR * COINCIDENT_TOL * L`` of the receiver's
      own, or of one kept before it (stale data can put two agents at one point, and two
      agents beyond a corner of W project onto it), is dropped for this sample: its bisector
      is undefined, and a duplicate adds no face.
    * The receiver is a site itself, at its own measured position, so it always lies in the
      cell it computes (a face with a stale neighbour may be misplaced, never the agent
      outside its own cell); its true position may still be outside it by the noise, which
      the soft terminal constraint (23f) absorbs.

    Parameters
    ----------
    receivers : list of int
        The receivers' agent indices.
    own : (m, 2) array
        Their own (measured) positions.
    senders : list of m int arrays
        For each receiver, the agents it believes in the tessellation (without itself).
    received : list of m (k, 2) arrays
        Their last received positions.
    workspace : Workspace

    Returns
    -------
    list of (agents, sites, index)
        Per receiver: the agent indices of its sites, sorted (the receiver among them),
        their positions in W, and the receiver's row.
    """
    counts = [len(a) + 1 for a in senders]
    rows = np.vstack([np.vstack([r, o[None]]) for r, o in zip(received, own, strict=True)])
    projected = np.split(workspace.closest_point(rows), np.cumsum(counts)[:-1])
    tol = COINCIDENT_FACTOR * COINCIDENT_TOL * workspace.diameter
    out = []
    for receiver, ids, pts in zip(receivers, senders, projected, strict=True):
        ids = np.append(ids, receiver)
        order = np.argsort(ids, kind="stable")
        agents, sites = ids[order], pts[order]
        index = int(np.searchsorted(agents, receiver))
        gap = sites[:, None] - sites[None]
        close = np.einsum("ijk,ijk->ij", gap, gap) <= tol * tol
        np.fill_diagonal(close, False)
        if close.any():
            keep = np.ones(len(agents), dtype=bool)
            for j in [index, *(j for j in range(len(agents)) if j != index)]:  # receiver first
                if keep[j]:
                    keep[close[j]] = False
            agents, sites = agents[keep], sites[keep]
            index = int(np.searchsorted(agents, receiver))
        out.append((agents, sites, index))
    return out


def tessellate_views(views: list[np.ndarray], workspace: Workspace, library) -> list[Tessellation]:
    """The Voronoi tessellation (19) of each of several site sets, in one call of the
    generated code (``uavmpc_voronoi_cells``).

    Every cell is W clipped by the bisectors with all the other sites of its set (exact
    without a Delaunay triangulation, and cheap for the few agents of a swarm), so the
    sets need no Qhull call each. The sites must be in W and pairwise distinct, as
    :func:`receiver_sites` makes them.

    Parameters
    ----------
    views : list of (k_v, 2) arrays
        The site sets.
    workspace : Workspace
    library : SolverLibrary

    Returns
    -------
    list of Tessellation
        One per set; ``face_owner`` indexes its own set.
    """
    m = library.dims["max_faces"]
    sizes = np.array([len(v) for v in views])
    start = np.repeat(np.cumsum(sizes) - sizes, sizes)  # first row of each site's set
    size = np.repeat(sizes, sizes)
    x = np.ascontiguousarray(np.vstack(views), dtype=float)
    n = len(x)
    # candidates of site r: the other sites of its set, start..start+size without r
    counts = size - 1
    indptr = np.ascontiguousarray(np.concatenate([[0], np.cumsum(counts)]), dtype=np.intc)
    row = np.repeat(np.arange(n), counts)
    rank = np.arange(len(row)) - np.repeat(indptr[:-1], counts)
    other = start[row] + rank
    nbr = np.ascontiguousarray(other + (other >= row), dtype=np.intc)
    cells = clip_cells(x, workspace, indptr, nbr, library)
    H, theta, V, owner, nfaces = (
        cells.H,
        cells.theta,
        cells.vertices,
        cells.face_owner,
        cells.nfaces,
    )
    if np.any(nfaces > m):
        raise ValueError(
            f"a received Voronoi cell has {int(nfaces.max())} faces but the generated solvers "
            f"allow at most {m}; regenerate with `uavmpc-codegen --max-faces`"
        )
    owner = np.where(owner >= 0, owner - start[:, None], owner).astype(np.intc)
    owner[np.arange(m)[None] >= nfaces[:, None]] = 0
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    return [
        Tessellation(H[a:b], theta[a:b], V[a:b], owner[a:b], nfaces[a:b])
        for a, b in zip(bounds[:-1], bounds[1:], strict=True)
    ]
