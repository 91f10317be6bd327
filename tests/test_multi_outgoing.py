"""Several agents leaving at once: the working regions and safety regions of
``uavmpc.agent.regions`` (Chevet et al., J. Intell. Robot. Syst. 2020) against shapely, the
``"regions"`` avoidance in closed loop (the ``multi-outgoing`` built-in, and the paper's
single outgoing agent where the barycenter rule of IV-B fails) and its scenario schema."""

from __future__ import annotations

from dataclasses import replace
from itertools import product

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from uavmpc.agent.regions import BEHIND, LEFT, RIGHT, Corridors, safety_regions
from uavmpc.agent.settings import Mode
from uavmpc.geometry import Workspace
from uavmpc.native import load_library
from uavmpc.plots import animation, figures
from uavmpc.realism import Realism
from uavmpc.scenarios import QBALL, Scenario, ScenarioError, builtin
from uavmpc.sim.metrics import check_success, summarize
from uavmpc.sim.simulator import simulate
from uavmpc.trajectory import SavedRun
from uavmpc.voronoi import voronoi_cells

D = 1.5
AREA_TOL = 1e-6
TOL = 1e-9
HEXAGON = Workspace.from_vertices(12 * np.exp(2j * np.pi * np.arange(6) / 6)[:, None].view(float))
WORKSPACES = {"square": Workspace.square(20.0), "hexagon": HEXAGON}


def _ray_corridor(p: np.ndarray, e: np.ndarray, d: float) -> Polygon:
    """The corridor of a path as shapely sees it: the ray from p through e (long enough to
    leave W), buffered by d with square caps, so it also reaches d behind p."""
    u = (e - p) / np.linalg.norm(e - p)
    return LineString([p, p + 100.0 * u]).buffer(d, cap_style="square")


def _config(W: Workspace, n_paths: int, n_agents: int, seed: int):
    """Random outgoing agents inside W heading to targets outside it, and cooperating agents
    in W (some in the corridors), at least 0.3 m apart."""
    rng = np.random.default_rng(seed)
    lo, hi = W.vertices.min(axis=0), W.vertices.max(axis=0)
    pts = np.empty((0, 2))
    while len(pts) < n_paths + n_agents:
        p = rng.uniform(lo, hi)
        if W.contains(p, tol=0.0) and np.all(np.linalg.norm(pts - p, axis=1) > 0.3):
            pts = np.vstack([pts, p])
    angles = rng.uniform(0, 2 * np.pi, n_paths)
    targets = 40.0 * np.column_stack([np.cos(angles), np.sin(angles)])
    return pts[:n_paths], targets, pts[n_paths:]


CONFIGS = [(w, n_paths, seed) for w in WORKSPACES for n_paths in (1, 2, 3) for seed in range(4)]


@pytest.mark.parametrize(("w", "n_paths", "seed"), CONFIGS)
def test_working_regions_cover_w_minus_the_corridors(w, n_paths, seed) -> None:
    W = WORKSPACES[w]
    starts, targets, _ = _config(W, n_paths, 0, seed)
    paths = Corridors.through(starts, targets, D)
    shapely_W = Polygon(W.vertices)
    corridors = shapely.union_all(
        [_ray_corridor(p, e, D) for p, e in zip(starts, targets, strict=True)]
    )
    free = shapely_W.difference(corridors)
    regions = [
        paths.region(W, sides, D) for sides in product((LEFT, RIGHT, BEHIND), repeat=n_paths)
    ]
    polygons = [Polygon(R.vertices) for R in regions if R is not None]
    for R in polygons:
        assert R.difference(free).area < AREA_TOL, "a working region enters a corridor or leaves W"
    assert shapely.union_all(polygons).symmetric_difference(free).area < AREA_TOL
    for j, (p, e) in enumerate(zip(starts, targets, strict=True)):
        C = paths.corridor(W, j)
        ref = shapely_W.intersection(_ray_corridor(p, e, D))
        assert (C is None) == (ref.area < AREA_TOL)
        if C is not None:
            assert Polygon(C.vertices).symmetric_difference(ref).area < AREA_TOL


def _assert_rows_match_vertices(H: np.ndarray, theta: np.ndarray, V: np.ndarray) -> None:
    """Row k supports the edge from vertex k to vertex k+1 and holds every vertex."""
    assert np.allclose(np.einsum("ij,ij->i", H, V), theta, atol=1e-8)
    assert np.allclose(np.einsum("ij,ij->i", H, np.roll(V, -1, axis=0)), theta, atol=1e-8)
    assert np.all(V @ H.T <= theta + 1e-8)


@pytest.mark.parametrize(("w", "n_paths", "seed"), CONFIGS)
def test_safety_regions_are_the_cells_cut_by_the_regions(w, n_paths, seed) -> None:
    W = WORKSPACES[w]
    starts, targets, x = _config(W, n_paths, 9, seed)
    paths = Corridors.through(starts, targets, D)
    found = safety_regions(x, W, paths)
    segments = [LineString([p, e]) for p, e in zip(starts, targets, strict=True)]
    voronoi = [Polygon(c.vertices) for c in voronoi_cells(x, W)]
    cells = found.cells
    sigma = {}
    for i in range(len(x)):
        k = cells.nfaces[i]
        H, theta, V = cells.H[i, :k], cells.theta[i, :k], cells.vertices[i, :k]
        _assert_rows_match_vertices(H, theta, V)
        # the side kept to is the one the agent lies deepest in (or is nearest to)
        r = x[i] - starts
        u = (targets - starts) / np.linalg.norm(targets - starts, axis=1)[:, None]
        s, t = u[:, 0] * r[:, 1] - u[:, 1] * r[:, 0], np.sum(u * r, axis=1)
        margins = np.column_stack([s - D, -s - D, -t - D])
        assert np.all(margins[np.arange(n_paths), found.sides[i]] >= margins.max(axis=1) - TOL)
        R = found.working[i]
        assert R.area > 0 and np.all(R.vertices @ R.H.T <= R.theta + 1e-8)
        if found.blocked[i]:
            assert voronoi[i].intersection(Polygon(R.vertices)).area < AREA_TOL
            assert Polygon(V).symmetric_difference(voronoi[i]).area < AREA_TOL
            continue
        P = Polygon(V)
        sigma[i] = P
        assert P.symmetric_difference(voronoi[i].intersection(Polygon(R.vertices))).area < AREA_TOL
        hemmed_in = R is found.clear[i]  # no room d from the paths: clear of them only
        for seg in segments:
            assert P.distance(seg) >= (0.0 if hemmed_in else D - 1e-7)
        if R.contains(x[i], tol=0.0):
            assert P.distance(Point(x[i])) < 1e-9, "an agent in its region is in its safety region"
    for i, j in product(sigma, sigma):
        if i < j:
            assert sigma[i].intersection(sigma[j]).area < AREA_TOL


def test_blocked_agent_follows_the_one_in_front() -> None:
    """Two agents beside a path, one behind the other: the nearer one's cell lies in the
    corridor, so it aims at the closest point of its region with its Voronoi cell as the
    terminal set; the other leaves the corridor into its safety region."""
    W = Workspace.square(20.0)
    paths = Corridors.through([[-8.0, 0.0]], [[40.0, 0.0]], D)
    x = np.array([[2.0, 0.2], [2.0, 1.3], [-5.0, 6.0], [5.0, -6.0]])
    found = safety_regions(x, W, paths)
    assert found.blocked.tolist() == [True, False, False, False]
    assert found.sides[:, 0].tolist() == [LEFT, LEFT, LEFT, RIGHT]
    centers = np.array([[2.0, 0.3], [2.0, 4.0], [-5.0, 6.0], [5.0, -6.0]])
    targets = found.targets(x, centers, 0.9)
    np.testing.assert_allclose(targets[0], [2.0, D])  # the closest point of y >= d
    assert targets[1, 1] > D and np.allclose(targets[2:], x[2:])  # inside: stay
    edges = load_library().design.max_workspace_edges
    assert found.workspace(0, x[0], W, edges) is found.clear[0]  # still in the corridor
    assert found.workspace(2, x[2], W, edges) is found.working[2]
    assert found.working[2].vertices[:, 1].min() == pytest.approx(D)
    assert found.workspace(2, x[2], W, len(found.working[2].theta) - 1) is W  # too many edges


def test_an_agent_hemmed_in_between_two_paths_keeps_off_both() -> None:
    """Two opposite paths 2 m apart (< 2 d) with an agent between them: no room d from both,
    so its region is the strip between the paths themselves."""
    W = Workspace.square(20.0)
    paths = Corridors.through([[-8.0, 0.0], [8.0, 2.0]], [[40.0, 0.0], [-40.0, 2.0]], D)
    x = np.array([[0.0, 1.0], [0.0, 6.0]])
    found = safety_regions(x, W, paths)
    assert found.sides[0].tolist() == [LEFT, LEFT] and not found.blocked.any()
    strip = found.working[0]
    assert strip is found.clear[0]
    np.testing.assert_allclose([strip.vertices[:, 1].min(), strip.vertices[:, 1].max()], [0, 2])
    k = found.cells.nfaces[0]
    assert Polygon(strip.vertices).contains(Polygon(found.cells.vertices[0, :k]))
    assert found.working[1].vertices[:, 1].min() == pytest.approx(2.0 + D)


def test_a_cut_beyond_max_faces_names_the_codegen_option() -> None:
    """A 16-gon cell (16 neighbours around it) that a corridor clips at one vertex has 17."""
    m = load_library().dims["max_faces"]
    ring = 4.0 * np.exp(2j * np.pi * np.arange(m) / m)[:, None].view(float)
    x = np.vstack([[0.0, 0.0], ring])
    v = np.array([np.cos(np.pi / m), np.sin(np.pi / m)])  # towards a vertex of the 16-gon
    p = (1.99 + D) * v
    paths = Corridors.through([p], [p + 40 * np.array([-v[1], v[0]])], D)
    with pytest.raises(ValueError, match=f"uavmpc-codegen --max-faces {2 * m}"):
        safety_regions(x, Workspace.square(20.0), paths)


# --- closed loop ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def multi(tmp_path_factory):
    traj = simulate(builtin("multi-outgoing"))
    run_dir = tmp_path_factory.mktemp("multi-outgoing")
    traj.save(run_dir, summarize(traj))
    return traj, run_dir


def test_multi_outgoing_meets_its_criteria(multi) -> None:
    traj, _ = multi
    sc = traj.scenario
    assert sc.avoidance == "regions" and len(sc.faults) == 3
    assert len({f.time for f in sc.faults}) == 1 and len({f.agent for f in sc.faults}) == 3
    assert check_success(traj) == []
    faulty = [f.agent for f in sc.faults]
    assert np.all(traj.mode[-1, faulty] == Mode.LEFT)
    assert not sc.workspace.contains(traj.x[-1, faulty, :2]).any()
    avoid = traj.mode == Mode.AVOID
    assert avoid.any(axis=0).sum() == len(sc.agents) - 3, "every cooperating agent avoided"
    assert traj.wall_time < traj.t[-1], "slower than real time"


def test_multi_outgoing_plots_draw_the_corridors(multi) -> None:
    traj, run_dir = multi
    run = SavedRun.load(run_dir)
    assert run.corridor == traj.scenario.corridor
    legend = figures._fig2_trajectories(run).legends[0]
    assert "corridors at t = 20.0 s" in [t.get_text() for t in legend.get_texts()]
    frames = animation._SwarmFrames(run)
    k = int(np.searchsorted(run.t, 20.4))
    frames.render(k)
    assert len(frames.corridors.get_paths()) == 3
    cells = [Polygon(p.vertices) for p in frames.cells.get_paths()]
    assert len(cells) == 4 and all(c.area > 0 for c in cells)
    corridors = shapely.union_all([Polygon(p.vertices) for p in frames.corridors.get_paths()])
    assert all(c.intersection(corridors).area < AREA_TOL for c in cells)


def _coop_to_outgoing(traj) -> float:
    """Smallest distance at the samples between a cooperating and an outgoing agent."""
    faulty = [f.agent for f in traj.scenario.faults]
    coop = [i for i in range(len(traj.scenario.agents)) if i not in faulty]
    p = traj.x[..., :2]
    return float(np.nanmin(np.linalg.norm(p[:, coop, None] - p[:, None, faulty], axis=-1)))


def test_regions_keep_an_agent_between_two_paths_clear() -> None:
    """multi-outgoing, seed 4: agent 5 starts 0.24 m beside agent 2's path and 1.21 m beside
    the line of agent 1 flying away from it (the whole-line regions left it no room)."""
    traj = simulate(builtin("multi-outgoing", seed=4))
    assert check_success(traj) == []
    assert _coop_to_outgoing(traj) >= traj.scenario.corridor


@pytest.mark.parametrize("seed", [1, 4, 7])
def test_regions_fix_single_outgoing_seeds_the_barycenter_fails(seed) -> None:
    """outgoing, seeds 1, 4, 7: the barycenter rule (IV-B) tilts 0.032 rad over the bound,
    leaves an agent settling, and chases an agent lying on the exit line to 0.82 m; the
    working regions meet every criterion and keep the others a corridor away."""
    paper = simulate(builtin("outgoing", seed=seed))
    assert paper.scenario.avoidance == "barycenter" and check_success(paper) != []
    traj = simulate(replace(builtin("outgoing", seed=seed), avoidance="regions"))
    assert check_success(traj) == []
    assert _coop_to_outgoing(traj) >= traj.scenario.corridor
    if seed == 7:
        assert paper.closest[0] < paper.scenario.safety_distance < traj.closest[0]


# --- schema --------------------------------------------------------------------------------
def test_avoidance_setting_schema() -> None:
    data = builtin("outgoing").to_dict()
    assert data["controller"]["avoidance"] == "barycenter"
    assert builtin("multi-outgoing").to_dict()["controller"]["avoidance"] == "regions"
    data["controller"] |= {"avoidance": "regions", "corridor": 2.0}
    sc = Scenario.from_dict(data, source="x.toml")
    assert (sc.controller_settings.avoidance, sc.controller_settings.corridor) == ("regions", 2.0)
    assert Scenario.from_dict(sc.to_dict()).to_dict() == sc.to_dict()
    for value, key, allowed in [
        ("voronoi", "controller.avoidance", "allowed: 'barycenter' or 'regions'"),
        (3, "controller.avoidance", "allowed: 'barycenter' or 'regions'"),
        (0.0, "controller.corridor", "allowed: a positive number"),
    ]:
        bad = {**data, "controller": {**data["controller"], key.split(".")[1]: value}}
        with pytest.raises(ScenarioError) as info:
            Scenario.from_dict(bad, source="x.toml")
        assert info.value.key == key and allowed in str(info.value)
        assert str(info.value).startswith(f"x.toml: {key}: got {value!r}")


def test_regions_on_a_delayed_lossy_network_each_agent_from_its_own_view() -> None:
    """With delayed and lost broadcasts each cooperating agent builds its working region
    from what it received: the corridors of the faulty agents where it takes them to be
    (``Neighbourhoods.own_regions``). Two agents leaving at once, 0.2 s delay, 10 % loss:
    every criterion holds and the others keep clear of the faulty ones (measured 2.87 m)."""
    sc = replace(builtin("multi-outgoing"), realism=Realism(delay=0.2, packet_loss=0.1))
    traj = simulate(sc)
    assert check_success(traj) == []
    assert traj.closest[0] > 2.0


def test_regions_fly_the_qball_outgoing_without_the_barycenter_rules_collisions() -> None:
    """outgoing on the Qball-X4 as it is (flight design, its rotors, noise, delay, loss and
    wind): with the barycenter rule the faulty agent passed 0.18 m from another (seed 5);
    with the working regions, each agent's own, every criterion holds (seeds 0-19 measured:
    20/20, closest approach 1.60 m)."""
    sc = replace(builtin("outgoing"), realism=QBALL, duration=80.0, avoidance="regions")
    traj = simulate(sc.with_overrides(design="flight"))
    assert check_success(traj) == []
    assert traj.closest[0] > 1.5
