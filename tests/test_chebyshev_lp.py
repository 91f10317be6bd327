"""The generated Chebyshev-center LP (eq. 21) against HiGHS.

The C function of the package's compiled library is called directly through ctypes (so
that invalid sizes and NaN reach the C checks); `scipy.optimize.linprog` (HiGHS) is the
reference. The public Python API is tested at the end.
"""

from __future__ import annotations

import ctypes
import itertools
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import polygon_cases as pc
import pytest
from scipy.optimize import linprog

import uavmpc

CSRC = Path(__file__).resolve().parents[1] / "codegen" / "csrc"
MAX_FACES = 16
OPTIMAL, INFEASIBLE, UNBOUNDED, INVALID = range(4)
N_CASES = 500  # per family
TOL = 1e-6  # agreement with HiGHS, relative to the polygon's diameter
FEAS_TOL = 1e-9  # violation of eq. (21) by the returned (center, radius), same units
HIGHS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
FREE = (None, None)
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class Result(NamedTuple):
    status: int
    center: np.ndarray
    radius: float
    iterations: int


Solver = Callable[..., Result]


def build_library(directory: Path, max_faces: int = MAX_FACES, flags: tuple = ()) -> Path:
    """Compile the template with ``#define UAVMPC_MAX_FACES max_faces`` into ``directory``."""
    (directory / "uavmpc_config.h").write_text(f"#define UAVMPC_MAX_FACES {max_faces}\n")
    library = directory / "libchebyshev_lp.so"
    command = [
        "cc",
        "-O2",
        "-fPIC",
        "-shared",
        "-std=c99",
        *flags,
        f"-I{directory}",
        f"-I{CSRC}",
        str(CSRC / "chebyshev_lp.c"),
        "-o",
        str(library),
        "-lm",
    ]
    subprocess.run(command, check=True, capture_output=True, text=True)
    return library


def load_solver(library: Path | ctypes.CDLL) -> Solver:
    """Wrap ``uavmpc_chebyshev_center`` as ``solve(H, theta, m=None, count=True)``."""
    lib = library if isinstance(library, ctypes.CDLL) else ctypes.CDLL(str(library))
    function = lib.uavmpc_chebyshev_center
    function.argtypes = [
        _DOUBLE_P,
        _DOUBLE_P,
        ctypes.c_int,
        _DOUBLE_P,
        _DOUBLE_P,
        ctypes.POINTER(ctypes.c_int),
    ]
    function.restype = ctypes.c_int

    def solve(H, theta, m: int | None = None, count: bool = True) -> Result:
        H = np.ascontiguousarray(H, dtype=np.float64).reshape(-1, 2)
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        center, radius, iterations = np.zeros(2), ctypes.c_double(), ctypes.c_int(-1)
        status = function(
            H.ctypes.data_as(_DOUBLE_P),
            theta.ctypes.data_as(_DOUBLE_P),
            len(theta) if m is None else m,
            center.ctypes.data_as(_DOUBLE_P),
            ctypes.byref(radius),
            ctypes.byref(iterations) if count else None,
        )
        return Result(status, center, radius.value, iterations.value)

    return solve


@pytest.fixture(scope="session")
def chebyshev_center() -> Solver:
    """``solve(H, theta) -> Result`` with the package's compiled library."""
    return load_solver(uavmpc.load_library().lib)


# --- reference -------------------------------------------------------------------------


def live_rows(H: np.ndarray, theta: np.ndarray) -> pc.Case:
    """Rows that constrain the polygon, normalised to unit normals."""
    norms = np.linalg.norm(H, axis=1)
    keep = np.isfinite(theta) & (norms > 0)
    return H[keep] / norms[keep, None], theta[keep] / norms[keep]


def diameter(H: np.ndarray, theta: np.ndarray) -> float:
    """Largest distance between two vertices of a bounded polygon (unit rows)."""
    i, j = np.triu_indices(len(theta), 1)
    det = H[i, 0] * H[j, 1] - H[i, 1] * H[j, 0]
    ok = np.abs(det) > 1e-12
    i, j, det = i[ok], j[ok], det[ok]
    points = (
        np.column_stack(
            [theta[i] * H[j, 1] - theta[j] * H[i, 1], theta[j] * H[i, 0] - theta[i] * H[j, 0]]
        )
        / det[:, None]
    )
    slack = 1e-9 * (1.0 + np.abs(theta).max())
    vertices = points[np.all(points @ H.T <= theta + slack, axis=1)]
    return float(np.max(np.linalg.norm(vertices[:, None] - vertices[None], axis=2)))


def highs_center(H: np.ndarray, theta: np.ndarray):
    """HiGHS solution of eq. (21), variables (center, radius), on unit rows."""
    A = np.column_stack([H, np.ones(len(theta))])
    return linprog(
        [0.0, 0.0, -1.0],
        A_ub=A,
        b_ub=theta,
        bounds=[FREE, FREE, (0.0, None)],
        method="highs",
        options=HIGHS,
    )


def generic_direction(H: np.ndarray) -> np.ndarray:
    """Unit direction bisecting the largest gap between the normals' angles modulo pi.

    A segment of centers is orthogonal to a face normal, so its extent along this
    direction is at least sin(pi / 2m) times its length.
    """
    angles = np.sort(np.mod(np.arctan2(H[:, 1], H[:, 0]), np.pi))
    gaps = np.diff(np.append(angles, angles[0] + np.pi))
    angle = angles[np.argmax(gaps)] + 0.5 * gaps.max()
    return np.array([np.cos(angle), np.sin(angle)])


def extreme_centers(H: np.ndarray, theta: np.ndarray, radius: float, direction: np.ndarray):
    """Minimiser and maximiser of ``direction' c`` over centers of the given radius."""
    ends = []
    for sign in (1.0, -1.0):
        res = linprog(
            sign * direction,
            A_ub=H,
            b_ub=theta - radius,
            bounds=[FREE, FREE],
            method="highs",
            options=HIGHS,
        )
        assert res.status == 0, res.message
        ends.append(res.x)
    return ends


def is_feasible(H: np.ndarray, theta: np.ndarray) -> bool:
    """Whether HiGHS finds a point of the polygon (all rows, zero normals included)."""
    keep = np.isfinite(theta)
    res = linprog(
        [0.0, 0.0],
        A_ub=H[keep],
        b_ub=theta[keep],
        bounds=[FREE, FREE],
        method="highs",
        options=HIGHS,
    )
    assert res.status in (0, 2), res.message
    return res.status == 0


def has_recession_direction(H: np.ndarray) -> bool:
    """Whether some nonzero d has H d <= 0 (checked along +-x and +-y by HiGHS)."""
    for objective in ([1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]):
        res = linprog(
            objective,
            A_ub=H,
            b_ub=np.zeros(len(H)),
            bounds=[(-1.0, 1.0)] * 2,
            method="highs",
            options=HIGHS,
        )
        if res.fun < -1e-6:
            return True
    return False


def check_against_highs(solve: Solver, H: np.ndarray, theta: np.ndarray, label: str) -> None:
    res = solve(H, theta)
    assert res.status == OPTIMAL, label
    Hu, tu = live_rows(H, theta)
    ref = highs_center(Hu, tu)
    assert ref.status == 0, label
    size = diameter(Hu, tu)
    assert abs(res.radius - ref.x[2]) <= TOL * size, label
    assert np.max(Hu @ res.center + res.radius - tu) <= FEAS_TOL * size, label
    direction = generic_direction(Hu)
    low, high = extreme_centers(Hu, tu, ref.x[2], direction)
    if direction @ (high - low) <= TOL * size:  # unique center
        assert np.linalg.norm(res.center - ref.x[:2]) <= TOL * size, label
    else:
        assert np.linalg.norm(res.center - 0.5 * (low + high)) <= TOL * size, label


# --- tests -----------------------------------------------------------------------------


@pytest.mark.parametrize("family", list(pc.FAMILIES))
def test_matches_highs(chebyshev_center, family):
    for k, (H, theta) in enumerate(pc.bounded_cases(family, N_CASES)):
        check_against_highs(chebyshev_center, H, theta, f"{family}[{k}]")


def test_infeasible(chebyshev_center):
    for k, (H, theta) in enumerate(pc.infeasible_cases(200)):
        assert not is_feasible(H, theta), k
        res = chebyshev_center(H, theta)
        assert res.status == INFEASIBLE, k
        assert np.isnan(res.radius) and np.all(np.isnan(res.center)), k


def test_unbounded(chebyshev_center):
    for k, (H, theta) in enumerate(pc.unbounded_cases(200)):
        assert is_feasible(H, theta) and has_recession_direction(H), k
        res = chebyshev_center(H, theta)
        assert res.status == UNBOUNDED, k
        assert np.isnan(res.radius) and np.all(np.isnan(res.center)), k


def test_no_live_rows_is_unbounded(chebyshev_center):
    assert chebyshev_center(np.zeros((0, 2)), np.zeros(0)).status == UNBOUNDED
    padding = chebyshev_center(np.zeros((3, 2)), [np.inf, 0.0, 1.0])
    assert padding.status == UNBOUNDED
    assert chebyshev_center([[1.0, 2.0]], [np.inf]).status == UNBOUNDED


def test_zero_row_with_negative_theta_is_infeasible(chebyshev_center):
    H, theta = pc.bounded_cases("irregular", 1)[0]
    res = chebyshev_center(np.vstack([H, [0.0, 0.0]]), np.append(theta, -1e-12))
    assert res.status == INFEASIBLE


def _square():
    return np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.ones(4)


def test_rows_overflowing_when_normalised(chebyshev_center):
    """x <= 1e10 / 1e-300 overflows to +inf (a redundant row), x <= -1e10 / 1e-300 to -inf."""
    H, theta = _square()
    tiny = np.vstack([H, [1e-300, 0.0]])
    plain, redundant = chebyshev_center(H, theta), chebyshev_center(tiny, np.append(theta, 1e10))
    assert redundant.status == OPTIMAL
    assert np.array_equal(redundant.center, plain.center) and redundant.radius == plain.radius
    assert chebyshev_center(tiny, np.append(theta, -1e10)).status == INFEASIBLE


@pytest.mark.parametrize(
    ("H", "theta", "m"),
    [
        (*pc.halfplanes(pc.regular_vertices(MAX_FACES + 1)), None),
        (*_square(), -1),
        ([[1.0, 0.0], [np.nan, 0.0], [0.0, 1.0]], [1.0, 1.0, 1.0], None),
        ([[1.0, 0.0], [np.inf, 0.0], [0.0, 1.0]], [1.0, 1.0, 1.0], None),
        ([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], [1.0, np.nan, 1.0], None),
        ([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], [1.0, -np.inf, 1.0], None),
        ([[0.0, 0.0], [0.0, 0.0]], [-1.0, np.nan], None),  # NaN after an empty-making row
    ],
    ids=[
        "too-many-rows",
        "negative-m",
        "nan-H",
        "inf-H",
        "nan-theta",
        "minus-inf-theta",
        "nan-after-infeasible",
    ],
)
def test_invalid_input(chebyshev_center, H, theta, m):
    res = chebyshev_center(H, theta, m=m)
    assert res.status == INVALID
    assert np.isnan(res.radius) and np.all(np.isnan(res.center))


def test_padding_rows_are_ignored(chebyshev_center):
    rng = np.random.default_rng(7)
    for H, theta in pc.bounded_cases("irregular", 100, seed=3, max_faces=MAX_FACES - 4):
        pad_H = np.vstack([np.zeros((3, 2)), rng.normal(size=(1, 2))])
        pad_theta = np.array([np.inf, 0.0, 1.0, np.inf])
        where = np.sort(rng.choice(len(theta) + 4, 4, replace=False))
        padded_H, padded_theta = H, theta
        for at, h, t in zip(where, pad_H, pad_theta, strict=True):
            padded_H, padded_theta = np.insert(padded_H, at, h, 0), np.insert(padded_theta, at, t)
        plain, padded = chebyshev_center(H, theta), chebyshev_center(padded_H, padded_theta)
        assert plain.status == padded.status == OPTIMAL
        assert np.array_equal(plain.center, padded.center) and plain.radius == padded.radius


@pytest.mark.parametrize("scale", [1e-200, 1e-3, 1e3, 1e200])
def test_row_scaling_is_irrelevant(chebyshev_center, scale):
    for H, theta in pc.bounded_cases("voronoi", 50, seed=5):
        plain, scaled = chebyshev_center(H, theta), chebyshev_center(scale * H, scale * theta)
        assert scaled.status == OPTIMAL
        assert np.allclose(scaled.center, plain.center, rtol=0, atol=1e-11)  # cells < 20 wide
        assert abs(scaled.radius - plain.radius) <= 1e-11


def test_rectangle_center_is_segment_midpoint(chebyshev_center):
    """[0, 4] x [0, 1] in every row order, with its rows rescaled: center (2, 0.5)."""
    H = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    theta = np.array([4.0, 0.0, 1.0, 0.0])
    scale = np.array([1.0, 3.0, 0.1, 7.0])
    for order in map(list, itertools.permutations(range(4))):
        res = chebyshev_center((scale[:, None] * H)[order], (scale * theta)[order])
        assert res.status == OPTIMAL
        assert np.allclose(res.center, [2.0, 0.5], rtol=0, atol=1e-14)
        assert res.radius == pytest.approx(0.5, abs=1e-14)


@pytest.mark.parametrize(
    ("vertices", "center", "radius"),
    [
        ([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]], [1.0, 1.0], 1.0),
        (
            [[0.0, 0.0], [2.0, 0.0], [1.0, np.sqrt(3.0)]],
            [1.0, 1.0 / np.sqrt(3.0)],
            1.0 / np.sqrt(3.0),
        ),
        ([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], [0.0, 0.0], 1.0),
    ],
    ids=["right-triangle", "equilateral", "square"],
)
def test_known_centers(chebyshev_center, vertices, center, radius):
    H, theta = pc.halfplanes(np.array(vertices))
    res = chebyshev_center(H, theta)
    assert res.status == OPTIMAL
    assert np.allclose(res.center, center, rtol=0, atol=1e-14)
    assert res.radius == pytest.approx(radius, abs=1e-14)


def test_degenerate_polygons_have_radius_zero(chebyshev_center):
    segment = chebyshev_center(
        [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], [0.0, 0.0, 3.0, 1.0]
    )
    assert segment.status == OPTIMAL and segment.radius == 0.0
    assert np.allclose(segment.center, [0.0, 1.0], rtol=0, atol=1e-14)
    H = pc.halfplanes(pc.regular_vertices(5))[0]
    point = chebyshev_center(H, H @ [1.0, 2.0])
    assert point.status == OPTIMAL and point.radius <= 1e-14
    assert np.allclose(point.center, [1.0, 2.0], rtol=0, atol=1e-14)


def test_triangle_needs_no_pivot_and_iterations_are_optional(chebyshev_center):
    for H, theta in pc.bounded_cases("triangle", 20):
        counted, uncounted = chebyshev_center(H, theta), chebyshev_center(H, theta, count=False)
        assert counted.iterations == 0 and uncounted.iterations == -1
        assert np.array_equal(counted.center, uncounted.center)


def test_config_sets_the_row_limit(tmp_path):
    """UAVMPC_MAX_FACES comes from uavmpc_config.h; strict warnings stay clean."""
    strict = ("-Wall", "-Wextra", "-pedantic", "-Wconversion", "-Wshadow", "-Werror")
    solve = load_solver(build_library(tmp_path, max_faces=4, flags=strict))
    H, theta = _square()
    assert solve(H, theta).status == OPTIMAL
    assert solve(np.vstack([H, H[:1]]), np.append(theta, 2.0)).status == INVALID


# --- the public Python API ---------------------------------------------------------------


def test_public_api_matches_highs() -> None:
    rng = np.random.default_rng(99)
    for _ in range(50):
        H, theta = pc.voronoi(rng)
        center, radius = uavmpc.chebyshev_center(H, theta)
        assert np.all(H @ center + np.linalg.norm(H, axis=1) * radius <= theta + 1e-9)
        ref = linprog(
            [0, 0, -1],
            A_ub=np.column_stack([H, np.linalg.norm(H, axis=1)]),
            b_ub=theta,
            bounds=[FREE, FREE, (0, None)],
            method="highs",
            options=HIGHS,
        )
        assert radius == pytest.approx(-ref.fun, abs=1e-9)


def test_public_api_errors_name_the_problem() -> None:
    square = np.array([[1.0, 0], [-1, 0], [0, 1], [0, -1]])
    with pytest.raises(uavmpc.SolverError, match="empty"):
        uavmpc.chebyshev_center(square, np.array([1.0, -2, 1, 1]))
    with pytest.raises(uavmpc.SolverError, match="unbounded"):
        uavmpc.chebyshev_center(square[:3], np.ones(3))
    with pytest.raises(ValueError, match="--max-faces 17"):
        uavmpc.chebyshev_center(np.tile(square, (5, 1))[:17], np.ones(17))
    with pytest.raises(ValueError, match=r"shape \(m, 2\)"):
        uavmpc.chebyshev_center(np.ones((3, 3)), np.ones(3))
    with pytest.raises(ValueError, match="finite"):
        uavmpc.chebyshev_center(square, np.array([1.0, np.nan, 1, 1]))
    assert (
        uavmpc.solve_chebyshev(square, np.array([1.0, -2, 1, 1])).status
        == uavmpc.LpStatus.INFEASIBLE
    )
