"""The time-varying workspace W(t) (``WorkspaceSchedule``), its TOML schema and the
``hexagon`` and ``shrinking`` built-ins."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull

from uavmpc import cli
from uavmpc.geometry import ANGLE_TOL, Workspace, WorkspaceSchedule
from uavmpc.scenarios import (
    DEFAULT_SEED,
    AgentSpec,
    FaultSpec,
    Scenario,
    ScenarioError,
    builtin,
)
from uavmpc.scenarios.builtins import HEXAGON_RADIUS

SIDE_1 = 20.0 / np.sqrt(2.0)
SHRINK = WorkspaceSchedule(((5.0, Workspace.square(20.0)), (35.0, Workspace.square(SIDE_1))))


def regular(n: int, radius: float, phase: float = 0.0, center=(0.0, 0.0)) -> np.ndarray:
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.asarray(center) + radius * np.column_stack([np.cos(a), np.sin(a)])


def minkowski(W0: Workspace, W1: Workspace, s: float) -> Workspace:
    """``(1 - s) W0 + s W1`` by brute force: the hull of all combinations of vertices."""
    P = ((1 - s) * W0.vertices[:, None] + s * W1.vertices[None]).reshape(-1, 2)
    return Workspace.from_vertices(P[ConvexHull(P).vertices])


def turns(V: np.ndarray) -> np.ndarray:
    """Cross products of consecutive edges: all positive for a strictly convex CCW polygon."""
    e = np.roll(V, -1, axis=0) - V
    e_in = np.roll(e, 1, axis=0)
    return e_in[:, 0] * e[:, 1] - e_in[:, 1] * e[:, 0]


# --- interpolation -------------------------------------------------------------------------
def test_shrinking_square_halfway_is_the_mean_square() -> None:
    W = SHRINK.at(20.0)
    half = (10.0 + SIDE_1 / 2) / 2  # the offsets interpolate: (10 + 7.07) / 2 = 8.536
    np.testing.assert_allclose(W.theta, [half] * 4, rtol=1e-14)
    np.testing.assert_array_equal(W.H, Workspace.square(20.0).H)
    np.testing.assert_allclose(W.vertices, Workspace.square(2 * half).vertices, rtol=1e-14)
    assert W.area == pytest.approx((2 * half) ** 2, rel=1e-14)  # 291.42 m^2, not 300: the side
    assert W.area == pytest.approx(291.4213562373095, rel=1e-12)  # is linear in time


def test_outside_the_keyframes_w_is_the_keyframe_itself() -> None:
    (t0, W0), (t1, W1) = SHRINK.keyframes
    assert SHRINK.at(-3.0) is W0 and SHRINK.at(t0) is W0
    assert SHRINK.at(t1) is W1 and SHRINK.at(1e6) is W1
    assert SHRINK.at(20.0) is not SHRINK.at(20.0)  # a new polygon in between
    single = WorkspaceSchedule(((2.0, W0),))
    assert all(single.at(t) is W0 for t in (-1.0, 2.0, 50.0))
    assert SHRINK.times == (5.0, 35.0)


def test_moving_scaling_hexagon_keeps_its_normals_and_interpolates_theta() -> None:
    W0 = Workspace.from_vertices(regular(6, 12.0, 0.2))
    W1 = Workspace.from_vertices(regular(6, 6.0, 0.2, center=(5.0, -3.0)))
    schedule = WorkspaceSchedule(((0.0, W0), (10.0, W1)))
    W = schedule.at(2.5)
    np.testing.assert_array_equal(W.H, W0.H)  # the same rows, in the same order
    np.testing.assert_allclose(W.theta, 0.75 * W0.theta + 0.25 * W1.theta, rtol=1e-14)
    np.testing.assert_allclose(W.vertices, regular(6, 10.5, 0.2, center=(1.25, -0.75)))


def test_rounded_keyframe_coordinates_keep_the_shared_normals() -> None:
    W0 = Workspace.from_vertices(np.round(regular(6, 12.0, 0.2), 6))
    W1 = Workspace.from_vertices(np.round(regular(6, 6.0, 0.2, center=(5.0, -3.0)), 6))
    assert not np.array_equal(W0.H, W1.H)  # the rounding turned the normals a little
    W = WorkspaceSchedule(((0.0, W0), (10.0, W1))).at(5.0)
    exact = minkowski(W0, W1, 0.5)
    assert len(W.theta) == 6 and len(exact.theta) > 6  # exactly, W(t) would have 12 edges
    assert exact.contains(W.vertices, tol=ANGLE_TOL * W.diameter).all()
    assert W.contains(exact.vertices).all()


def test_square_to_triangle_is_the_minkowski_combination() -> None:
    W0, W1 = Workspace.square(20.0), Workspace.from_vertices([[-10, -8], [14, -5], [1, 12]])
    W = WorkspaceSchedule(((0.0, W0), (4.0, W1))).at(1.0)
    exact = minkowski(W0, W1, 0.25)
    assert len(W.theta) == 7  # 4 + 3 edge directions
    np.testing.assert_allclose(np.sort(W.vertices, axis=0), np.sort(exact.vertices, axis=0))
    # area of a combination: (1-s)^2 A0 + 2 s (1-s) A(W0, W1) + s^2 A1, mixed area from s = 1/2
    mixed = (4 * minkowski(W0, W1, 0.5).area - W0.area - W1.area) / 2
    assert W.area == pytest.approx(0.75**2 * W0.area + 0.375 * mixed + 0.25**2 * W1.area)


def test_right_after_a_keyframe_the_interpolant_stays_strictly_convex() -> None:
    """At s = 1e-9 the other keyframe's edges are ~1e-8 m long, two of its normals 1.2e-4
    rad from one of the first's: rounding turned one vertex the wrong way (found by
    hypothesis). Such an edge is dropped; W stays convex and within 1e-7 m of W0."""
    W0 = Workspace.from_vertices(
        [
            [13.1148053, 5.37896153],
            [-15.45388437, 4.13484891],
            [-18.30904256, -0.1497564],
            [7.06314252, -7.11069196],
        ]
    )
    W1 = Workspace.from_vertices(
        [
            [-4.47967599, -0.45596336],
            [9.18376343, -3.46554104],
            [18.42431305, -4.12546615],
            [6.01453513, 0.06242549],
            [-15.62803762, 4.44695309],
            [-11.97780479, 1.60215619],
        ]
    )
    W = WorkspaceSchedule(((0.0, W0), (1.0, W1)), max_edges=12).at(1e-9)
    assert np.all(turns(W.vertices) > 0)
    assert len(Workspace.from_vertices(W.vertices).theta) == len(W.theta)
    assert W0.contains(W.vertices, tol=1e-7).all() and W.contains(W0.vertices, tol=1e-7).all()


@st.composite
def convex_polygons(draw: st.DrawFn) -> Workspace:
    """An affine image of a polygon inscribed in a circle: 3 to 6 vertices, convex."""
    n = draw(st.integers(3, 6))
    gaps = np.array(draw(st.lists(st.floats(0.3, 1.0), min_size=n, max_size=n)))
    a = draw(st.floats(0.0, 2 * np.pi)) + 2 * np.pi * np.cumsum(gaps) / gaps.sum()
    phi = draw(st.floats(0.0, np.pi))
    rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    scale = np.diag([draw(st.floats(0.3, 20.0)), draw(st.floats(0.3, 20.0))])
    shift = np.array([draw(st.floats(-30.0, 30.0)), draw(st.floats(-30.0, 30.0))])
    return Workspace.from_vertices(np.column_stack([np.cos(a), np.sin(a)]) @ scale @ rot + shift)


@settings(max_examples=300, deadline=None)
@given(
    convex_polygons(), convex_polygons(), st.floats(0.0, 1.0, exclude_min=True, exclude_max=True)
)
def test_interpolants_are_convex_and_the_minkowski_combination(W0, W1, s) -> None:
    schedule = WorkspaceSchedule(((0.0, W0), (1.0, W1)), max_edges=12)
    W = schedule.at(s)
    assert len(W.theta) <= len(W0.theta) + len(W1.theta)
    assert np.all(turns(W.vertices) > 0) and W.area > 0
    assert len(Workspace.from_vertices(W.vertices).theta) == len(W.theta)  # convex, no spare row
    L = W.diameter
    on_row = np.einsum("ij,ij->i", W.H, W.vertices) - W.theta  # vertex k starts edge k ...
    ends = np.einsum("ij,ij->i", W.H, np.roll(W.vertices, -1, axis=0)) - W.theta  # ... on row k
    np.testing.assert_allclose(on_row, 0.0, atol=1e-9 * L)
    np.testing.assert_allclose(ends, 0.0, atol=1e-9 * L)
    exact = minkowski(W0, W1, s)
    assert W.contains(exact.vertices, tol=1e-9 * L).all()
    assert exact.contains(W.vertices, tol=ANGLE_TOL * L + 1e-9 * L).all()
    hull = schedule.envelope(0.0)
    assert hull.contains(np.vstack([W.vertices, W0.vertices, W1.vertices]), tol=1e-9 * L).all()


def test_envelope_of_a_translating_square_is_the_swept_rectangle() -> None:
    W0 = Workspace.square(2.0)
    schedule = WorkspaceSchedule(((0.0, W0), (10.0, Workspace.square(2.0, center=(10.0, 0.0)))))
    box = schedule.envelope(5.0).vertices
    np.testing.assert_allclose(box.min(axis=0), [4.0, -1.0])
    np.testing.assert_allclose(box.max(axis=0), [11.0, 1.0])
    assert schedule.envelope(-1.0).area == pytest.approx(24.0)
    assert schedule.envelope(10.0) is schedule.keyframes[-1][1]
    assert SHRINK.envelope(20.0).area == pytest.approx(SHRINK.at(20.0).area)


# --- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "keyframes,message",
    [
        ((), "at least one (time, Workspace) keyframe"),
        (((0.0, Workspace.square()), (0.0, Workspace.square(4.0))), "increase strictly"),
        (((3.0, Workspace.square()), (1.0, Workspace.square(4.0))), "increase strictly"),
        (((np.nan, Workspace.square()),), "must be finite"),
        (((0.0, regular(4, 1.0)),), "keyframe 0 must be a (time, Workspace) pair"),
        ((("0", Workspace.square()),), "keyframe 0 must be a (time, Workspace) pair"),
        (((True, Workspace.square()),), "keyframe 0 must be a (time, Workspace) pair"),
        ((Workspace.square(),), "keyframe 0 must be a (time, Workspace) pair"),
        (
            ((0.0, Workspace.from_vertices(regular(9, 10.0))),),
            "W has 9 edges but the generated solver allows at most 8; run "
            "`uavmpc-codegen --max-workspace-edges 9` first",
        ),
        (
            ((0.0, Workspace.square()), (1.0, Workspace.from_vertices(regular(9, 10.0)))),
            "the keyframe at t = 1 has 9 edges",
        ),
        (
            (
                (0.0, Workspace.from_vertices(regular(6, 10.0))),
                (2.0, Workspace.from_vertices(regular(6, 10.0, 0.3))),
            ),
            "W(t) between the keyframes at t = 0 and 2 (the normals of both) has 12 edges but "
            "the generated solver allows at most 8; run `uavmpc-codegen --max-workspace-edges "
            "12` first, or give the keyframes the same edge normals",
        ),
    ],
)
def test_bad_keyframes_are_rejected(keyframes, message) -> None:
    with pytest.raises(ValueError) as info:
        WorkspaceSchedule(keyframes)
    assert str(info.value).startswith("WorkspaceSchedule: ") and message in str(info.value)


def test_max_edges_and_time_are_checked() -> None:
    hexagons = ((0.0, Workspace.from_vertices(regular(6, 10.0))),)
    assert len(WorkspaceSchedule(hexagons, max_edges=6).at(0.0).theta) == 6
    with pytest.raises(ValueError, match="at most 5; run `uavmpc-codegen --max-workspace-edges 6"):
        WorkspaceSchedule(hexagons, max_edges=5)
    with pytest.raises(ValueError, match="max_edges must be an integer >= 3"):
        WorkspaceSchedule(hexagons, max_edges=2)
    with pytest.raises(ValueError, match="t must be finite"):
        SHRINK.at(np.inf)


# --- scenarios -----------------------------------------------------------------------------
SQUARE = "[[-10, -10], [10, -10], [10, 10], [-10, 10]]"
KEYFRAMES = f"""
duration = 10.0
[random_agents]
count = 3
[[workspace.keyframes]]
time = 0.0
vertices = {SQUARE}
[[workspace.keyframes]]
time = 5.0
H = [[0, -2], [1, 0], [0, 1], [-1, 0]]
theta = [10, 5, 5, 5]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "moving.toml"
    path.write_text(text)
    return path


def test_toml_keyframes_read_and_round_trip(tmp_path) -> None:
    sc = Scenario.from_toml(write(tmp_path, KEYFRAMES))
    assert sc.workspace_schedule.times == (0.0, 5.0)
    assert sc.workspace is sc.workspace_at(0.0) and sc.workspace.area == 400.0
    assert sc.workspace_at(2.5).area == pytest.approx(15.0**2)
    assert sc.workspace_at(8.0).area == pytest.approx(10.0**2)
    np.testing.assert_allclose(sc.workspace_at(5.0).theta, [5, 5, 5, 5])  # rows normalised
    data = sc.to_dict()
    assert [k["time"] for k in data["workspace"]["keyframes"]] == [0.0, 5.0]
    again = Scenario.from_dict(data)
    assert again.to_dict() == data
    np.testing.assert_allclose(again.workspace_at(2.5).vertices, sc.workspace_at(2.5).vertices)


def test_toml_halfspace_workspace_is_read(tmp_path) -> None:
    text = KEYFRAMES.split("[[workspace.keyframes]]")[0]
    text += "[workspace]\nH = [[0, -1], [1, 0], [0, 1], [-1, 0]]\ntheta = [10, 10, 10, 10]\n"
    sc = Scenario.from_toml(write(tmp_path, text))
    assert sc.workspace_schedule is None and sc.workspace_at(3.0) is sc.workspace
    np.testing.assert_allclose(np.sort(sc.workspace.vertices, axis=0), np.sort(eval(SQUARE), 0))
    assert sc.to_dict()["workspace"].keys() == {"vertices"}


_HEX = str(np.round(regular(6, 10.0, 0.1), 6).tolist())
_NONAGON = str(np.round(regular(9, 12.0), 6).tolist())


@pytest.mark.parametrize(
    "edit,key,allowed",
    [
        (lambda t: t.replace("time = 5.0", "time = 0.0"), "workspace.keyframes[2].time", "(0.0)"),
        (lambda t: t.replace("time = 0.0", "time = -1.0"), "workspace.keyframes[1].time", ">= 0"),
        (lambda t: t.replace("time = 5.0", ""), "workspace.keyframes[2].time", "missing"),
        (
            lambda t: t.replace(SQUARE, "[[0, 0], [10, 0], [2, 2], [0, 10]]"),
            "workspace.keyframes[1].vertices",
            "convex",
        ),
        (
            lambda t: t.replace("theta = [10, 5, 5, 5]", "theta = [10, 5, 5]"),
            "workspace.keyframes[2].theta",
            "one per row of H (4)",
        ),
        (
            lambda t: t.replace("theta = [10, 5, 5, 5]", "theta = [10, 5, 'x', 5]"),
            "workspace.keyframes[2].theta",
            "a number",
        ),
        (
            lambda t: t.replace("[-1, 0]]", "[1, 1]]"),
            "workspace.keyframes[2].H",
            "unbounded",
        ),
        (
            lambda t: t + f"vertices = {SQUARE}\n",
            "workspace.keyframes[2]",
            "either vertices or H and theta",
        ),
        (lambda t: t + "speed = 1.0\n", "workspace.keyframes[2].speed", "time, vertices, H, theta"),
        (
            lambda t: t.replace("H = [[0, -2], [1, 0], [0, 1], [-1, 0]]", ""),
            "workspace.keyframes[2].H",
            "missing",
        ),
        (
            lambda t: t.split("[[workspace.keyframes]]")[0] + "[workspace]\nkeyframes = []\n",
            "workspace.keyframes",
            "at least one keyframe",
        ),
        (
            lambda t: t.split("[[workspace.keyframes]]")[0] + "[workspace]\nkeyframes = 3\n",
            "workspace.keyframes",
            "array of tables [[workspace.keyframes]]",
        ),
        (
            lambda t: t.replace(
                "[[workspace.keyframes]]", f"[workspace]\nvertices = {SQUARE}\n", 1
            ).replace("time = 0.0", "[[workspace.keyframes]]\ntime = 0.0"),
            "workspace",
            "either keyframes or vertices",
        ),
        (
            lambda t: t.replace(SQUARE, _NONAGON),
            "workspace.keyframes[1].vertices",
            "uavmpc-codegen --max-workspace-edges 9",
        ),
        (
            lambda t: t.replace(SQUARE, _HEX),
            "workspace.keyframes",
            "(the normals of both) has 10 edges",
        ),
        (
            lambda t: (
                t
                + "[[faults]]\nagent = 1\nrotor = 1\neffectiveness = 0.5\ntime = 1.0\n"
                + "exit_target = [8.0, 0.0]\n"
            ),
            "faults[1].exit_target",
            "outside W (with a 'current' coordinate, the other one must be outside W's extent "
            "along its axis), at every time from the fault on",
        ),
    ],
)
def test_toml_keyframe_errors_name_the_key(tmp_path, edit, key, allowed) -> None:
    path = write(tmp_path, edit(KEYFRAMES))
    with pytest.raises(ScenarioError) as info:
        Scenario.from_toml(path)
    err = info.value
    assert (err.source, err.key) == (str(path), key) and allowed in err.problem


def test_exit_target_must_stay_outside_w_from_the_fault_on() -> None:
    """W shrinks from the 20 m to the 14.1 m square over [5 s, 35 s]: (8, 0) is outside W
    from t = 5 + 30 (10 - 8) / (10 - 7.07) = 25.5 s on."""
    agents = (AgentSpec((0.0, 0.0)),)

    def scenario(fault_time: float, target: tuple[float | None, float | None]) -> Scenario:
        fault = FaultSpec(0, 0, 0.6, fault_time, target)
        return Scenario("s", SHRINK.at(0.0), agents, 50.0, (fault,), workspace_schedule=SHRINK)

    assert scenario(26.0, (8.0, 0.0)).faults[0].exit_target == (8.0, 0.0)
    assert scenario(26.0, (8.0, None)).faults[0].exit_target == (8.0, None)
    for target in ((8.0, 0.0), (8.0, None)):
        with pytest.raises(ScenarioError, match="at every time from the fault on"):
            scenario(25.0, target)
    growing = WorkspaceSchedule(tuple((40.0 - t, W) for t, W in reversed(SHRINK.keyframes)))
    fault = FaultSpec(0, 0, 0.6, 1.0, (8.0, 0.0))  # outside W(1 s), inside it from 14.5 s on
    assert not growing.at(1.0).contains([8.0, 0.0]) and growing.at(18.0).contains([8.0, 0.0])
    with pytest.raises(ScenarioError) as info:
        Scenario("g", growing.at(0.0), agents, 50.0, (fault,), workspace_schedule=growing)
    assert info.value.key == "faults[1].exit_target"


def test_scenario_workspace_must_be_the_schedules_w0() -> None:
    agents = (AgentSpec((0.0, 0.0)),)
    with pytest.raises(ScenarioError) as info:
        Scenario("s", Workspace.square(18.0), agents, 10.0, workspace_schedule=SHRINK)
    assert info.value.key == "workspace" and "workspace_schedule.at(0.0)" in info.value.problem


# --- built-ins -----------------------------------------------------------------------------
def test_hexagon_builtin_is_a_regular_hexagon_of_400_m2() -> None:
    sc = builtin("hexagon")
    W = sc.workspace
    assert HEXAGON_RADIUS == pytest.approx(12.408064788027997)
    assert W.area == pytest.approx(400.0, rel=1e-12) and len(W.theta) == 6
    np.testing.assert_allclose(np.linalg.norm(W.vertices, axis=1), HEXAGON_RADIUS)
    edges = np.linalg.norm(np.roll(W.vertices, -1, axis=0) - W.vertices, axis=1)
    np.testing.assert_allclose(edges, HEXAGON_RADIUS)  # regular: sides = circumradius
    np.testing.assert_allclose(W.vertices[0], [HEXAGON_RADIUS, 0.0])
    starts = np.array([a.position for a in sc.agents])
    assert starts.shape == (7, 2) and W.contains(starts, tol=-1.0).all()  # 1 m margin
    assert sc.seed == DEFAULT_SEED and sc.workspace_schedule is None and sc.duration == 40.0


def test_shrinking_builtin_halves_the_square() -> None:
    sc, deploy = builtin("shrinking"), builtin("deploy")
    assert [a.position for a in sc.agents] == [a.position for a in deploy.agents]
    assert sc.workspace_schedule.times == (5.0, 35.0) and sc.duration == 60.0
    np.testing.assert_allclose(sc.workspace.vertices, deploy.workspace.vertices)
    assert sc.workspace_at(5.0) is sc.workspace
    assert sc.workspace_at(35.0).area == pytest.approx(200.0)
    assert sc.workspace_at(20.0).area == pytest.approx(SHRINK.at(20.0).area)
    assert Scenario.from_dict(sc.to_dict()).to_dict() == sc.to_dict()


def test_cli_runs_the_hexagon(tmp_path) -> None:
    assert cli.main(["--scenario", "hexagon", "--quiet", "--out", str(tmp_path)]) == 0
