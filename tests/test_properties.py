"""Property-based tests (hypothesis) of the geometry, the Chebyshev LP (21) and the MPC QP (23).

Random convex workspaces (convex hulls of random points, or regular polygons, 3..8 edges,
5..100 m across, rotated and translated anywhere in [-100, 100]^2) hold random swarms of
2..40 agents (uniform, clustered down to 1e-5 L apart, on a lattice, on corners and edges);
random bounded polygons with redundant and padding rows feed the LP; random QP instances of
the four uses of the solver come from the Voronoi cells of such swarms. Every property is
checked against an independent reference where one exists (HiGHS for the LP, PIQP for the
QP). The runs are deterministic (``derandomize=True``) and use no example database.
"""

from __future__ import annotations

import os

import numpy as np
import piqp
import pytest
from hypothesis import HealthCheck, Phase, assume, example, given, settings
from hypothesis import strategies as st
from reference import assert_matches, max_violation, objective, piqp_problem, solve_piqp
from scipy.optimize import linprog, nnls
from scipy.spatial import ConvexHull, QhullError

from uavmpc import (
    LpStatus,
    MpcSolver,
    QpStatus,
    chebyshev_center,
    load_library,
    solve_chebyshev,
)
from uavmpc.geometry import COINCIDENT_TOL, EDGE_TOL, Workspace
from uavmpc.voronoi import barycenter_target, contract_cell, neighbours, voronoi_cells

#: point tolerance of the geometry checks, relative to the diameter L of W
GEO_TOL = 1e-9
#: the swarms' minimum separation, relative to L (10 x the documented coincidence limit)
MIN_SEPARATION = 10 * COINCIDENT_TOL
#: HiGHS at tight tolerances, as in test_chebyshev_lp.py
HIGHS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
FREE = (None, None)


#: multiplies every example count: 1 keeps the file near a minute on one core; `.ci/run`
#: runs it again at 5 (the QP properties then see 500 examples each); 20 for a nightly run
SCALE = float(os.environ.get("UAVMPC_HYPOTHESIS_SCALE", "1"))


def _settings(n: int) -> settings:
    return settings(
        max_examples=max(1, round(n * SCALE)),
        deadline=None,
        derandomize=True,
        database=None,
        phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink],
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


# --- strategies ------------------------------------------------------------------------------

unit = st.floats(0.0, 1.0)
angles = st.floats(0.0, 2.0 * np.pi)


def _rotation(phi: float) -> np.ndarray:
    return np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])


def _diameter(V: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(V[:, None] - V[None], axis=-1)))


@st.composite
def convex_vertices(draw, max_edges: int = 8) -> np.ndarray:
    """CCW vertices of a convex polygon of diameter 1 centred near 0, with 3..max_edges
    corners: a regular polygon, or the hull of 3..max_edges random points."""
    if draw(st.booleans()):
        k = draw(st.integers(3, max_edges))
        a = 2.0 * np.pi * np.arange(k) / k
        V = np.column_stack([np.cos(a), np.sin(a)])
    else:
        pts = np.array(
            draw(st.lists(st.tuples(unit, unit), min_size=3, max_size=max_edges)), dtype=float
        )
        try:
            hull = ConvexHull(pts)
        except QhullError:  # collinear or coincident points
            assume(False)
        V = pts[hull.vertices]  # counter-clockwise
        # keep W a polygon that a user would call one: no needle (area >= 1 % of L^2)
        assume(_diameter(V) > 1e-3 and hull.volume >= 0.01 * _diameter(V) ** 2)
    V = V - V.mean(axis=0)
    return V / _diameter(V)


@st.composite
def workspaces(draw, max_edges: int = 8) -> Workspace:
    """A convex workspace with 3..max_edges edges, 5..100 m across, rotated and translated."""
    V = draw(convex_vertices(max_edges))
    size = draw(st.floats(5.0, 100.0))
    offset = np.array(draw(st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0))))
    return Workspace.from_vertices(offset + size * V @ _rotation(draw(angles)).T)


def _ray_length(W: Workspace, origin: np.ndarray, d: np.ndarray) -> float:
    """Distance from ``origin`` (inside W) to the border of W along the unit vector ``d``."""
    hd = W.H @ d
    out = hd > 1e-12  # rows the ray leaves through (W is bounded: there is one)
    return float(np.min((W.theta - W.H @ origin)[out] / hd[out]))


def _polar_point(W: Workspace, r: float, phi: float, origin: np.ndarray) -> np.ndarray:
    """``origin + r * rho(phi) * d(phi)``: r = 0 the origin, r = 1 the border of W."""
    d = np.array([np.cos(phi), np.sin(phi)])
    return origin + r * _ray_length(W, origin, d) * d


@st.composite
def swarms(draw, W: Workspace, min_size: int = 2, max_size: int = 40) -> np.ndarray:
    """2..40 agents in W, pairwise at least ``MIN_SEPARATION * L`` apart.

    Kinds: points anywhere in W (interior, on edges and on corners), clusters around
    them down to ~MIN_SEPARATION apart, or a rotated lattice (cocircular quadruples)."""
    L = W.diameter
    c = W.vertices.mean(axis=0)
    kind = draw(st.sampled_from(["scattered", "clustered", "lattice"]))
    if kind == "lattice":
        spacing = draw(st.floats(0.03, 0.5)) * L
        R = _rotation(draw(angles))
        shift = np.array(draw(st.tuples(unit, unit))) * spacing
        g = np.arange(-int(L / spacing) - 1, int(L / spacing) + 2)
        grid = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2) * spacing
        pts = c + (grid + shift) @ R.T
        pts = pts[W.contains(pts, tol=0.0)]
        assume(len(pts) >= min_size)
        pts = pts[:max_size]
    else:
        point = st.one_of(
            st.tuples(unit, angles).map(lambda ra: _polar_point(W, ra[0], ra[1], c)),
            st.integers(0, len(W.theta) - 1).map(lambda k: W.vertices[k]),
        )
        pts = np.array(
            draw(st.lists(point, min_size=1 if kind == "clustered" else 2, max_size=max_size))
        )
        if kind == "clustered":
            m = draw(st.integers(min_size, max_size))
            near = []
            for _ in range(m - len(pts)):
                j = draw(st.integers(0, len(pts) - 1))
                dist = 10.0 ** draw(st.floats(np.log10(2 * MIN_SEPARATION), -1.0)) * L
                phi = draw(angles)
                near.append(pts[j] + dist * np.array([np.cos(phi), np.sin(phi)]))
            if near:
                near = np.array(near)
                pts = np.vstack([pts, near[W.contains(near, tol=0.0)]])
    kept: list[np.ndarray] = []
    for p in pts:
        if all(np.linalg.norm(p - q) >= MIN_SEPARATION * L for q in kept):
            kept.append(p)
    assume(len(kept) >= min_size)
    return np.array(kept[:max_size])


@st.composite
def tessellations(draw):
    """``(W, positions, cells)`` of a random swarm in a random workspace."""
    W = draw(workspaces())
    x = draw(swarms(W))
    return W, x, voronoi_cells(x, W)


# --- geometry ----------------------------------------------------------------------------------


def _polygon_area(V: np.ndarray) -> float:
    x, y = V[:, 0], V[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


@_settings(300)
@given(tessellations())
def test_cells_partition_the_workspace(case) -> None:
    """The cells cover W exactly once (eq. 18): their areas add up to W's area and no cell
    has a vertex strictly inside another, so no point of W is claimed by two agents."""
    W, x, cells = case
    L = W.diameter
    areas = np.array([_polygon_area(c.vertices) for c in cells])
    assert np.all(areas > 0)
    assert abs(areas.sum() - W.area) <= GEO_TOL * W.area
    owner = np.concatenate([np.full(len(c.theta), i) for i, c in enumerate(cells)])
    V = np.vstack([c.vertices for c in cells])
    assert np.all(V @ W.H.T <= W.theta + GEO_TOL * L), "a cell sticks out of W"
    for j, cell in enumerate(cells):
        depth = np.max(V @ cell.H.T - cell.theta, axis=1)  # < 0: strictly inside cell j
        inside = (depth < -GEO_TOL * L) & (owner != j)
        assert not inside.any(), f"vertices of cells {np.unique(owner[inside])} inside cell {j}"


@_settings(300)
@given(tessellations())
def test_each_agent_owns_its_cell(case) -> None:
    """Agent i lies in V_i, and every point of V_i is at least as close to x_i as to any
    other agent (eq. 19): the cell is the agent's Voronoi region, not just a region around it."""
    W, x, cells = case
    L = W.diameter
    for i, cell in enumerate(cells):
        assert np.all(cell.H @ x[i] <= cell.theta + GEO_TOL * L), f"agent {i} outside V_{i}"
        d = np.linalg.norm(cell.vertices[:, None] - x[None], axis=-1)
        assert np.all(d[:, i] <= d.min(axis=1) + GEO_TOL * L), f"V_{i} reaches past a bisector"


def _corner_sine(cell, k: int) -> float:
    """|sin| of the angle between the two rows of ``cell`` meeting at its vertex k."""
    a, b = cell.H[k - 1], cell.H[k]
    return abs(float(a[0] * b[1] - a[1] * b[0]))


@_settings(300)
@given(tessellations())
def test_neighbour_relation_is_symmetric(case) -> None:
    """Definition 1 is symmetric: j is a neighbour of i exactly when i is one of j, both
    sides see the same shared edge, and neighbours() reports the cell's contiguous agents."""
    W, x, cells = case
    L = W.diameter
    for i, cell in enumerate(cells):
        nb = neighbours(cells, i)
        np.testing.assert_array_equal(nb.agents, cell.neighbours)
        assert i not in nb.agents
        for row, j in enumerate(cell.face_owner):
            if j < 0:
                continue
            back = np.flatnonzero(cells[j].face_owner == i)
            assert back.size == 1, f"{j} is a neighbour of {i} but not the other way round"
            k, b, kj = len(cell.theta), back[0], len(cells[j].theta)
            mine = cell.vertices[[row, (row + 1) % k]]
            theirs = cells[j].vertices[[(b + 1) % kj, b]]
            # a vertex snapped onto a line (within EDGE_TOL * L) slides along the other row
            # by up to that over the sine of their angle: two nearly parallel bisectors
            sines = np.minimum(
                [_corner_sine(cell, row), _corner_sine(cell, (row + 1) % k)],
                [_corner_sine(cells[j], (b + 1) % kj), _corner_sine(cells[j], b)],
            )
            gap = np.linalg.norm(mine - theirs, axis=1)
            assert np.all(gap <= GEO_TOL * L / np.minimum(sines, 1.0)), (gap, sines)


@_settings(300)
@given(tessellations())
def test_every_cell_row_supports_an_edge(case) -> None:
    """No redundant rows: row j of a cell carries its edge j (both ends on the line, length
    above EDGE_TOL * L), all vertices satisfy all rows, and each row has its own owner, so
    the LP and the terminal constraint only see real faces."""
    W, x, cells = case
    L = W.diameter
    for i, cell in enumerate(cells):
        k = len(cell.theta)
        assert k >= 3 and cell.H.shape == cell.vertices.shape == (k, 2)
        np.testing.assert_allclose(np.linalg.norm(cell.H, axis=1), 1.0, rtol=0, atol=1e-12)
        v0, v1 = cell.vertices, np.roll(cell.vertices, -1, axis=0)
        for v in (v0, v1):
            gap = np.einsum("ij,ij->i", cell.H, v) - cell.theta
            assert np.all(np.abs(gap) <= GEO_TOL * L), f"cell {i}: an edge is off its row"
        assert np.all(np.linalg.norm(v1 - v0, axis=1) > EDGE_TOL * L), f"cell {i}: empty edge"
        assert np.all(v0 @ cell.H.T <= cell.theta + GEO_TOL * L), f"cell {i}: not convex"
        assert len(set(cell.face_owner.tolist())) == k, f"cell {i}: a face appears twice"


@_settings(200)
@given(tessellations(), st.floats(0.0, 1.0, exclude_max=True), st.data())
def test_contract_cell_scales_about_the_center(case, lam: float, data) -> None:
    """contract_cell(H, theta, c, lam) describes c + lam (V - c): the image of every vertex
    lies on its two rows and inside all of them, for any center c in the cell."""
    W, x, cells = case
    L = W.diameter
    i = data.draw(st.integers(0, len(cells) - 1), label="agent")
    cell = cells[i]
    if data.draw(st.booleans(), label="chebyshev center"):
        c = chebyshev_center(cell.H, cell.theta)[0] if len(cell.theta) <= 16 else x[i]
    else:
        w = np.array(
            data.draw(
                st.lists(unit, min_size=len(cell.theta), max_size=len(cell.theta)), label="weights"
            )
        )
        c = (w + 1e-3) @ cell.vertices / (w + 1e-3).sum()
    H, theta_lam = contract_cell(cell.H, cell.theta, c, lam)
    np.testing.assert_array_equal(H, cell.H)
    image = c + lam * (cell.vertices - c)
    k = len(cell.theta)
    for v in (image, np.roll(image, -1, axis=0)):
        gap = np.einsum("ij,ij->i", H, v) - theta_lam
        assert np.all(np.abs(gap) <= GEO_TOL * L)
    assert np.all(image @ H.T <= theta_lam + GEO_TOL * L)
    assert k == len(theta_lam)


# --- the Chebyshev LP (21) ---------------------------------------------------------------------

LP_MAX_ROWS = 16


@st.composite
def lp_polygons(draw):
    """``(H, theta, size)``: a bounded polygon of diameter ``size`` as H w <= theta with rows
    scaled by 1e-3..1e3, possibly redundant rows (scaled duplicates, parallel faces moved
    out), padding rows (h = 0 with theta in {+inf, 0, 1}, or theta = +inf) and shuffled."""
    kind = draw(st.sampled_from(["convex", "sliver", "rectangle"]))
    if kind == "convex":
        V = draw(convex_vertices(max_edges=12))
    else:
        thin = 10.0 ** draw(st.floats(-3.0, 0.0))
        V = (
            np.array([[0.0, 0.0], [1.0, 0.0], [1.0, thin], [0.0, thin]])
            if kind == "rectangle"
            else np.array([[0.0, 0.0], [1.0, 0.0], [draw(unit), thin]])
        )
    size = 10.0 ** draw(st.floats(-1.0, 2.0))
    offset = np.array(draw(st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0))))
    V = offset + size * (V / _diameter(V)) @ _rotation(draw(angles)).T
    e = np.roll(V, -1, axis=0) - V
    H = np.column_stack([e[:, 1], -e[:, 0]])  # outward, not normalised
    theta = np.einsum("ij,ij->i", H, V)
    k = len(theta)
    rows_H, rows_theta = list(H), list(theta)
    n_extra = draw(st.integers(0, LP_MAX_ROWS - k))
    for _ in range(n_extra):
        extra = draw(st.sampled_from(["duplicate", "outward", "zero", "inf"]))
        j = draw(st.integers(0, k - 1))
        if extra == "duplicate":
            s = 10.0 ** draw(st.floats(-2.0, 2.0))
            rows_H.append(s * H[j])
            rows_theta.append(s * theta[j])
        elif extra == "outward":
            rows_H.append(H[j])
            rows_theta.append(theta[j] + draw(unit) * size * np.linalg.norm(H[j]))
        elif extra == "zero":
            rows_H.append(np.zeros(2))
            rows_theta.append(draw(st.sampled_from([np.inf, 0.0, 1.0])))
        else:
            rows_H.append(np.array(draw(st.tuples(st.floats(-1, 1), st.floats(-1, 1)))))
            rows_theta.append(np.inf)
    scale = 10.0 ** np.array(
        draw(st.lists(st.floats(-3.0, 3.0), min_size=len(rows_theta), max_size=len(rows_theta)))
    )
    order = draw(st.permutations(range(len(rows_theta))))
    H = (np.array(rows_H) * scale[:, None])[order]
    theta = (np.array(rows_theta) * scale)[order]
    return H, theta, size


def _highs_radius(H: np.ndarray, theta: np.ndarray) -> float:
    """Chebyshev radius by HiGHS on the live rows, normalised and centred for accuracy."""
    norms = np.linalg.norm(H, axis=1)
    live = np.isfinite(theta) & (norms > 0)
    Hn, tn = H[live] / norms[live, None], theta[live] / norms[live]
    # move the origin to a point of the polygon: its rows' offsets are then O(size)
    origin = np.linalg.lstsq(Hn, tn, rcond=None)[0]
    res = linprog(
        [0.0, 0.0, -1.0],
        A_ub=np.column_stack([Hn, np.ones(len(tn))]),
        b_ub=tn - Hn @ origin,
        bounds=[FREE, FREE, (0.0, None)],
        method="highs",
        options=HIGHS,
    )
    assert res.status == 0, res.message
    return -res.fun


@_settings(800)
@given(lp_polygons())
def test_chebyshev_ball_is_inside_and_maximal(case) -> None:
    """The LP returns a ball inside the polygon (H c + |h| r <= theta to 1e-9 of its size,
    padding rows ignored) whose radius is HiGHS's to 1e-7 of its size: the contraction
    center of (23f) is inside the cell and as deep as possible, whatever the row scaling."""
    H, theta, size = case
    res = solve_chebyshev(H, theta)
    assert res.status == LpStatus.OPTIMAL, res
    c, r = res.center, res.radius
    norms = np.linalg.norm(H, axis=1)
    live = np.isfinite(theta) & (norms > 0)
    excess = (H[live] @ c + norms[live] * r - theta[live]) / norms[live]
    assert r >= 0 and np.all(excess <= 1e-9 * size), f"ball sticks out by {excess.max()}"
    assert abs(r - _highs_radius(H, theta)) <= 1e-7 * size
    center, radius = chebyshev_center(H, theta)
    np.testing.assert_array_equal(center, c)
    assert radius == r


# --- the MPC QP (23) ---------------------------------------------------------------------------

USES = ("deploy", "barycenter", "faulty", "incoming")


#: the design of the packaged solver (horizon, bounds, row limits)
DESIGN = load_library().design


@pytest.fixture(scope="module")
def solver() -> MpcSolver:
    return MpcSolver()


def _outside_point(draw, W: Workspace) -> np.ndarray:
    """A point outside W, from just past its border to two diameters away."""
    c = W.vertices.mean(axis=0)
    phi = draw(angles)
    d = np.array([np.cos(phi), np.sin(phi)])
    rho = _ray_length(W, c, d)
    return c + (rho + 10.0 ** draw(st.floats(-2.0, np.log10(2.0))) * W.diameter) * d


@st.composite
def qp_instances(draw, design=DESIGN):
    """``(use, x0, x_obj, kwargs)`` for ``MpcSolver.solve``, as the controllers build them.

    deploy: an agent of a random swarm at its position, target the Chebyshev center of its
    Voronoi cell, with that cell and W; barycenter: the same with the weighted barycenter
    of IV-B (another agent leaving towards a point outside W) or any point of W as target;
    faulty: one or two rotors at 20..100 % effectiveness, bounds input_bound / eta, target
    outside W, no cell nor W; incoming: outside W, target its closest point of W, no cell
    nor W. Angles and speeds are drawn up to 1.5 x their bounds (near and beyond them)."""
    use = draw(st.sampled_from(USES))
    W = draw(workspaces(max_edges=design.max_workspace_edges))
    u_max = design.input_bound
    kwargs: dict = {"lam": draw(st.floats(0.0, 0.95))}
    eta = np.ones(4)
    x_obj = np.zeros(12)
    if use in ("deploy", "barycenter"):
        x = draw(swarms(W))
        i = draw(st.integers(0, len(x) - 1))
        cell = voronoi_cells(x, W)[i]
        assume(len(cell.theta) <= design.max_faces)
        center, _ = chebyshev_center(cell.H, cell.theta)
        position = x[i]
        kwargs.update(cell=(cell.H, cell.theta), cell_center=center, workspace=(W.H, W.theta))
        if use == "deploy":
            target = center
        elif draw(st.booleans()) and len(x) > 1:
            j = draw(st.integers(0, len(x) - 2))
            j += j >= i
            target = barycenter_target(i, x, cell, x[j], _outside_point(draw, W), j)
        else:
            target = _polar_point(W, draw(unit), draw(angles), W.vertices.mean(axis=0))
    elif use == "faulty":
        position = _polar_point(W, draw(unit), draw(angles), W.vertices.mean(axis=0))
        target = _outside_point(draw, W)
        for rotor in draw(st.lists(st.integers(0, 3), min_size=1, max_size=2, unique=True)):
            eta[rotor] = draw(st.floats(0.2, 1.0))
        kwargs.update(effectiveness=eta, u_bounds=(-u_max / eta, u_max / eta))
    else:
        position = _outside_point(draw, W)
        target = W.closest_point(position)
    wild = draw(st.sampled_from([0.0, 0.5, 0.95, 1.0, 1.2, 1.5]))
    b = np.asarray(design.state_bounds)
    x0 = np.zeros(12)
    x0[:2] = position
    x0[2] = draw(st.floats(-0.2, 0.2))
    x0[3:9] = wild * b * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6)))
    x0[9:12] = np.array([2.0, 2.0, 0.05]) * np.array(
        draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3))
    )
    kwargs["u_prev"] = (
        u_max / eta * np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)))
    )
    x_obj[:2] = target
    return use, x0, x_obj, kwargs


def _reference(qp):
    """``(status, x)`` of PIQP as in reference.solve_piqp. Where it stalls (terminal set
    shrunk to a point, lam = 0: no interior) it gets a larger iteration limit at the same
    tolerances, and if it still stalls HiGHS decides feasibility with the simplex method:
    ``(PIQP_PRIMAL_INFEASIBLE, None)`` or ``(PIQP_SOLVED, None)``, where None means "no
    reference point: certify the solution by its KKT conditions"."""
    status, x, _ = solve_piqp(qp)
    if status != piqp.PIQP_MAX_ITER_REACHED:
        return status, x
    ref = piqp.SparseSolver()
    ref.settings.eps_abs = ref.settings.eps_rel = 1e-9
    ref.settings.max_iter = 20000
    ref.settings.preconditioner_iter = 20
    ref.settings.preconditioner_scale_cost = True
    ref.setup(**piqp_problem(qp))
    status = ref.solve()
    if status != piqp.PIQP_MAX_ITER_REACHED:
        return status, np.array(ref.result.x)
    A = qp.A.toarray()
    upper, lower = np.isfinite(qp.u), np.isfinite(qp.l)
    lp = linprog(
        np.zeros(A.shape[1]),
        A_ub=np.vstack([A[upper], -A[lower]]),
        b_ub=np.concatenate([qp.u[upper], -qp.l[lower]]),
        bounds=[FREE] * A.shape[1],
        method="highs",
        options=HIGHS,
    )
    assert lp.status in (0, 2), f"HiGHS cannot decide feasibility either: {lp.message}"
    return (piqp.PIQP_SOLVED if lp.status == 0 else piqp.PIQP_PRIMAL_INFEASIBLE), None


def _kkt_residual(qp, z: np.ndarray, active_tol: float = 1e-9) -> float:
    """Largest componentwise residual of stationarity at ``z``, ``|P z + q + A_act' lam|``
    over ``max(1, |P| |z| + |q| + |A_act|' lam)`` (the floor: a gradient of 1 moves the cost,
    O(1..100), by 1e-2 over the whole input range), with the best multipliers ``lam >= 0``
    of the rows active at ``z`` (NNLS). Feasible ``z`` with a residual ~1e-12 is the
    optimum; moving the inputs by 1e-9 raises it to ~1e-7."""
    A, P = qp.A.toarray(), qp.P.toarray()
    Az, g = A @ z, P @ z + qp.q
    upper = np.isfinite(qp.u) & (np.abs(Az - qp.u) <= active_tol * (1 + np.abs(qp.u)))
    lower = np.isfinite(qp.l) & (np.abs(Az - qp.l) <= active_tol * (1 + np.abs(qp.l)))
    M = np.vstack([A[upper], -A[lower]]).T
    lam = nnls(M, -g, maxiter=50 * M.shape[1])[0] if M.shape[1] else np.zeros(0)
    scale = np.abs(P) @ np.abs(z) + np.abs(qp.q) + np.abs(M) @ lam
    return float(np.max(np.abs(g + M @ lam) / np.maximum(scale, 1.0)))


def _assert_solves(qp, z: np.ndarray, ref: np.ndarray, what: str) -> None:
    """``z`` is feasible for ``qp`` to 1e-8 and optimal: reference.assert_matches against
    PIQP, except where PIQP stopped short of the optimum (its relative tolerance against
    a gradient of ~1e6, the slack price): if ``z`` is feasible and strictly better than
    PIQP's point, or there is no reference point, the KKT conditions at ``z`` certify it
    instead (see _kkt_residual)."""
    if ref is None or (objective(qp, z) < objective(qp, ref) and max_violation(qp, z) <= 1e-8):
        assert max_violation(qp, z) <= 1e-8, f"{what}: infeasible by {max_violation(qp, z)}"
        assert _kkt_residual(qp, z) <= 1e-8, f"{what}: not a KKT point ({_kkt_residual(qp, z)})"
        return
    assert_matches(qp, z, ref, what)


def _solution_vector(sol, kwargs: dict) -> np.ndarray:
    """The condensed QP's variables ``[eta * u_tilde, s]`` of a solution."""
    eta = kwargs.get("effectiveness", np.ones(4))
    return np.concatenate([(sol.inputs * eta).ravel(), sol.slacks])


#: a previous solve, or none: every property also holds after any warm start
previous_solves = st.none() | st.tuples(qp_instances(), st.booleans())


def _warm_up(solver: MpcSolver, previous) -> None:
    """Start from a cold solver, then solve the previous instance (soft or hard) if any, as
    in a control loop."""
    solver.reset()
    if previous is not None:
        (_, x0, x_obj, kw), soft = previous
        solver.solve(x0, x_obj, soft=soft, **kw)


def _deploy_instance(vertices, positions, lam: float, state: dict | None = None):
    """A deploy instance of agent 0 of ``positions`` in the workspace with ``vertices``,
    with the entries ``state`` (index -> value) of x0 set."""
    W = Workspace.from_vertices(vertices)
    x = np.asarray(positions, dtype=float)
    cell = voronoi_cells(x, W)[0]
    center, _ = chebyshev_center(cell.H, cell.theta)
    x0, x_obj = np.zeros(12), np.zeros(12)
    x0[:2], x_obj[:2] = x[0], center
    for k, value in (state or {}).items():
        x0[k] = value
    kw = {"lam": lam, "cell": (cell.H, cell.theta), "cell_center": center}
    return "deploy", x0, x_obj, kw | {"workspace": (W.H, W.theta), "u_prev": np.zeros(4)}


# Regression examples found by test_hard_qp_reports_infeasibility_as_piqp (minimised by
# hand from hypothesis's examples). Each hard QP is infeasible (PIQP and HiGHS agree); the
# solver has reported all three INFEASIBLE since 46f7d10 (infeasibility from a dual ray, no
# unchecked optimum).

#: MAX_ITER (at 85c9dcd) instead of INFEASIBLE, without any polygon: at (20, 31) with roll
#: 0.27 rad and vy = -5.25 m/s, both just past their bounds (0.2618, 5), target the origin.
HARD_MAX_ITER_NO_POLYGON = (
    "incoming",
    np.array([20.0, 31.0, 0.0, 0.27, 0.0, 0.0, 0.0, -5.25, 0.0, 0.0, 0.0, 0.0]),
    np.zeros(12),
    {"u_prev": np.zeros(4)},
)
#: MAX_ITER instead of INFEASIBLE in deploy (at c8b6b9d; 85c9dcd fixed it): agent at rest
#: 17.5 m from its cell's Chebyshev center, V_lam out of reach in Np Ts = 2 s.
HARD_MAX_ITER_DEPLOY = _deploy_instance(
    [[2.0, -39.0], [33.0, 28.0], [-31.0, 19.0]], [[3.0, 20.0], [16.0, 11.0]], lam=0.0625
)
#: OPTIMAL (at 85c9dcd) with an infeasible answer in deploy (default lam = 0.9): agent on
#: the corner (0.7, 1) of W with pitch rate 0.875 rad/s. The "hard" answer had slacks
#: (1.2e-6, 3.9e-4) although they are fixed at 0, broke the input bounds by 1.2e-5 and left
#: W by ~1e-3 m.
HARD_FALSE_OPTIMAL_DEPLOY = _deploy_instance(
    [[-1.6, 1.7], [0.9, -2.6], [0.7, 1.0]], [[0.7, 1.0], [0.0, 0.0]], lam=0.9, state={10: 0.875}
)


# Regression examples found by test_soft_qp_is_feasible_and_optimal: the soft QP, always
# feasible (PIQP solves both), ends at the 200-iteration limit (MAX_ITER: no command).

#: Cold, in deploy with the default lam = 0.9: agent at (0.4, -1.1) in a pentagon of
#: radius 2.5 m, roll and pitch -0.2 rad, vx = 3 m/s and vy = -6 m/s (past the 5 m/s bound;
#: vy = -5 takes 86 iterations, -5.5 156).
SOFT_MAX_ITER_DEPLOY = _deploy_instance(
    [[2.5, 0.0], [0.8, 2.4], [-2.0, 1.5], [-2.0, -1.5], [0.8, -2.4]],
    [[0.4, -1.1], [-0.3, 0.1], [0.1, -1.3], [-1.2, -0.7], [1.4, -0.3]],
    lam=0.9,
    state={3: -0.2, 4: -0.2, 6: 3.0, 7: -6.0},
)
#: After a warm start from an unrelated solve; cold it takes 137 iterations. Agent on a
#: corner of W, 21 m from its target, with vx = -2.4 m/s and roll rate 2 rad/s; the
#: previous solve (hard or soft) is a hover-like instance at (3.4, 0) without polygons.
SOFT_MAX_ITER_AFTER_WARM_START = {
    "previous": (
        (
            "incoming",
            np.array([3.4, 0.0, 0.0, 0.0, -0.1, 0.0, -1.2, 0.0, 0.0, 0.0, 0.0, 0.0]),
            np.array([2.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            {"lam": 0.0, "u_prev": np.zeros(4)},
        ),
        False,
    ),
    "instance": (
        "barycenter",
        np.array([-27.7, 49.7, 0.0, 0.0, 0.0, 0.0, -2.4, 0.0, 0.0, 2.0, 0.0, 0.0]),
        np.array([-13.6, 25.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        {
            "lam": 0.0,
            "cell": (
                np.array([[0.66, 0.75], [-0.98, -0.22], [0.49, -0.87]]),
                np.array([18.8, 16.4, -28.4]),
            ),
            "cell_center": np.array([-16.7, 30.9]),
            "workspace": (
                np.array(
                    [
                        [0.53, -0.85],
                        [0.97, -0.23],
                        [0.85, 0.53],
                        [0.66, 0.75],
                        [-0.98, -0.22],
                        [-0.95, -0.3],
                        [-0.7, -0.72],
                    ]
                ),
                np.array([24.8, 22.9, 17.8, 18.8, 16.4, 16.3, 18.4]),
            ),
            "u_prev": np.zeros(4),
        },
    ),
}


@_settings(100)
@given(previous=previous_solves, instance=qp_instances())
@example(previous=None, instance=SOFT_MAX_ITER_DEPLOY)
@example(**SOFT_MAX_ITER_AFTER_WARM_START)
def test_soft_qp_is_feasible_and_optimal(solver: MpcSolver, previous, instance) -> None:
    """With soft constraints the solver always answers, and its answer is the QP's: feasible
    for qp_data (condensed form) to 1e-8 and optimal (PIQP, or a KKT certificate where PIQP
    is less accurate), whatever it solved before, so an agent always gets the command the
    MPC law (23) defines."""
    _warm_up(solver, previous)
    use, x0, x_obj, kw = instance
    sol = solver.solve(x0, x_obj, **kw)
    assert sol.status == QpStatus.OPTIMAL, f"{use}: {sol.status!r}"
    qp = solver.qp_data(x0, x_obj, form="condensed", **kw)
    status, ref = _reference(qp)
    assert status == piqp.PIQP_SOLVED, f"{use}: the reference failed ({status})"
    _assert_solves(qp, _solution_vector(sol, kw), ref, use)


@_settings(100)
@given(previous=previous_solves, instance=qp_instances())
@example(previous=None, instance=HARD_MAX_ITER_NO_POLYGON)
@example(previous=None, instance=HARD_MAX_ITER_DEPLOY)
@example(previous=None, instance=HARD_FALSE_OPTIMAL_DEPLOY)
def test_hard_qp_reports_infeasibility_as_piqp(solver: MpcSolver, previous, instance) -> None:
    """With soft=False the solver says INFEASIBLE exactly when PIQP proves the hard QP
    primal infeasible (and then returns no input), whatever it solved before; otherwise it
    returns the optimum. A caller that runs the hard QP relies on INFEASIBLE to tell an
    unreachable terminal set from a solver that ran out of iterations."""
    _warm_up(solver, previous)
    use, x0, x_obj, kw = instance
    sol = solver.solve(x0, x_obj, soft=False, **kw)
    qp = solver.qp_data(x0, x_obj, form="condensed", soft=False, **kw)
    status, ref = _reference(qp)
    assert status in (piqp.PIQP_SOLVED, piqp.PIQP_PRIMAL_INFEASIBLE), f"reference: {status}"
    if status == piqp.PIQP_PRIMAL_INFEASIBLE:
        assert sol.status == QpStatus.INFEASIBLE, f"{use}: {sol.status!r}, PIQP: infeasible"
        assert np.all(np.isnan(sol.u)), "a failed solve must not return an input"
    else:
        assert sol.status == QpStatus.OPTIMAL, f"{use}: {sol.status!r}, PIQP: solved"
        _assert_solves(qp, _solution_vector(sol, kw), ref, f"hard {use}")
