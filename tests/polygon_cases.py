"""Seeded random polygons ``{w : H w <= theta}`` for testing the Chebyshev-center LP.

Each bounded family draws a nonempty bounded polygon with at most ``max_faces`` rows,
randomly rotated, scaled, translated and with its rows shuffled. `bounded_cases`,
`infeasible_cases` and `unbounded_cases` return lists of ``(H, theta)`` pairs, ``H`` of
shape (m, 2) and ``theta`` of shape (m,).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

MAX_FACES = 16
Case = tuple[np.ndarray, np.ndarray]


def halfplanes(vertices: np.ndarray) -> Case:
    """Rows of the convex polygon with the given counter-clockwise vertices.

    Parameters
    ----------
    vertices : ndarray, shape (k, 2)
        Vertices in counter-clockwise order.

    Returns
    -------
    H, theta : ndarray
        One row per edge; the normal is the edge turned clockwise (not normalised).
    """
    edges = np.roll(vertices, -1, axis=0) - vertices
    H = np.column_stack([edges[:, 1], -edges[:, 0]])
    return H, np.einsum("ij,ij->i", H, vertices)


def _place(rng: np.random.Generator, vertices: np.ndarray) -> np.ndarray:
    """Random rotation, scale in [0.1, 10] and translation in [-50, 50]^2."""
    phi = rng.uniform(0.0, 2.0 * np.pi)
    rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    return 10.0 ** rng.uniform(-1.0, 1.0) * vertices @ rot.T + rng.uniform(-50.0, 50.0, 2)


def _shuffle(rng: np.random.Generator, H: np.ndarray, theta: np.ndarray) -> Case:
    order = rng.permutation(len(theta))
    return H[order], theta[order]


def _ccw(vertices: np.ndarray) -> np.ndarray:
    x, y = vertices.T
    area = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)
    return vertices if area > 0 else vertices[::-1]


def _triangle_vertices(rng: np.random.Generator) -> np.ndarray:
    while True:
        v = rng.uniform(-1.0, 1.0, (3, 2))
        (ax, ay), (bx, by) = v[1] - v[0], v[2] - v[0]
        if abs(ax * by - ay * bx) > 0.05:
            return _ccw(v)


def _rectangle_vertices(width: float, height: float) -> np.ndarray:
    return np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])


def _ellipse_vertices(rng: np.random.Generator, k: int) -> np.ndarray:
    """k points on an ellipse at random angles at least 1e-3 apart (all on the hull)."""
    while True:
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
        gaps = np.diff(np.append(angles, angles[0] + 2.0 * np.pi))
        if gaps.min() > 1e-3 and gaps.max() < 0.9 * np.pi:
            aspect = rng.uniform(1.0, 3.0)
            return np.column_stack([aspect * np.cos(angles), np.sin(angles)])


def regular_vertices(k: int) -> np.ndarray:
    """Counter-clockwise vertices of the regular k-gon inscribed in the unit circle."""
    angles = 2.0 * np.pi * np.arange(k) / k
    return np.column_stack([np.cos(angles), np.sin(angles)])


def _polygon(rng: np.random.Generator, vertices: np.ndarray) -> Case:
    return _shuffle(rng, *halfplanes(_place(rng, vertices)))


def triangle(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A random non-degenerate triangle."""
    return _polygon(rng, _triangle_vertices(rng))


def sliver(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A very thin triangle or rectangle (aspect ratio 1e-3 to 1e-1)."""
    thin = 10.0 ** rng.uniform(-3.0, -1.0)
    if rng.random() < 0.5:
        return _polygon(rng, _rectangle_vertices(1.0, thin))
    return _polygon(rng, np.array([[0.0, 0.0], [1.0, 0.0], [rng.uniform(0.0, 1.0), thin]]))


def rectangle(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A rectangle of aspect ratio 1 to 5: a segment of Chebyshev centers."""
    return _polygon(rng, _rectangle_vertices(rng.uniform(1.0, 5.0), 1.0))


def regular(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A regular polygon with 3 to max_faces faces (all faces touch the incircle)."""
    return _polygon(rng, regular_vertices(int(rng.integers(3, max_faces + 1))))


def irregular(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A polygon inscribed in an ellipse, with 3 to max_faces faces."""
    return _polygon(rng, _ellipse_vertices(rng, int(rng.integers(3, max_faces + 1))))


def rescaled(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A polygon of another family with rows scaled by factors in [1e-3, 1e3]."""
    base = (triangle, sliver, rectangle, irregular, voronoi)[rng.integers(5)]
    H, theta = base(rng, max_faces)
    scale = 10.0 ** rng.uniform(-3.0, 3.0, len(theta))
    return H * scale[:, None], theta * scale


def padded(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A polygon plus ignored rows: h = 0 with theta in {+inf, 0, 1}, or theta = +inf."""
    H, theta = irregular(rng, max_faces - 1)
    n_pad = int(rng.integers(1, max_faces - len(theta) + 1))
    pad_H = np.zeros((n_pad, 2))
    pad_theta = rng.choice([np.inf, 0.0, 1.0], n_pad)
    live = rng.random(n_pad) < 0.25  # a real normal with theta = +inf
    pad_H[live] = rng.normal(size=(int(live.sum()), 2))
    pad_theta[live] = np.inf
    return _shuffle(rng, np.vstack([H, pad_H]), np.concatenate([theta, pad_theta]))


def redundant(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A polygon plus redundant rows: scaled duplicates, outward shifts, supporting lines."""
    k = int(rng.integers(3, max_faces // 2 + 1))
    vertices = _place(rng, _ellipse_vertices(rng, k))
    H, theta = halfplanes(vertices)
    extra_H, extra_theta = [], []
    for _ in range(int(rng.integers(1, max_faces - k + 1))):
        kind = rng.integers(3)
        if kind == 0:  # duplicate, rescaled
            j, s = rng.integers(k), 10.0 ** rng.uniform(-2.0, 2.0)
            h, t = s * H[j], s * theta[j]
        elif kind == 1:  # parallel face moved outwards
            j = rng.integers(k)
            h, t = H[j], theta[j] + rng.uniform(0.0, 1.0) * np.linalg.norm(H[j])
        else:  # line through the farthest vertex in a random direction
            h = rng.normal(size=2)
            t = np.max(vertices @ h)
        extra_H.append(h)
        extra_theta.append(t)
    return _shuffle(rng, np.vstack([H, extra_H]), np.concatenate([theta, extra_theta]))


def cone(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A wedge closed far away: very narrow, or so wide it is almost a half-plane."""
    half = 10.0 ** rng.uniform(-3.0, -1.0)
    if rng.random() < 0.5:
        half = 0.5 * np.pi - half
    length = 10.0 ** rng.uniform(1.0, 3.0)
    tilt = rng.uniform(0.8, 1.25)  # the closing face need not be perpendicular to the axis
    vertices = np.array(
        [
            [0.0, 0.0],
            [length, -length * np.tan(half)],
            [tilt * length, tilt * length * np.tan(half)],
        ]
    )
    return _polygon(rng, vertices / length)


def voronoi_cell(rng: np.random.Generator, n_faces: int) -> Case:
    """Voronoi-like cell: [-10, 10]^2 cut by the bisectors to ``n_faces - 4`` neighbours.

    The agent is drawn in [-8, 8]^2 and its neighbours within 6 of it, so that many
    bisectors cut the square; the others are redundant rows.
    """
    agent = rng.uniform(-8.0, 8.0, 2)
    others = agent + rng.uniform(-6.0, 6.0, (n_faces - 4, 2))
    H = np.vstack([np.eye(2), -np.eye(2), others - agent])
    theta = np.concatenate([np.full(4, 10.0), 0.5 * (np.sum(others**2, 1) - agent @ agent)])
    return _shuffle(rng, H, theta)


def voronoi(rng: np.random.Generator, max_faces: int = MAX_FACES) -> Case:
    """A Voronoi-like cell with 4 to max_faces rows."""
    return voronoi_cell(rng, int(rng.integers(4, max_faces + 1)))


FAMILIES: dict[str, Callable[[np.random.Generator, int], Case]] = {
    f.__name__: f
    for f in (
        triangle,
        sliver,
        rectangle,
        regular,
        irregular,
        rescaled,
        padded,
        redundant,
        cone,
        voronoi,
    )
}


def bounded_cases(family: str, count: int, seed: int = 0, max_faces: int = MAX_FACES) -> list[Case]:
    """``count`` nonempty bounded polygons of one family of `FAMILIES`."""
    rng = np.random.default_rng([seed, list(FAMILIES).index(family)])
    return [FAMILIES[family](rng, max_faces) for _ in range(count)]


def infeasible_cases(count: int, seed: int = 0, max_faces: int = MAX_FACES) -> list[Case]:
    """Empty polygons: a polygon cut off by one more row, a zero row with theta < 0,
    an empty strip, or three faces pointing the wrong way."""
    rng = np.random.default_rng([seed, 101])
    cases = []
    for i in range(count):
        kind = i % 4
        if kind == 0:
            vertices = _place(rng, _ellipse_vertices(rng, int(rng.integers(3, max_faces))))
            H, theta = halfplanes(vertices)
            h = rng.normal(size=2)
            gap = rng.uniform(0.01, 1.0) * np.ptp(vertices @ h)
            H, theta = np.vstack([H, h]), np.append(theta, np.min(vertices @ h) - gap)
        elif kind == 1:
            H, theta = irregular(rng, max_faces - 1)
            H, theta = np.vstack([H, [0.0, 0.0]]), np.append(theta, -rng.uniform(1e-6, 1.0))
        elif kind == 2:
            h = rng.normal(size=2)
            H = np.array([h, -2.0 * h])
            theta = np.array([0.0, -2.0 * rng.uniform(0.01, 1.0) * h @ h])
        else:
            H = -halfplanes(_place(rng, _triangle_vertices(rng)))[0]
            theta = -rng.uniform(0.01, 1.0, 3)
        cases.append(_shuffle(rng, H, theta))
    return cases


def unbounded_cases(count: int, seed: int = 0, max_faces: int = MAX_FACES) -> list[Case]:
    """Nonempty unbounded polygons: half-planes, wedges, strips, half-strips, and
    polygons whose normals all lie in an open half-plane."""
    rng = np.random.default_rng([seed, 102])
    cases = []
    for i in range(count):
        kind = i % 5
        h = rng.normal(size=(2, 2))
        t = rng.uniform(-10.0, 10.0, 2)
        if kind == 0:
            H, theta = h[:1], t[:1]
        elif kind == 1:
            H, theta = h, t
        elif kind == 2:  # t0 - width |h0| <= h0'w <= t0, the lower side scaled by s
            s, width = rng.uniform(0.1, 10.0), rng.uniform(0.1, 5.0)
            H = np.array([h[0], -s * h[0]])
            theta = np.array([t[0], -s * (t[0] - width * np.linalg.norm(h[0]))])
        elif kind == 3:  # a rectangle without one face
            H, theta = rectangle(rng, max_faces)
            H, theta = H[1:], theta[1:]
        else:
            k = int(rng.integers(3, max_faces + 1))
            angles = rng.uniform(0.0, 0.95 * np.pi, k) + rng.uniform(0.0, 2.0 * np.pi)
            H = np.column_stack([np.cos(angles), np.sin(angles)]) * rng.uniform(0.1, 10.0, (k, 1))
            theta = rng.uniform(-10.0, 10.0, k)
        cases.append(_shuffle(rng, H, theta))
    return cases
