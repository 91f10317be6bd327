"""The batched entry points of the generated code (one foreign call per sampling step)
against the per-agent ones they replace in the simulator."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from polygon_cases import bounded_cases, infeasible_cases, unbounded_cases
from qp_cases import FAMILIES, instance

from uavmpc import LpStatus, MpcSolver, QpStatus, load_library, solve_chebyshev
from uavmpc.agent.cells import tessellate
from uavmpc.geometry import Workspace
from uavmpc.model import hover_state
from uavmpc.native import QpBatch
from uavmpc.sim.plant import Plant, PlantStep
from uavmpc.sim.recording import closest_pair
from uavmpc.solvers import chebyshev_centers
from uavmpc.voronoi import Tessellation, voronoi_cells


def _swarm(n: int, seed: int) -> tuple[np.ndarray, Workspace]:
    side = 20.0 * np.sqrt(max(n, 10) / 10)
    x = np.random.default_rng(seed).uniform(-side / 2 + 0.1, side / 2 - 0.1, (n, 2))
    return x, Workspace.square(side)


def _assert_same_cells(T: Tessellation, x: np.ndarray, W: Workspace) -> None:
    for i, ref in enumerate(voronoi_cells(x, W)):
        cell = T.cell(i)
        np.testing.assert_array_equal(cell.face_owner, ref.face_owner)
        for a, b in ((cell.H, ref.H), (cell.theta, ref.theta), (cell.vertices, ref.vertices)):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    m = load_library().dims["max_faces"]
    pad = np.arange(m)[None] >= T.nfaces[:, None]
    assert np.all(T.theta[pad] == np.inf) and np.all(T.H[pad] == 0.0)


@pytest.mark.parametrize("n", [3, 4, 7, 10, 30, 100, 300])
def test_tessellate_equals_voronoi_cells(n: int) -> None:
    for seed in range(3):
        x, W = _swarm(n, seed)
        _assert_same_cells(tessellate(x, W), x, W)


def test_tessellate_hexagon_and_degenerate_swarms() -> None:
    hexagon = Workspace.from_vertices(
        [[10 * np.cos(a), 10 * np.sin(a)] for a in np.linspace(0, 2 * np.pi, 7)[:-1]]
    )
    grid = np.stack(np.meshgrid([-3.0, 0.0, 3.0], [-3.0, 0.0, 3.0]), -1).reshape(-1, 2)
    line = np.column_stack([np.linspace(-5, 5, 6), np.linspace(-2, 2, 6)])
    for x in (grid, line, grid[:1], grid[:2], np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])):
        _assert_same_cells(tessellate(x, hexagon), x, hexagon)


def test_tessellate_beyond_max_faces_names_the_codegen_option() -> None:
    m = load_library().dims["max_faces"]
    ring = 3.0 * np.column_stack(
        [
            np.cos(np.arange(m + 2) * 2 * np.pi / (m + 2)),
            np.sin(np.arange(m + 2) * 2 * np.pi / (m + 2)),
        ]
    )
    x = np.vstack([[0.0, 0.0], ring])
    with pytest.raises(ValueError, match=rf"agent 0 has {m + 2} faces.*uavmpc-codegen --max-faces"):
        tessellate(x, Workspace.square(20.0))


def test_tessellate_rejects_coincident_and_outside_agents() -> None:
    W = Workspace.square(20.0)
    with pytest.raises(ValueError, match=r"agents \[\(1, 2\)\] coincide"):
        tessellate([[0.0, 0.0], [3.0, 3.0], [3.0, 3.0 + 1e-9], [-4.0, 2.0]], W)
    with pytest.raises(ValueError, match=r"agents \[1\] lie outside W"):
        tessellate([[0.0, 0.0], [30.0, 0.0], [-4.0, 2.0]], W)


def test_chebyshev_centers_equal_single_solves() -> None:
    m = load_library().dims["max_faces"]
    cases = bounded_cases("irregular", 40) + infeasible_cases(10) + unbounded_cases(10)
    H, theta = np.zeros((len(cases), m, 2)), np.full((len(cases), m), np.inf)
    nfaces = np.array([len(c[1]) for c in cases])
    for i, (Hi, ti, *_) in enumerate(cases):
        H[i, : len(ti)], theta[i, : len(ti)] = Hi, ti
    centers, radii, status = chebyshev_centers(H, theta, nfaces)
    for i, (Hi, ti, *_) in enumerate(cases):
        ref = solve_chebyshev(Hi, ti)
        assert status[i] == ref.status
        np.testing.assert_array_equal(centers[i], ref.center)
        np.testing.assert_array_equal(radii[i], ref.radius)
    assert {LpStatus.OPTIMAL, LpStatus.INFEASIBLE, LpStatus.UNBOUNDED} <= set(status.tolist())
    with pytest.raises(ValueError, match="nfaces"):
        chebyshev_centers(H, theta, nfaces + m)


def test_lp_results_own_their_arrays_and_threads_keep_apart() -> None:
    """The LP entry points reuse per-thread buffers: a result must not change with later
    calls, and threads solving at the same time must each get their own answers."""
    cases = [c[:2] for c in bounded_cases("irregular", 40)]
    refs = [solve_chebyshev(H, t) for H, t in cases]
    kept = refs[0].center.copy()
    m = load_library().dims["max_faces"]
    H, theta = np.zeros((2, m, 2)), np.full((2, m), np.inf)
    for i in range(2):
        H[i, : len(cases[i][1])], theta[i, : len(cases[i][1])] = cases[i]
    nfaces = np.array([len(cases[0][1]), len(cases[1][1])])
    centers, radii, _ = chebyshev_centers(H, theta, nfaces)
    chebyshev_centers(H[::-1], theta[::-1], nfaces[::-1])
    solve_chebyshev(*cases[1])
    np.testing.assert_array_equal(refs[0].center, kept)
    np.testing.assert_array_equal(centers[0], kept)
    assert radii[1] == refs[1].radius

    def worker(offset: int) -> list:
        return [solve_chebyshev(*cases[(i + offset) % len(cases)]) for i in range(300)]

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(worker, range(4)))
    for offset, res in enumerate(results):
        for i, r in enumerate(res):
            ref = refs[(i + offset) % len(cases)]
            np.testing.assert_array_equal(r.center, ref.center)
            assert r.radius == ref.radius and r.status == ref.status
    with pytest.raises(ValueError, match="nfaces"):
        chebyshev_centers(H, theta, np.array([-1, 3]))


def test_qp_batch_equals_one_solver_per_agent() -> None:
    """Interleaved solves in one batch keep each slot's warm start apart."""
    design = load_library().design
    rng = np.random.default_rng(7)
    runs = [[instance(f, rng, design) for _ in range(30)] for f in FAMILIES]
    batch = QpBatch(len(FAMILIES))
    in_batch = [MpcSolver(batch=batch, slot=j) for j in range(len(FAMILIES))]
    alone = [MpcSolver() for _ in FAMILIES]
    for step in range(30):
        for j, run in enumerate(runs):
            x0, x_obj, kw = run[step]
            in_batch[j].pack(x0, x_obj, **kw)
        status = batch.solve(np.arange(len(FAMILIES))[::-1])  # any order of slots
        for j in range(len(FAMILIES)):
            row = len(FAMILIES) - 1 - j
            got = in_batch[j].solution(status[row], batch.z[row], batch.y[row], batch.info[row])
            x0, x_obj, kw = runs[j][step]
            ref = alone[j].solve(x0, x_obj, **kw)
            assert got.status == ref.status == QpStatus.OPTIMAL
            np.testing.assert_array_equal(got.inputs, ref.inputs)
            np.testing.assert_array_equal(got.states, ref.states)
            assert got.iterations == ref.iterations


def test_qp_batch_rejects_bad_slots() -> None:
    batch = QpBatch(2)
    with pytest.raises(ValueError, match=r"slots must lie in \[0, 2\)"):
        batch.solve(np.array([0, 2]))
    with pytest.raises(ValueError, match="capacity must be an integer >= 1"):
        QpBatch(0)
    with pytest.raises(ValueError, match=r"slot must lie in \[0, 2\)"):
        MpcSolver(batch=batch, slot=5)


def test_plant_advance_equals_rk4_steps_and_watches_every_substep() -> None:
    plant = Plant()
    p = plant.params
    rng = np.random.default_rng(3)
    n, substeps, h = 12, 10, p.Ts / 10
    x = np.array([hover_state(rng.uniform(-9, 9, 2), p) for _ in range(n)])
    x[:, 6:8] = rng.uniform(-3, 3, (n, 2))
    x[0, :2], x[1, :2], x[1, 6:8], x[0, 6:8] = [0, 0], [0.8, 0.3], [-4, 0], [4, 0]  # they pass
    u = p.hover_input() + rng.uniform(-0.01, 0.01, (n, 4))
    eta = np.ones((n, 4))
    eta[2, 1] = 0.6
    ref, peak_ref, best = x.copy(), np.full((n, 12), np.nan), (np.inf, -1, -1, -1)
    for s in range(1, substeps + 1):
        ref = plant.rk4_step(ref, u, eta, h)
        peak_ref = np.fmax(peak_ref, np.abs(ref))
        d, a, b = closest_pair(ref[:, :2])
        if d < best[0]:
            best = (d, s, a, b)
    peak, closest = np.full((n, 12), np.nan), np.array([np.inf, 0, -1, -1])
    assert plant.advance(x, u, eta, h, substeps, peak, closest) == -1
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(peak, peak_ref, rtol=0, atol=1e-14)
    assert closest[0] == pytest.approx(best[0], abs=1e-12) and best[0] < 0.31
    assert best[1] == 5  # mid-period: invisible at the samples
    assert tuple(closest[1:]) == best[1:] or tuple(closest[1:]) == (best[1], best[3], best[2])


def test_plant_advance_watches_a_crowded_band_as_all_pairs() -> None:
    """The sweep's band along x holds every agent (a column): the pairs it skips by their
    distance along y leave its closest pair that of all pairs at every sub-step."""
    plant = Plant()
    p = plant.params
    rng = np.random.default_rng(8)
    n, substeps, h = 150, 4, p.Ts / 4
    x = np.array([hover_state(np.array([rng.uniform(0, 0.3), y]), p) for y in range(n)])
    x[:, 6:8] = rng.uniform(-1, 1, (n, 2))
    u, eta = np.tile(p.hover_input(), (n, 1)), np.ones((n, 4))
    ref, best, upper = x.copy(), (np.inf, -1, -1, -1), np.triu_indices(n, 1)
    for s in range(1, substeps + 1):
        ref = plant.rk4_step(ref, u, eta, h)
        d = np.linalg.norm(ref[:, None, :2] - ref[None, :, :2], axis=-1)[upper]
        if d.min() < best[0]:
            best = (d.min(), s, upper[0][d.argmin()], upper[1][d.argmin()])
    peak, closest = np.full((n, 12), np.nan), np.array([np.inf, 0, -1, -1])
    assert plant.advance(x, u, eta, h, substeps, peak, closest) == -1
    assert closest[0] == pytest.approx(best[0], abs=1e-12) and best[0] < 1.0
    assert closest[1] == best[1] and {closest[2], closest[3]} == {best[2], best[3]}


def test_plant_advance_reports_divergence() -> None:
    plant = Plant()
    x = np.array([hover_state(np.zeros(2), plant.params), hover_state(np.ones(2), plant.params)])
    u = np.vstack([plant.params.hover_input(), np.full(4, np.inf)])
    peak, closest = np.full((2, 12), np.nan), np.array([np.inf, 0, -1, -1])
    assert plant.advance(x, u, np.ones((2, 4)), 0.02, 10, peak, closest) == 1


def test_closest_pair_of_a_large_swarm_is_the_all_pairs_one() -> None:
    """Past 64 points a k-d tree finds the pair: the same as all pairs, ties included (two
    agents at one point)."""
    rng = np.random.default_rng(5)
    for n in (65, 300):
        pts = rng.uniform(0, 50, (n, 2))
        i, j = np.triu_indices(n, 1)
        d = np.linalg.norm(pts[i] - pts[j], axis=1)
        m = int(np.argmin(d))
        assert closest_pair(pts) == (pytest.approx(d[m], abs=1e-12), i[m], j[m])
    pts[17] = pts[203]
    assert closest_pair(pts) == (0.0, 17, 203)


@pytest.mark.parametrize("disturbed", [False, True])
@pytest.mark.parametrize("rows", [slice(0, 5), np.array([1, 4, 6, 7])])
def test_plant_step_bound_once_equals_plant_advance(rows, disturbed: bool) -> None:
    """The simulator's bound plant call (a slice of the agents worked on in place, or an
    index array gathered and scattered) moves the agents as Plant.advance does, call after
    call, and reads a fault written into the effectiveness between calls."""
    plant = Plant()
    p, rng = plant.params, np.random.default_rng(11)
    x = np.array([hover_state(rng.uniform(-9, 9, 2), p) for _ in range(8)])
    x[:, 6:8] = rng.uniform(-2, 2, (8, 2))
    eta, peak = np.ones((8, 4)), np.full((8, 12), np.nan)
    ref_x, ref_peak, idx = x.copy(), peak.copy(), np.arange(8)[rows]
    h, tau = p.Ts / 10, (1 / 15 if disturbed else 0.0)
    step = PlantStep(plant, rows, x, peak, eta, h, 10, disturbed, tau)
    rotor = np.tile(p.hover_input(), (len(idx), 1))
    accel = rng.uniform(-0.3, 0.3, (len(idx), 2))
    best = np.inf
    for k in range(3):
        if k == 2:
            eta[idx[0], 1] = 0.7
        u = p.hover_input() + rng.uniform(-0.02, 0.02, (len(idx), 4))
        step.rotor[:], step.accel[:] = rotor, accel  # the applied inputs before the call
        xr, pr, closest = ref_x[idx], ref_peak[idx], np.array([best, 0.0, -1.0, -1.0])
        kw = {"rotor": rotor, "accel": accel, "rotor_tau": tau} if disturbed else {}
        assert plant.advance(xr, u, eta[idx], h, 10, pr, closest, **kw) == -1
        ref_x[idx], ref_peak[idx] = xr, pr
        assert step.advance(u, best) == -1
        np.testing.assert_array_equal(x, ref_x)
        np.testing.assert_array_equal(peak, ref_peak)
        np.testing.assert_array_equal(step.closest, closest)
        if disturbed:
            np.testing.assert_array_equal(step.rotor, rotor)
        best = min(best, closest[0])


def test_a_bound_call_refuses_what_c_cannot_take() -> None:
    from uavmpc.native import bind

    with pytest.raises(TypeError, match="cannot pass a str to the generated C"):
        bind(load_library(), "plant_advance", 1, "x")
