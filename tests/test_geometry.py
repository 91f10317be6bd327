"""Tests of uavmpc.geometry against shapely, used as a brute-force reference."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from scipy.spatial import Delaunay
from shapely.geometry import Point, Polygon
from shapely.ops import nearest_points

from uavmpc.geometry import EDGE_TOL, Workspace
from uavmpc.voronoi import barycenter_target, contract_cell, neighbours, voronoi_cells

TOL = 1e-9


def _regular(n: int, radius: float, phase: float, center=(0.0, 0.0)) -> np.ndarray:
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.asarray(center) + radius * np.column_stack([np.cos(a), np.sin(a)])


def _octagon() -> np.ndarray:
    radii = 10.0 + np.random.default_rng(7).uniform(-0.5, 0.5, 8)
    return _regular(8, 1.0, 0.1) * radii[:, None] + [3.0, -2.0]


WORKSPACES = {
    "paper_square": Workspace.square(),
    "rectangle": Workspace.from_vertices([[2, -3], [32, -3], [32, 7], [2, 7]]),
    "hexagon_cw": Workspace.from_vertices(_regular(6, 12.0, 0.3)[::-1]),
    "triangle": Workspace.from_vertices([[-10, -8], [14, -5], [1, 12]]),
    "octagon": Workspace.from_vertices(_octagon()),
    "pentagon_halfspaces": Workspace.from_halfspaces(
        [[0, -1], [1, -0.2], [0.6, 1], [-0.8, 0.9], [-1, -0.3], [1, 0]],
        [8, 9, 10, 9, 9, 50],
    ),
}


def _random_agents(W: Workspace, n: int, rng: np.random.Generator) -> np.ndarray:
    lo, hi = W.vertices.min(axis=0), W.vertices.max(axis=0)
    pts = np.empty((0, 2))
    while len(pts) < n:
        p = rng.uniform(lo, hi, (4 * n, 2))
        pts = np.vstack([pts, p[W.contains(p, tol=0.0)]])
    return pts[:n]


def _halfplane(h: np.ndarray, t: float, W: Workspace) -> Polygon:
    """A box standing for {x : h.x <= t} around W."""
    R = 4 * W.diameter
    c = W.vertices.mean(axis=0)
    p0 = c - (h @ c - t) * h
    u = np.array([-h[1], h[0]])
    return Polygon([p0 + R * u, p0 - R * u, p0 - R * u - R * h, p0 + R * u - R * h])


def _brute_cell(i: int, x: np.ndarray, W: Workspace) -> Polygon:
    """Eq. (19) literally: W cut by the bisector half-planes of ALL other agents."""
    poly = Polygon(W.vertices)
    for j in range(len(x)):
        if j != i:
            h = (x[j] - x[i]) / np.linalg.norm(x[j] - x[i])
            poly = poly.intersection(_halfplane(h, h @ (x[i] + x[j]) / 2, W))
    return poly


def _clean(poly: Polygon) -> np.ndarray:
    """Corners of a shapely polygon, without repeated or straight-angle vertices."""
    v = np.asarray(poly.exterior.coords)[:-1]
    changed = True
    while changed and len(v) > 3:
        prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
        e = nxt - prev
        w = v - prev
        off = np.abs(e[:, 0] * w[:, 1] - e[:, 1] * w[:, 0]) / np.linalg.norm(e, axis=1)
        short = np.linalg.norm(v - prev, axis=1) < TOL
        drop = np.flatnonzero(short | (off < TOL))
        changed = drop.size > 0
        v = np.delete(v, drop[:1], axis=0)
    return v


def _same_points(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> bool:
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    return len(a) == len(b) and d.min(axis=1).max() < tol and d.min(axis=0).max() < tol


def _check_cell(cell, i: int, x: np.ndarray, W: Workspace) -> None:
    k = len(cell.theta)
    assert cell.H.shape == cell.vertices.shape == (k, 2) and cell.face_owner.shape == (k,)
    np.testing.assert_allclose(np.linalg.norm(cell.H, axis=1), 1.0, atol=1e-12)
    assert Polygon(cell.vertices).exterior.is_ccw
    assert np.all(cell.H @ x[i] <= cell.theta + TOL), "agent outside its own cell"
    assert np.all(cell.vertices @ cell.H.T <= cell.theta + TOL)
    # no redundant rows: edge j, from vertex j to j+1, lies on row j and has positive length
    v0, v1 = cell.vertices, np.roll(cell.vertices, -1, axis=0)
    for v in (v0, v1):
        np.testing.assert_allclose(np.einsum("ij,ij->i", cell.H, v), cell.theta, atol=TOL)
    assert np.all(np.linalg.norm(v1 - v0, axis=1) > EDGE_TOL * W.diameter)
    assert len(set(cell.face_owner.tolist())) == k
    for row, owner in enumerate(cell.face_owner):
        if owner >= 0:
            h = (x[owner] - x[i]) / np.linalg.norm(x[owner] - x[i])
            np.testing.assert_allclose(cell.H[row], h, atol=1e-12)
            assert abs(cell.theta[row] - h @ (x[i] + x[owner]) / 2) < TOL
        else:
            np.testing.assert_allclose(cell.H[row], W.H[-owner - 1], atol=1e-12)
            assert abs(cell.theta[row] - W.theta[-owner - 1]) < TOL


def _check_tessellation(x: np.ndarray, W: Workspace) -> list:
    cells = voronoi_cells(x, W)
    assert len(cells) == len(x)
    polys = [Polygon(c.vertices) for c in cells]
    for i, cell in enumerate(cells):
        _check_cell(cell, i, x, W)
        ref = _brute_cell(i, x, W)
        assert abs(polys[i].area - ref.area) < TOL
        assert _same_points(cell.vertices, _clean(ref)), f"cell {i} vertices differ"
    # partition of W (18): areas add up and cells only share their borders
    assert abs(sum(p.area for p in polys) - W.area) < TOL * len(x)
    for i in range(len(x)):
        for j in range(i + 1, len(x)):
            # GEOS's floating overlay can fail on cells sharing an edge; snap-rounding is robust
            assert shapely.intersection(polys[i], polys[j], grid_size=1e-12).area < TOL
    # contiguity is symmetric and both cells see the same shared edge
    for i, cell in enumerate(cells):
        for row, j in enumerate(cell.face_owner):
            if j < 0:
                continue
            back = np.flatnonzero(cells[j].face_owner == i)
            assert back.size == 1, f"agent {j} does not see {i} as a neighbour"
            mine = cell.vertices[[row, (row + 1) % len(cell.theta)]]
            b = back[0]
            theirs = cells[j].vertices[[(b + 1) % len(cells[j].theta), b]]
            np.testing.assert_allclose(mine, theirs, atol=TOL)
    return cells


@pytest.mark.parametrize("name", sorted(WORKSPACES))
@pytest.mark.parametrize("n", [2, 3, 4, 7, 15, 33, 60])
def test_cells_match_brute_force(name: str, n: int) -> None:
    W = WORKSPACES[name]
    rng = np.random.default_rng(1000 * n + len(name))
    _check_tessellation(_random_agents(W, n, rng), W)


def test_agents_on_the_border_and_corners() -> None:
    W = WORKSPACES["hexagon_cw"]
    v = W.vertices
    x = np.vstack([v[:3], (v[3] + v[4]) / 2, [[0.5, -0.3], [2.0, 4.0], [-3.0, 1.0]]])
    _check_tessellation(x, W)


def test_grid_agents_cocircular() -> None:
    """A grid makes every Delaunay quadruple cocircular; diagonal cells touch at one point only."""
    W = Workspace.square(8.0)
    g = np.arange(-3.0, 4.0, 2.0)
    x = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    cells = _check_tessellation(x, W)
    for i, cell in enumerate(cells):
        assert np.allclose(Polygon(cell.vertices).area, 4.0)
        manhattan = np.abs(x - x[i]).sum(axis=1)
        np.testing.assert_array_equal(cell.neighbours, np.flatnonzero(np.isclose(manhattan, 2.0)))


@pytest.mark.parametrize(
    "x",
    [
        [[-8.0, 1.0], [5.0, 1.0], [0.0, 1.0], [-3.0, 1.0]],  # unsorted, horizontal
        [[-6.0, -6.0], [-1.0, -1.0], [3.0, 3.0], [5.5, 5.5], [7.0, 7.0]],  # diagonal
        [[-2.0, 4.0], [3.0, 4.0]],
    ],
)
@pytest.mark.parametrize("name", ["paper_square", "hexagon_cw"])
def test_collinear_agents_give_strips(x: list, name: str) -> None:
    x = np.asarray(x)
    cells = _check_tessellation(x, WORKSPACES[name])
    order = np.argsort(x[:, 0])
    for r, i in enumerate(order):
        adjacent = sorted(order[max(r - 1, 0) : r + 2].tolist())
        adjacent.remove(i)
        np.testing.assert_array_equal(cells[i].neighbours, adjacent)


def test_nearly_collinear_agents_left_out_by_qhull() -> None:
    """Qhull drops some of these agents as "coplanar": the k-d tree check repairs their cells."""
    rng = np.random.default_rng(4)
    t = np.linspace(-9.0, 9.0, 40) + rng.uniform(-0.1, 0.1, 40)
    x = np.column_stack([t, 0.3 * t + rng.normal(0.0, 1e-13, 40)])
    assert Delaunay(x).coplanar.size > 0  # otherwise this test no longer tests the repair
    cells = _check_tessellation(x, Workspace.square())
    order = np.argsort(t)
    for r in range(1, 39):
        np.testing.assert_array_equal(cells[order[r]].neighbours, np.sort(order[[r - 1, r + 1]]))


def test_delaunay_neighbour_removed_by_the_workspace() -> None:
    """A and B are Delaunay neighbours, but their bisector meets V_A only above y = 133 > 10."""
    x = np.array([[-5.0, 9.0], [5.0, 9.0], [0.0, 8.9]])
    cells = _check_tessellation(x, Workspace.square())
    np.testing.assert_array_equal(cells[0].neighbours, [2])
    np.testing.assert_array_equal(cells[1].neighbours, [2])
    np.testing.assert_array_equal(cells[2].neighbours, [0, 1])


def test_single_agent_cell_is_the_workspace() -> None:
    W = WORKSPACES["octagon"]
    (cell,) = voronoi_cells([[3.0, -2.0]], W)
    # W's rows, turned to start at the normal of least angle in (-pi, pi] (as the C's)
    start = int(-1 - cell.face_owner[0])
    assert np.arctan2(W.H[start, 1], W.H[start, 0]) == np.arctan2(W.H[:, 1], W.H[:, 0]).min()
    turn = (np.arange(8) + start) % 8
    np.testing.assert_array_equal(cell.face_owner, -1 - turn)
    np.testing.assert_allclose(cell.H, W.H[turn])
    np.testing.assert_allclose(cell.theta, W.theta[turn])
    np.testing.assert_allclose(cell.vertices, W.vertices[turn])
    assert cell.neighbours.size == 0
    assert _same_points(cell.border_vertices, W.vertices)


def test_many_agents() -> None:
    rng = np.random.default_rng(3)
    W = Workspace.square(20.0 * np.sqrt(200))
    x = _random_agents(W, 2000, rng)
    cells = voronoi_cells(x, W)
    assert abs(sum(Polygon(c.vertices).area for c in cells) - W.area) < 1e-6
    for i in rng.choice(len(x), 4, replace=False):
        _check_cell(cells[i], i, x, W)
        assert _same_points(cells[i].vertices, _clean(_brute_cell(i, x, W)))


def test_coincident_agents_are_rejected() -> None:
    W = Workspace.square()
    with pytest.raises(ValueError, match=r"agents \[\(0, 2\)\] coincide"):
        voronoi_cells([[1.0, 1.0], [2.0, 3.0], [1.0, 1.0]], W)
    with pytest.raises(ValueError, match=r"agents \[\(1, 3\)\] coincide.*distinct positions"):
        voronoi_cells([[0.0, 0.0], [2.0, 3.0], [5.0, 1.0], [2.0, 3.0 + 1e-8]], W)


def test_agents_outside_are_rejected() -> None:
    W = Workspace.square()
    with pytest.raises(ValueError, match=r"agents \[1, 3\] lie outside W"):
        voronoi_cells([[0.0, 0.0], [10.5, 0.0], [10.0, 10.0], [0.0, -11.0]], W)


@pytest.mark.parametrize(
    ("positions", "message"),
    [
        (np.zeros(2), r"shape \(N, 2\)"),
        (np.zeros((0, 2)), r"shape \(N, 2\)"),
        (np.zeros((3, 3)), r"shape \(\.\.\., 2\)"),
        ([[0.0, np.nan]], "finite"),
    ],
)
def test_bad_positions_are_rejected(positions, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        voronoi_cells(positions, Workspace.square())


def test_neighbours_definition_1() -> None:
    W = Workspace.square()
    x = np.array([[-5.0, -5.0], [5.0, -5.0], [-5.0, 5.0], [5.0, 5.0]])
    cells = voronoi_cells(x, W)
    nb = neighbours(cells, 0)
    np.testing.assert_array_equal(nb.agents, [1, 2])  # agent 3 only touches at (0, 0)
    assert _same_points(nb.border_vertices, np.array([[-10.0, -10], [0, -10], [-10, 0]]))
    with pytest.raises(ValueError, match="out of range"):
        neighbours(cells, 4)


@pytest.mark.parametrize("name", sorted(WORKSPACES))
def test_closest_point(name: str) -> None:
    W = WORKSPACES[name]
    rng = np.random.default_rng(5)
    c, L = W.vertices.mean(axis=0), W.diameter
    p = rng.uniform(c - 1.5 * L, c + 1.5 * L, (300, 2))
    q = W.closest_point(p)
    poly = Polygon(W.vertices)
    ref = np.array([np.asarray(nearest_points(poly, Point(pt))[0].coords[0]) for pt in p])
    np.testing.assert_allclose(q, ref, atol=TOL)
    inside = W.contains(p, tol=0.0)
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(q[inside], p[inside])
    assert np.all(W.contains(q))
    np.testing.assert_array_equal(inside, [poly.contains(Point(pt)) for pt in p])
    assert W.closest_point(p[0]).shape == (2,)
    assert W.closest_point(p[:12].reshape(3, 4, 2)).shape == (3, 4, 2)
    assert W.contains(p[:12].reshape(3, 4, 2)).shape == (3, 4)


@pytest.mark.parametrize("lam", [0.1, 0.5, 0.95])
def test_contract_cell(lam: float) -> None:
    W = WORKSPACES["triangle"]
    x = _random_agents(W, 12, np.random.default_rng(11))
    for cell in voronoi_cells(x, W):
        c = cell.vertices.mean(axis=0)
        H, theta_lam = contract_cell(cell.H, cell.theta, c, lam)
        np.testing.assert_allclose(theta_lam, lam * cell.theta + (1 - lam) * cell.H @ c)
        shrunk = Workspace.from_halfspaces(H, theta_lam).vertices
        assert _same_points(shrunk, c + lam * (cell.vertices - c))


def test_contract_cell_to_the_center() -> None:
    H, theta = contract_cell(WORKSPACES["rectangle"].H, WORKSPACES["rectangle"].theta, [5, 1], 0)
    np.testing.assert_allclose(theta, H @ [5.0, 1.0])


@pytest.mark.parametrize("lam", [1.0, -0.1, 1.5, np.nan])
def test_contract_cell_rejects_lambda(lam: float) -> None:
    W = Workspace.square()
    with pytest.raises(ValueError, match=r"0 <= lam < 1"):
        contract_cell(W.H, W.theta, [0.0, 0.0], lam)


class TestBarycenter:
    """Agents 0-3 on a 2x2 grid in the paper's W: V_0 = [-10, 0]^2, whose Definition-1
    neighbours are x_1 = (5, -5), x_2 = (-5, 5) and the border vertices (-10, -10),
    (0, -10), (-10, 0) (agent 3 only touches V_0 at (0, 0))."""

    x = np.array([[-5.0, -5.0], [5.0, -5.0], [-5.0, 5.0], [5.0, 5.0]])
    cell = voronoi_cells(x, Workspace.square())[0]

    def target(self, leaving: int, goal, **kw) -> np.ndarray:
        return barycenter_target(0, self.x, self.cell, self.x[leaving], goal, leaving, **kw)

    def test_agent_on_the_line_gives_plain_mean(self) -> None:
        # H: y = x passes through x_0, so no point is on x_0's side
        np.testing.assert_allclose(self.target(3, [20.0, 20.0]), [-4.0, -4.0])

    def test_vertical_line(self) -> None:
        # H: x = 5, d(x_0) = 10; x_1 on H -> w; x_2 (d = 10, not farther) -> w;
        # (-10, -10) and (-10, 0) (d = 15) -> 3w; (0, -10) (d = 5) -> w
        np.testing.assert_allclose(self.target(3, [5.0, 20.0]), np.array([-60.0, -40.0]) / 9)

    def test_leaving_neighbour_is_excluded(self) -> None:
        # H: x = 5 through the leaving agent 1, which drops out of the average
        np.testing.assert_allclose(self.target(1, [5.0, -20.0]), np.array([-65.0, -35.0]) / 8)

    def test_far_points_on_the_other_side_weigh_w(self) -> None:
        # H: y = 1.2 x - 1, x_0 on the upper side at 2 / |(1.2, -1)|.
        # x_1 (5, -5) and (0, -10) are below H (far, but on the other side) -> w;
        # x_2 (-5, 5), (-10, -10), (-10, 0) are above and farther -> 3w.
        expected = np.array([-70.0, -30.0]) / 11
        np.testing.assert_allclose(self.target(3, [15.0, 17.0]), expected)
        # the line's orientation does not matter
        np.testing.assert_allclose(self.target(3, [-5.0, -7.0]), expected)
        # kappa and w enter as the ratio kappa only
        k5 = np.array([5 - 25 - 50 + 0 - 50, -5 + 25 - 50 - 10 + 0]) / 17
        np.testing.assert_allclose(self.target(3, [15.0, 17.0], w=0.2, kappa=5.0), k5)

    @pytest.mark.parametrize(
        ("kwargs", "message"),
        [
            ({"leaving_index": 0}, "is the leaving agent"),
            ({"kappa": 1.0}, "kappa > 1"),
            ({"w": 0.0}, "w > 0"),
            ({"leaving_target": [5.0, 5.0]}, "must differ"),
            ({"leaving_target": [np.nan, 5.0]}, "finite"),
        ],
    )
    def test_bad_input(self, kwargs: dict, message: str) -> None:
        args = {"leaving_position": self.x[3], "leaving_target": [20.0, 0.0], "leaving_index": 3}
        with pytest.raises(ValueError, match=message):
            barycenter_target(0, self.x, self.cell, **{**args, **kwargs})


def test_from_vertices_orders_counter_clockwise() -> None:
    cw = _regular(6, 12.0, 0.3)[::-1]
    W = Workspace.from_vertices(np.vstack([cw, cw[:1]]))  # closing vertex repeated
    assert W.vertices.shape == (6, 2) and W.area > 0
    assert _same_points(W.vertices, cw)
    np.testing.assert_allclose(W.area, Polygon(cw).area)
    for v in (W.vertices, np.roll(W.vertices, -1, axis=0)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", W.H, v), W.theta, atol=1e-12)
    assert np.all(W.H @ [0.0, 0.0] < W.theta)


def test_from_vertices_drops_points_on_edges() -> None:
    W = Workspace.from_vertices([[0, 0], [1, 0], [2, 0], [2, 2], [0, 2]])
    assert _same_points(W.vertices, np.array([[0.0, 0], [2, 0], [2, 2], [0, 2]]))


@pytest.mark.parametrize(
    ("vertices", "message"),
    [
        ([[0, 0], [4, 0], [4, 4], [2, 1], [0, 4]], r"not convex at vertex \[2\.0, 1\.0\]"),
        (_regular(5, 1.0, 0.0)[[0, 2, 4, 1, 3]], "convex polygon.*self-intersects"),
        ([[0, 0], [1, 1], [0, 0]], "at least 3 distinct vertices, got 2"),
        ([[0, 0], [1, 1], [3, 3]], "collinear"),
        ([[0, 0], [10, 0], [0, 10], [10, 10]], "bow tie"),
        ([[0, 0], [1, np.nan], [0, 1]], "finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], r"shape \(\.\.\., 2\)"),
    ],
)
def test_from_vertices_rejects(vertices, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Workspace.from_vertices(vertices)


def test_from_halfspaces_removes_redundant_rows() -> None:
    H = [[2, 0], [0, 1], [1, 0], [-1, 0], [0, -3], [1, 1], [1, 0]]
    theta = [20, 10, 100, 10, 30, 20, 10]  # x <= 10 (scaled), far, duplicate, corner-touching
    W = Workspace.from_halfspaces(H, theta)
    assert len(W.theta) == 4
    ref = Workspace.square()
    assert _same_points(W.vertices, ref.vertices)
    np.testing.assert_allclose(np.linalg.norm(W.H, axis=1), 1.0)
    for v in (W.vertices, np.roll(W.vertices, -1, axis=0)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", W.H, v), W.theta, atol=1e-12)
    assert Polygon(W.vertices).exterior.is_ccw


def test_from_halfspaces_rotated_rectangle() -> None:
    a = 0.7 + np.pi / 2 * np.arange(4)  # opposite rows parallel up to rounding
    W = Workspace.from_halfspaces(np.column_stack([np.cos(a), np.sin(a)]), [3, 5, 3, 5])
    assert len(W.theta) == 4 and abs(W.area - 6 * 10) < 1e-9


@pytest.mark.parametrize(
    ("H", "theta", "message"),
    [
        ([[1, 0], [0, 1], [-1, 0]], [1, 1, 1], "unbounded"),
        ([[1, 0], [-1, 0]], [1, 1], "unbounded"),
        ([[1, 0], [-1, 0], [0, 1], [0, -1]], [0, -1, 1, 1], "empty intersection"),
        ([[1, 0], [-1, 0], [0, 1], [0, -1]], [0, 0, 1, 1], "empty interior"),
        ([[1, 0], [0, np.nan], [-1, -1]], [1, 1, 1], "finite"),
        ([[1, 0], [0, 0], [-1, -1]], [1, 1, 1], r"rows \[1\] of H are zero"),
        ([[1, 0], [0, 1], [-1, -1]], [1, 1], r"shape \(E, 2\)"),
    ],
)
def test_from_halfspaces_rejects(H, theta, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Workspace.from_halfspaces(H, theta)


def test_square() -> None:
    W = Workspace.square(4.0, center=(1.0, 2.0))
    assert W.area == 16.0 and W.diameter == pytest.approx(4 * np.sqrt(2))
    assert _same_points(W.vertices, np.array([[-1.0, 0], [3, 0], [3, 4], [-1, 4]]))
    with pytest.raises(ValueError, match="side must be positive"):
        Workspace.square(-1.0)


def test_results_are_read_only() -> None:
    W = Workspace.square()
    cell = voronoi_cells([[0.0, 0.0], [1.0, 1.0]], W)[0]
    for a in (W.H, W.theta, W.vertices, cell.H, cell.face_owner):
        with pytest.raises(ValueError):
            a[0] = 0


def test_border_vertices_of_an_interior_cell_are_empty() -> None:
    x = np.vstack([[[0.0, 0.0]], _regular(6, 5.0, 0.0)])
    cells = _check_tessellation(x, Workspace.square())
    assert cells[0].border_vertices.shape == (0, 2)
    np.testing.assert_array_equal(cells[0].neighbours, np.arange(1, 7))
    assert not np.any(cells[0].face_owner < 0)
