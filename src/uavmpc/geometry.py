"""The workspace of Section III and the polygon operations under it.

The workspace W is a bounded convex polygon (Assumption 4, :class:`Workspace`), with the
projection onto W of IV-C, and a time-varying workspace W(t) (:class:`WorkspaceSchedule`,
the extension the paper's conclusion suggests). The Voronoi cells (19) in W, their
contraction (23f) and the barycenter target of IV-B are in ``uavmpc.voronoi``.

Tolerances (``L`` is the diameter of W):

* ``EDGE_TOL * L``: a polygon edge shorter than this is dropped together with its row, and
  a vertex closer than this to a clipping line counts as lying on it.
* ``COINCIDENT_TOL * L``: agents closer than this are rejected as coincident (the direction
  of their bisector would carry a relative error above ~1e-10).
* ``ON_LINE_TOL`` (absolute, metres): a point closer than this to the line H of IV-B is on H.
* ``ANGLE_TOL`` (radians): edge normals of two consecutive keyframes of a
  :class:`WorkspaceSchedule` closer than this are one direction.
"""

from __future__ import annotations

import numbers
import reprlib
from bisect import bisect_right
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull

from uavmpc.design import MpcDesign

EDGE_TOL = 1e-10
COINCIDENT_TOL = 1e-6
ON_LINE_TOL = 1e-9
ANGLE_TOL = 1e-6

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def _frozen(a: ArrayLike, dtype: type = float) -> np.ndarray:
    """Read-only array; an input that cannot be written through (itself or its base) is shared."""
    out = np.asarray(a, dtype=dtype)
    base = out.base if isinstance(out.base, np.ndarray) else out
    if out.flags.writeable or base.flags.writeable:
        out = out.copy()
        out.setflags(write=False)
    return out


def _floats(a: ArrayLike, what: str) -> FloatArray:
    """``a`` as a float array, or a ValueError naming ``what`` if it is not real numbers
    (strings, objects, ragged lists, complex values)."""
    try:
        is_complex = np.iscomplexobj(a)
        out = None if is_complex else np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{what} must be an array of real numbers, got {reprlib.repr(a)}"
        ) from None
    if is_complex:
        raise ValueError(f"{what} must be real numbers, got complex values")
    return out


def is_real(value: object) -> bool:
    """Whether ``value`` is a real number (not a bool, a string or None)."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def is_finite_real(value: object) -> bool:
    """Whether ``value`` is a real, finite number (not a bool, a string or None)."""
    return is_real(value) and bool(np.isfinite(value))


def _points(points: ArrayLike, what: str) -> FloatArray:
    p = _floats(points, what)
    if p.ndim == 0 or p.shape[-1] != 2:
        raise ValueError(f"{what} must have shape (..., 2) (2-D points), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} must be finite (no NaN or inf)")
    return p


def _signed_area(V: FloatArray) -> float:
    x, y = V[:, 0], V[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _diameter(V: FloatArray) -> float:
    return float(np.max(np.linalg.norm(V[:, None] - V[None], axis=-1), initial=0.0))


def _edge_normals(V: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Outward unit normals and offsets of the edges ``V[k] -> V[k+1]`` of a CCW polygon."""
    e = np.roll(V, -1, axis=0) - V
    H = np.column_stack([e[:, 1], -e[:, 0]]) / np.linalg.norm(e, axis=1)[:, None]
    return H, np.einsum("ij,ij->i", H, V)


def _turn_angles(V: FloatArray) -> FloatArray:
    """Exterior angle at each vertex, in (-pi, pi], positive for a left turn."""
    e = np.roll(V, -1, axis=0) - V
    e_in = np.roll(e, 1, axis=0)
    cross = e_in[:, 0] * e[:, 1] - e_in[:, 1] * e[:, 0]
    return np.arctan2(cross, np.einsum("ij,ij->i", e_in, e))


def _meet(Ha: FloatArray, ta: FloatArray, Hb: FloatArray, tb: FloatArray) -> FloatArray:
    """Intersection points of the lines ``Ha[k] . x = ta[k]`` and ``Hb[k] . x = tb[k]``."""
    det = Ha[:, 0] * Hb[:, 1] - Ha[:, 1] * Hb[:, 0]
    x = ta * Hb[:, 1] - Ha[:, 1] * tb
    y = Ha[:, 0] * tb - ta * Hb[:, 0]
    return np.column_stack([x, y]) / det[:, None]


def _cyclic(n: IntArray, capacity: int) -> tuple[NDArray[np.bool_], IntArray]:
    """Mask of the used slots of padded polygons, and the index of each slot's successor."""
    k = np.arange(capacity)
    return k < n[:, None], (k + 1) % np.maximum(n, 1)[:, None]


def _clip(
    P: FloatArray,
    owner: IntArray,
    n: IntArray,
    h: FloatArray,
    t: FloatArray,
    new_owner: IntArray,
    tol: float,
) -> tuple[FloatArray, IntArray, IntArray]:
    """Clip a batch of convex polygons by the half-planes ``h[b] . x <= t[b]`` (Sutherland-Hodgman).

    Polygon b is ``P[b, :n[b]]`` (CCW); ``owner[b, k]`` labels its edge k -> k+1 and the edge
    created by the cut gets ``new_owner[b]``. The capacity ``P.shape[1]`` must exceed ``n``.
    """
    valid, nxt = _cyclic(n, owner.shape[1])
    s = np.einsum("bmk,bk->bm", P, h) - t[:, None]
    s[np.abs(s) <= tol] = 0.0  # on the line: a cut there makes a zero-length edge, dropped later
    inside = s <= 0.0
    kept = valid & inside
    cut = valid & (inside != np.take_along_axis(inside, nxt, axis=1))
    a = np.divide(s, s - np.take_along_axis(s, nxt, axis=1), out=np.zeros_like(s), where=cut)
    X = P + a[..., None] * (np.take_along_axis(P, nxt[..., None], axis=1) - P)
    # Each slot emits its vertex if kept, then its crossing point if cut; a crossing that
    # leaves the half-plane starts the new edge, one that enters continues the old one.
    emitted = kept.astype(np.intp) + cut
    first = np.cumsum(emitted, axis=1) - emitted
    second = first + kept
    b = np.broadcast_to(np.arange(len(n))[:, None], kept.shape)
    out_P, out_owner = np.zeros_like(P), np.zeros_like(owner)
    out_P[b[kept], first[kept]] = P[kept]
    out_owner[b[kept], first[kept]] = owner[kept]
    out_P[b[cut], second[cut]] = X[cut]
    out_owner[b[cut], second[cut]] = np.where(inside, new_owner[:, None], owner)[cut]
    return out_P, out_owner, emitted.sum(axis=1)


def _long_edges(P: FloatArray, n: IntArray, tol: float) -> NDArray[np.bool_]:
    """Slots whose edge to the next vertex is longer than ``tol`` (the rows worth keeping)."""
    valid, nxt = _cyclic(n, P.shape[1])
    length = np.linalg.norm(np.take_along_axis(P, nxt[..., None], axis=1) - P, axis=-1)
    return valid & (length > tol)


def _bounding_box(H: FloatArray, theta: FloatArray) -> FloatArray:
    """CCW box strictly containing every vertex of ``{H x <= theta}`` if that set is bounded."""
    i, j = np.triu_indices(len(H), 1)
    # nearly parallel rows (e.g. opposite edges up to rounding) would meet far away
    ok = np.abs(H[i, 0] * H[j, 1] - H[i, 1] * H[j, 0]) > 1e-9
    i, j = i[ok], j[ok]
    pts = np.vstack([_meet(H[i], theta[i], H[j], theta[j]), theta[:, None] * H])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = float(np.max(hi - lo)) + 1.0
    (x0, y0), (x1, y1) = lo - pad, hi + pad
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


@dataclass(frozen=True, eq=False)
class Workspace:
    """Bounded convex polygon ``W = {x : H x <= theta}`` (Assumption 4, eq. 20).

    Build it with :meth:`from_vertices`, :meth:`from_halfspaces` or :meth:`square`, which
    validate their input. The fields are read-only.

    Attributes
    ----------
    H : (E, 2) ndarray
        Outward unit normals; row j supports edge j.
    theta : (E,) ndarray
        Offsets: ``W = {x : H @ x <= theta}``.
    vertices : (E, 2) ndarray
        Counter-clockwise; edge j goes from ``vertices[j]`` to ``vertices[(j + 1) % E]``.
    """

    H: FloatArray
    theta: FloatArray
    vertices: FloatArray

    def __post_init__(self) -> None:
        for name in ("H", "theta", "vertices"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        E = len(self.theta)
        if self.H.shape != (E, 2) or self.vertices.shape != (E, 2) or E < 3:
            raise ValueError(
                "Workspace needs H (E, 2), theta (E,) and vertices (E, 2) with E >= 3, got "
                f"{self.H.shape}, {self.theta.shape}, {self.vertices.shape}"
            )

    @classmethod
    def from_vertices(cls, vertices: ArrayLike) -> Workspace:
        """W as the convex hull of its corners, listed in order (CW or CCW).

        Repeated vertices (e.g. a closing copy of the first) and vertices in the middle of
        an edge are dropped. Raises ValueError for NaN/inf, fewer than 3 distinct vertices,
        collinear vertices, and non-convex or self-intersecting polygons.
        """
        what = "Workspace.from_vertices"
        V = _points(vertices, f"{what}: vertices")
        if V.ndim != 2:
            raise ValueError(f"{what}: vertices must have shape (n, 2), got {V.shape}")
        tol = EDGE_TOL * _diameter(V)
        given = len(V)
        V = V[np.linalg.norm(np.roll(V, -1, axis=0) - V, axis=1) > tol]
        if len(V) < 3:
            distinct = len(V) if len(V) or not given else 1  # all at one point: one vertex
            raise ValueError(f"{what}: W needs at least 3 distinct vertices, got {distinct}")
        area = _signed_area(V)
        if abs(area) <= tol * _diameter(V):
            raise ValueError(
                f"{what}: the polygon has zero area (collinear vertices, or a self-"
                "intersecting order such as a bow tie); W must be a convex polygon of positive area"
            )
        if area < 0:
            V = V[::-1]
        V = V[np.abs(_turn_angles(V)) > EDGE_TOL]
        turn = _turn_angles(V)
        bad = np.flatnonzero((turn <= EDGE_TOL) | (turn >= np.pi - EDGE_TOL))
        if bad.size or abs(turn.sum() - 2 * np.pi) > 1e-6:
            where = f" at vertex {V[bad[0]].tolist()}" if bad.size else " (it self-intersects)"
            raise ValueError(
                f"{what}: W must be a convex polygon, but it is not convex{where}; list the "
                "corners of a convex polygon in order, clockwise or counter-clockwise"
            )
        return cls(*_edge_normals(V), V)

    @classmethod
    def from_halfspaces(cls, H: ArrayLike, theta: ArrayLike) -> Workspace:
        """W as ``{x : H x <= theta}`` (eq. 20); rows need not be normalised nor ordered.

        Redundant rows (including duplicates and rows touching W at a single point) are
        removed and the rest are sorted counter-clockwise. Raises ValueError for NaN/inf,
        zero rows, and sets that are empty, unbounded or without interior.
        """
        what = "Workspace.from_halfspaces"
        H, theta = _floats(H, f"{what}: H"), _floats(theta, f"{what}: theta")
        if H.ndim != 2 or H.shape[1] != 2 or theta.shape != (len(H),):
            raise ValueError(
                f"{what}: H must have shape (E, 2) and theta shape (E,), got {H.shape} "
                f"and {theta.shape}"
            )
        if len(H) < 3:
            raise ValueError(
                f"{what}: {len(H)} half-planes are unbounded; a bounded polygon W needs at "
                "least 3 rows"
            )
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(theta))):
            raise ValueError(f"{what}: H and theta must be finite (no NaN or inf)")
        norms = np.linalg.norm(H, axis=1)
        if np.any(norms == 0):
            raise ValueError(f"{what}: rows {np.flatnonzero(norms == 0).tolist()} of H are zero")
        H, theta = H / norms[:, None], theta / norms
        E = len(H)
        P = np.zeros((1, E + 4, 2))
        P[0, :4] = _bounding_box(H, theta)
        owner, n = np.full((1, E + 4), -1), np.array([4])
        for j in range(E):
            P, owner, n = _clip(P, owner, n, H[j : j + 1], theta[j : j + 1], np.array([j]), 0.0)
        if n[0] == 0:
            raise ValueError(f"{what}: the half-planes H x <= theta have an empty intersection")
        rows = owner[_long_edges(P, n, EDGE_TOL * _diameter(P[0, : n[0]]))]
        if np.any(rows < 0):
            raise ValueError(
                f"{what}: H x <= theta is unbounded; W must be a bounded polygon (the normals "
                "H must not all lie in one half-plane)"
            )
        if len(rows) < 3:
            raise ValueError(f"{what}: H x <= theta has an empty interior (a segment or point)")
        H, theta = H[rows], theta[rows]
        # vertex k starts edge k: the meet of rows k-1 and k, exact whatever the box size
        return cls(H, theta, _meet(np.roll(H, 1, axis=0), np.roll(theta, 1), H, theta))

    @classmethod
    def square(cls, side: float = 20.0, center: ArrayLike = (0.0, 0.0)) -> Workspace:
        """Axis-aligned square of side ``side`` centred at ``center`` (the paper's W, V-A)."""
        if not (is_real(side) and np.isfinite(side) and side > 0):
            raise ValueError(f"Workspace.square: side must be positive and finite, got {side!r}")
        c = _points(center, "Workspace.square: center").reshape(2)
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
        return cls.from_vertices(c + 0.5 * side * corners)

    @property
    def area(self) -> float:
        """Area of W."""
        return _signed_area(self.vertices)

    @property
    def diameter(self) -> float:
        """Largest distance between two points of W, the length scale of the tolerances."""
        return _diameter(self.vertices)

    def contains(self, points: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
        """Whether each point of ``points`` (..., 2) satisfies ``H x <= theta + tol``."""
        p = _points(points, "Workspace.contains: points")
        return self.contains_finite(p, tol)

    def contains_finite(self, points: FloatArray, tol: float = 0.0) -> NDArray[np.bool_]:
        """:meth:`contains` without its checks, for a caller whose ``points`` are known to be
        a finite float array (..., 2), such as the simulator's states every sample."""
        return (points @ self.H.T <= self.theta + tol).all(axis=-1)

    def closest_point(self, points: ArrayLike) -> FloatArray:
        """Euclidean projection of ``points`` (..., 2) onto W: ``c_ref`` of Section IV-C.

        Points inside W are returned unchanged; the others go to the nearest point of the
        nearest edge.
        """
        p = _points(points, "Workspace.closest_point: points")
        flat = p.reshape(-1, 2)
        inside = self.contains(flat, tol=0.0)
        if inside.all():
            return p.copy()
        a = self.vertices
        e = np.roll(a, -1, axis=0) - a
        s = np.clip(np.einsum("pek,ek->pe", flat[:, None] - a, e) / np.sum(e * e, axis=1), 0, 1)
        proj = a + s[..., None] * e
        nearest = np.argmin(np.linalg.norm(flat[:, None] - proj, axis=-1), axis=1)
        on_border = proj[np.arange(len(flat)), nearest]
        return np.where(inside[:, None], flat, on_border).reshape(p.shape)


def _too_many_edges(what: str, edges: int, limit: int) -> str:
    return (
        f"{what} has {edges} edges but the generated solver allows at most {limit}; run "
        f"`uavmpc-codegen --max-workspace-edges {edges}` first"
    )


@dataclass(frozen=True, eq=False)
class _Segment:
    """W between two keyframes: ``W(s) = {x : H x <= (1 - s) a + s b}``, ``0 <= s <= 1``.

    Attributes
    ----------
    H : (E, 2) ndarray
        The edge normals of both keyframes, counter-clockwise from the first keyframe's row 0
        (so that its rows keep their order); a normal of the second within ``ANGLE_TOL`` of
        one of the first is left out.
    a, b : (E,) ndarray
        Support values of the two keyframes along ``H``.
    A, B : (E, 2) ndarray
        Vertices of ``W(0)`` and ``W(1)`` as written (vertex k starts edge k, repeated
        vertices included); ``W(s)`` has the vertices ``(1 - s) A + s B``.
    """

    H: FloatArray
    a: FloatArray
    b: FloatArray
    A: FloatArray
    B: FloatArray

    @classmethod
    def between(cls, W0: Workspace, W1: Workspace) -> _Segment:
        (x0, y0), (x1, y1) = W0.H.T[:, :, None], W1.H.T[:, None, :]
        angle = np.arctan2(x0 * y1 - y0 * x1, x0 * x1 + y0 * y1)  # (E0, E1), from W0's to W1's
        H = np.vstack([W0.H, W1.H[np.all(np.abs(angle) > ANGLE_TOL, axis=0)]])
        order = np.argsort(np.arctan2(H[:, 1], H[:, 0]))
        H = H[np.roll(order, -int(np.flatnonzero(order == 0)[0]))]  # W0's rows first, in order
        a, b = np.max(W0.vertices @ H.T, axis=0), np.max(W1.vertices @ H.T, axis=0)
        Hp = np.roll(H, 1, axis=0)
        return cls(H, a, b, _meet(Hp, np.roll(a, 1), H, a), _meet(Hp, np.roll(b, 1), H, b))

    def at(self, s: float) -> Workspace:
        """``W(s)`` for ``0 < s < 1``, without its edges shorter than ``EDGE_TOL * L`` and,
        while a vertex turns by ``EDGE_TOL`` or less, the shorter edge at it (near a keyframe
        an edge of the other is ``s l`` long, and rounding can turn it the wrong way)."""
        theta = (1 - s) * self.a + s * self.b
        V = (1 - s) * self.A + s * self.B
        keep = np.linalg.norm(np.roll(V, -1, axis=0) - V, axis=1) > EDGE_TOL * _diameter(V)
        H, theta, V = self.H[keep], theta[keep], V[keep]
        while len(V) > 3 and np.any(flat := _turn_angles(V) <= EDGE_TOL):
            k = int(np.flatnonzero(flat)[0])  # between edges k - 1 and k: drop the shorter
            length = np.linalg.norm(np.roll(V, -1, axis=0) - V, axis=1)
            k = k if length[k] <= length[k - 1] else (k - 1) % len(V)
            H, theta, V = (np.delete(x, k, axis=0) for x in (H, theta, V))
        return Workspace(H, theta, V)


@dataclass(frozen=True, eq=False)
class WorkspaceSchedule:
    """Time-varying workspace W(t) from keyframes ``(t_k, W_k)`` (the paper's conclusion).

    W is ``W_0`` up to ``t_0`` and the last keyframe's polygon from its time on; a constant
    workspace is a schedule of one keyframe. Between two keyframes, with
    ``s = (t - t_k) / (t_{k+1} - t_k)``, W(t) is the Minkowski combination

        ``W(t) = (1 - s) W_k + s W_{k+1} = {(1 - s) p + s q : p in W_k, q in W_{k+1}}``,

    whose support function is ``(1 - s) h_k + s h_{k+1}``. It is convex, bounded and of
    positive area for any two keyframes, and it moves at a constant rate:
    ``d_H(W(t), W(t')) = |s - s'| d_H(W_k, W_{k+1})`` (Hausdorff distance), so its border
    moves no faster than ``d_H(W_k, W_{k+1}) / (t_{k+1} - t_k)``. Its edge normals are
    those of both keyframes, each edge of length ``(1 - s) l + s l'`` (``l``, ``l'``: the
    keyframes' edges with that normal, 0 if none), so it has the same rows H at every
    ``0 < s < 1``, with the offsets ``(1 - s) h_k(H) + s h_{k+1}(H)``, and its vertices
    (the meets of consecutive rows) move linearly from those of ``W_k`` to those of
    ``W_{k+1}``. Keyframes with the same edge normals (a square shrinking, a hexagon moving
    and scaling) thus keep their normals and interpolate their offsets ``theta``. Of the
    alternatives, interpolating corresponding vertices of two convex polygons can lose
    convexity (a square and the same square listed from its opposite corner collapse to a
    point at s = 1/2; other pairs cross over), and interpolating ``theta`` with shared
    normals, which this scheme is for such keyframes, can neither turn W nor change its
    shape.

    A normal of ``W_{k+1}`` within ``ANGLE_TOL`` of one of ``W_k`` (rounded coordinates) is
    taken as that one: W(t) is then the Minkowski combination cut by fewer of its supporting
    lines, which exceeds it by at most ``ANGLE_TOL * L``, ``L`` the diameter, and ends that
    much away from ``W_{k+1}`` (reached exactly at ``t_{k+1}``).

    Parameters
    ----------
    keyframes : sequence of (float, Workspace)
        At least one; times finite and strictly increasing [s].
    max_edges : int
        The most edges any W(t) may have: ``max_workspace_edges`` of the generated solver.
        Between two keyframes W(t) has as many edges as they have edge directions in all.

    Raises
    ------
    ValueError
        Malformed keyframes, or a W(t) with more than ``max_edges`` edges (the message
        names ``uavmpc-codegen --max-workspace-edges``).
    """

    keyframes: tuple[tuple[float, Workspace], ...]
    max_edges: int = MpcDesign.max_workspace_edges
    _segments: tuple[_Segment, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        what = "WorkspaceSchedule"
        frames = tuple(self.keyframes)
        if not frames:
            raise ValueError(f"{what}: needs at least one (time, Workspace) keyframe")
        for k, frame in enumerate(frames):
            if not (
                isinstance(frame, tuple | list)
                and len(frame) == 2
                and isinstance(frame[0], numbers.Real)
                and not isinstance(frame[0], bool)
                and isinstance(frame[1], Workspace)
            ):
                raise ValueError(
                    f"{what}: keyframe {k} must be a (time, Workspace) pair, got {frame!r}"
                )
        frames = tuple((float(t), W) for t, W in frames)
        times = np.array([t for t, _ in frames])
        if not np.all(np.isfinite(times)):
            raise ValueError(f"{what}: keyframe times must be finite, got {times.tolist()}")
        if np.any(np.diff(times) <= 0):
            raise ValueError(f"{what}: keyframe times must increase strictly, got {times.tolist()}")
        if not (isinstance(self.max_edges, int) and self.max_edges >= 3):
            raise ValueError(f"{what}: max_edges must be an integer >= 3, got {self.max_edges!r}")
        for t, W in frames:
            if len(W.theta) > self.max_edges:
                name = "W" if len(frames) == 1 else f"the keyframe at t = {t:g}"
                raise ValueError(f"{what}: {_too_many_edges(name, len(W.theta), self.max_edges)}")
        segments = []
        for (t0, W0), (t1, W1) in pairwise(frames):
            seg = _Segment.between(W0, W1)
            if len(seg.H) > self.max_edges:
                name = f"W(t) between the keyframes at t = {t0:g} and {t1:g} (the normals of both)"
                raise ValueError(
                    f"{what}: {_too_many_edges(name, len(seg.H), self.max_edges)}, or give the "
                    "keyframes the same edge normals"
                )
            segments.append(seg)
        object.__setattr__(self, "keyframes", frames)
        object.__setattr__(self, "_segments", tuple(segments))

    @property
    def times(self) -> tuple[float, ...]:
        """Keyframe times [s]."""
        return tuple(t for t, _ in self.keyframes)

    def at(self, t: float) -> Workspace:
        """W(t). At or outside the keyframe times it is the keyframe's own object (so ``is``
        tells that W did not change), between them a new Workspace."""
        if not np.isfinite(t):
            raise ValueError(f"WorkspaceSchedule.at: t must be finite, got {t}")
        times = self.times
        k = bisect_right(times, t)  # times[k - 1] <= t < times[k]
        if k == 0:
            return self.keyframes[0][1]
        if k == len(times) or times[k - 1] == t:
            return self.keyframes[k - 1][1]
        return self._segments[k - 1].at((t - times[k - 1]) / (times[k] - times[k - 1]))

    def envelope(self, start: float) -> Workspace:
        """Convex hull of all W(t) with ``t >= start``.

        The vertices of W(t) move linearly between two keyframes, so the hull over a
        segment is the hull of its end polygons.
        """
        times = self.times
        if start >= times[-1] or len(times) == 1:
            return self.keyframes[-1][1]
        pts = [self.keyframes[-1][1].vertices]
        for (t0, t1), seg in zip(pairwise(times), self._segments, strict=True):
            if t1 > start:
                s = max(0.0, (start - t0) / (t1 - t0))
                pts += [(1 - s) * seg.A + s * seg.B, seg.B]
        P = np.vstack(pts)
        return Workspace.from_vertices(P[ConvexHull(P).vertices])
