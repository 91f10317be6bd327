"""The realism options (``uavmpc.realism``): off is the paper's plant bit for bit; rotor lag,
sensor noise, delayed and lost broadcasts and wind each against a hand-derived or
statistical reference; the ``noisy`` built-in against its success criteria; the schema."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavmpc.agent.cells import coincident, receiver_sites, tessellate, tessellate_views
from uavmpc.geometry import Workspace
from uavmpc.model import QuadrotorParams, hover_state
from uavmpc.native import load_library
from uavmpc.realism import ROTOR_TAU, Realism
from uavmpc.scenarios import NOISY, AgentSpec, Scenario, ScenarioError, builtin
from uavmpc.sim.disturbances import Wind
from uavmpc.sim.metrics import check_success, convergence_time
from uavmpc.sim.plant import Plant
from uavmpc.sim.simulator import simulate

P = QuadrotorParams()


def _with(name: str, duration: float | None = None, seed: int = 5, **options) -> Scenario:
    sc = builtin(name, seed)
    changes = {"realism": Realism(**options)}
    if duration is not None:
        changes["duration"] = duration
    return dataclasses.replace(sc, **changes)


@pytest.fixture(scope="module")
def noisy():
    return simulate(builtin("noisy"))


# --- off: the paper's plant -----------------------------------------------------------------
def test_realism_off_is_the_papers_plant_bit_for_bit() -> None:
    """Every sample of the incoming run is the paper's plant (``uavmpc_plant_advance``)
    applied to the previous one with the recorded inputs, to the last bit."""
    traj = simulate(builtin("incoming"))
    assert builtin("incoming").realism == Realism() and not Realism().enabled
    assert traj.realism is None and "realism" not in traj.scenario.to_dict()
    plant, n = Plant(), traj.scenario.substeps
    for k in range(len(traj.t) - 1):
        on = np.flatnonzero(traj.active[k] & traj.active[k + 1])
        x = np.ascontiguousarray(traj.x[k, on])
        peak, closest = np.full(x.shape, np.nan), np.array([np.inf, 0.0, -1.0, -1.0])
        assert (
            plant.advance(x, traj.u[k, on], np.ones((len(on), 4)), P.Ts / n, n, peak, closest) == -1
        )
        assert np.array_equal(x, traj.x[k + 1, on]), k


def test_disturbed_plant_without_lag_or_wind_is_the_papers_plant() -> None:
    plant = Plant()
    rng = np.random.default_rng(0)
    x = np.array([hover_state(rng.uniform(-5, 5, 2), P) for _ in range(3)])
    x[:, 3:12] = rng.uniform(-0.1, 0.1, (3, 9))
    u = P.hover_input() + rng.uniform(-0.01, 0.01, (3, 4))
    eta = np.ones((3, 4))
    ref = plant.rk4_step(x, u, eta, 0.02)
    r0 = np.tile(P.hover_input(), (3, 1))
    out, rotor = plant.rk4_step(x, u, eta, 0.02, rotor=r0, accel=np.zeros((3, 2)))
    np.testing.assert_allclose(out, ref, rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(rotor, u)  # no lag: the applied inputs are the commanded ones


# --- rotor lag --------------------------------------------------------------------------------
def _climb(tau: float, t_end: float, du: np.ndarray, n: int = 1000):
    """A hovering agent after a step du of the commanded rotor inputs, the rotors at hover,
    over n RK4 steps."""
    plant = Plant()
    x = hover_state(np.zeros(2), P)[None].copy()
    rotor = P.hover_input()[None].copy()
    u = P.hover_input()[None] + du
    peak, closest = np.full((1, 12), np.nan), np.array([np.inf, 0, -1, -1])
    plant.advance(x, u, np.ones((1, 4)), t_end / n, n, peak, closest, rotor=rotor, rotor_tau=tau)
    return x[0], rotor[0]


@pytest.mark.parametrize("tau", [0.01, ROTOR_TAU, 0.2])
def test_rotor_lag_follows_the_first_order_response(tau: float) -> None:
    """Equal steps on the four rotors give no torque: the agent climbs with the thrust of the
    rotors' first-order response. Hand-derived, with r(t) = u_bar + du (1 - e^(-t/tau)):
    vz(t) = (4 K du / m) (t - tau (1 - e^(-t/tau))),
    z(t) - z_bar = (4 K du / m) (t^2 / 2 - tau t + tau^2 (1 - e^(-t/tau)))."""
    du, t = 0.002, 0.5
    x, rotor = _climb(tau, t, np.full(4, du))
    e = np.exp(-t / tau)
    np.testing.assert_allclose(rotor, P.hover_input() + du * (1 - e), rtol=1e-13)
    a = 4 * P.K * du / P.m
    np.testing.assert_allclose(x[8], a * (t - tau * (1 - e)), rtol=1e-7)
    np.testing.assert_allclose(
        x[2] - P.z_bar, a * (t * t / 2 - tau * t + tau**2 * (1 - e)), rtol=1e-7
    )
    np.testing.assert_allclose(x[[0, 1, 3, 4, 5, 6, 7, 9, 10, 11]], 0.0, atol=1e-12)
    # the lag slows the response: the lag-free climb is a t^2 / 2
    x0, _ = _climb(0.0, t, np.full(4, du))
    np.testing.assert_allclose(x0[2] - P.z_bar, a * t * t / 2, rtol=1e-12)
    assert x[2] < x0[2] and x[8] < x0[8]


def test_rotor_states_in_a_run_follow_the_commands_exactly() -> None:
    """Over every sampling period the recorded applied inputs decay to the commanded ones as
    r(k+1) = u(k) + (r(k) - u(k)) e^(-Ts/tau): the rotor state is carried between samples."""
    tau = 0.05
    traj = simulate(_with("deploy", 4.0, rotor_tau=tau))
    r, u = traj.realism.rotor, traj.u
    np.testing.assert_array_equal(r[0], np.tile(P.hover_input(), (7, 1)))  # joined hovering
    expected = u[:-1] + (r[:-1] - u[:-1]) * np.exp(-P.Ts / tau)
    np.testing.assert_allclose(r[1:], expected, rtol=1e-12, atol=1e-15)
    assert np.abs(r[1:] - u[:-1]).max() > 1e-4  # they did lag


def test_rotor_lag_refines_the_sub_step() -> None:
    assert Realism().plant_substeps(0.2, 10) == 10
    assert Realism(rotor_tau=ROTOR_TAU).plant_substeps(0.2, 10) == 10
    assert Realism(rotor_tau=0.005).plant_substeps(0.2, 10) == 40
    assert Realism(rotor_tau=0.001).plant_substeps(0.2, 10) == 200


# --- sensor noise -----------------------------------------------------------------------------
def test_sensor_noise_has_the_configured_statistics_and_reaches_the_controller() -> None:
    sigma_p, sigma_v = 0.05, 0.03
    sc = _with("deploy", 20.0, position_noise=sigma_p, velocity_noise=sigma_v)
    traj = simulate(sc, record=True)
    err = traj.realism.measured - traj.x  # (T, N, 12), every agent present throughout
    n = err.shape[0] * err.shape[1]
    for k, sigma in [
        (0, sigma_p),
        (1, sigma_p),
        (2, sigma_p),
        (6, sigma_v),
        (7, sigma_v),
        (8, sigma_v),
    ]:
        e = err[..., k].ravel()
        assert abs(e.mean()) < 4 * sigma / np.sqrt(n), k
        assert abs(e.std() / sigma - 1) < 4 / np.sqrt(2 * n), k
    assert np.all(err[..., [3, 4, 5, 9, 10, 11]] == 0)  # attitude and rates exact
    # the QPs started from the measured states (deviations from hover, in time order)
    lib = load_library()
    start = lib.params["x0"]["offset"]
    x0 = traj.recorded.qp_params[:, start : start + 12]
    measured = traj.realism.measured[traj.recorded.qp_step, traj.recorded.qp_agent]
    measured[:, 2] -= P.z_bar  # the QP's states are deviations from hover
    np.testing.assert_array_equal(x0, measured)
    # seeded: the same run again is identical, another seed draws other noise
    again = simulate(sc)
    np.testing.assert_array_equal(again.x, traj.x)
    other = simulate(dataclasses.replace(sc, seed=6, agents=sc.agents))
    assert not np.allclose(other.realism.measured - other.x, err)


# --- delay and packet loss ----------------------------------------------------------------
@pytest.mark.parametrize(("delay", "steps"), [(0.4, 2), (0.3, 2), (0.29, 1)])
def test_delayed_neighbours_are_seen_where_they_were_delay_earlier(delay, steps) -> None:
    traj = simulate(_with("deploy", 6.0, delay=delay))
    seen, x = traj.realism.seen, traj.x
    W = traj.scenario.workspace
    assert Realism(delay=delay).delay_steps(P.Ts) == steps
    n = x.shape[1]
    off = ~np.eye(n, dtype=bool)
    assert np.all(np.isnan(seen[:steps][:, off]))  # nothing received yet
    for k in range(steps, len(traj.t)):
        truth = W.closest_point(x[k - steps, :, :2])
        for r in range(n):
            np.testing.assert_array_equal(seen[k, r, off[r]], truth[off[r]])
            np.testing.assert_array_equal(seen[k, r, r], W.closest_point(x[k, r, :2]))
    assert check_success(simulate(_with("deploy", 40.0, delay=delay))) == []


def test_packet_loss_rate_and_the_receiver_keeps_the_last_position() -> None:
    p = 0.3
    traj = simulate(_with("deploy", 30.0, packet_loss=p))
    rec = traj.realism
    attempts = int(rec.attempted.sum())
    assert attempts == (len(traj.t)) * 7 * 6
    assert abs(rec.loss_rate - p) < 4 * np.sqrt(p * (1 - p) / attempts)
    # the position used for each neighbour is where it was at the last broadcast received
    last = np.zeros((7, 7), dtype=int)
    stale = 0
    W = traj.scenario.workspace
    for k in range(len(traj.t)):
        last = np.where(rec.delivered[k], k, last)
        for r in range(7):
            for s in range(7):
                if r != s and rec.delivered[: k + 1, r, s].any():
                    where = W.closest_point(traj.x[last[r, s], s, :2])
                    np.testing.assert_array_equal(rec.seen[k, r, s], where)
                    stale += last[r, s] < k
    assert stale > 0.2 * attempts


def test_ideal_network_through_the_per_agent_path_equals_the_shared_tessellation() -> None:
    """The per-agent cells (one view per agent, agent.cells.tessellate_views) with nothing lost
    reproduce the shared tessellation, the outgoing agent's broadcast included."""
    ideal = simulate(builtin("outgoing"))
    per_agent = simulate(_with("outgoing", packet_loss=1e-15))
    assert per_agent.realism.loss_rate == 0.0
    np.testing.assert_array_equal(per_agent.mode, ideal.mode)
    np.testing.assert_allclose(per_agent.x, ideal.x, rtol=0, atol=1e-8)
    np.testing.assert_allclose(per_agent.cell_center, ideal.cell_center, rtol=0, atol=1e-8)


def test_received_sites_are_projected_and_deduplicated() -> None:
    W = Workspace.square(20.0)
    senders = [np.array([0, 5, 7, 8, 9])]
    received = [np.array([[1.0, 1.0], [2.0, 2.0], [2.0, 2.0 + 1e-7], [30.0, 0.0], [12, 14]])]
    [(agents, sites, index)] = receiver_sites([3], np.array([[1.0, 1.0]]), senders, received, W)
    # 0 coincides with the receiver, 7 with 5; 8 and 9 lie outside W: projected
    np.testing.assert_array_equal(agents, [3, 5, 8, 9])
    np.testing.assert_array_equal(sites, [[1, 1], [2, 2], [10, 0], [10, 10]])
    assert index == 0 and not coincident(sites, W) and coincident(received[0], W)
    [cells] = tessellate_views([sites], W, load_library())
    assert cells.nfaces.min() >= 3


def test_tessellate_views_matches_tessellate() -> None:
    W, lib = Workspace.square(20.0), load_library()
    rng = np.random.default_rng(4)
    views = [rng.uniform(-9, 9, (k, 2)) for k in (1, 2, 6, 10)]
    for sites, got in zip(views, tessellate_views(views, W, lib), strict=True):
        ref = tessellate(sites, W, lib)
        for i in range(len(sites)):
            a, b = got.cell(i), ref.cell(i)
            key = [
                sorted(map(tuple, np.round(np.column_stack([c.H, c.theta, c.face_owner]), 9)))
                for c in (a, b)
            ]
            assert key[0] == key[1]


# --- wind -----------------------------------------------------------------------------------
def test_constant_wind_drifts_a_hovering_agent_with_the_analytic_acceleration() -> None:
    """Controller off, hover inputs, a constant wind a: x(t) = x0 + a t^2 / 2 (RK4 is exact on
    it), the attitude untouched."""
    plant, a, t, n = Plant(), np.array([0.7, -0.4]), 3.0, 150
    x = hover_state(np.array([1.0, 2.0]), P)[None].copy()
    peak, closest = np.full((1, 12), np.nan), np.array([np.inf, 0, -1, -1])
    plant.advance(x, P.hover_input()[None], np.ones((1, 4)), t / n, n, peak, closest, accel=a[None])
    np.testing.assert_allclose(x[0, :2], [1.0, 2.0] + a * t * t / 2, rtol=1e-12)
    np.testing.assert_allclose(x[0, 6:8], a * t, rtol=1e-12)
    np.testing.assert_allclose(x[0, [2, 8]], [P.z_bar, 0.0], atol=1e-12)
    np.testing.assert_array_equal(x[0, 3:6], 0.0)


def test_wind_gusts_are_a_stationary_ornstein_uhlenbeck_process() -> None:
    r = Realism(wind_mean=(0.3, -0.1), wind_gust=0.5, wind_tau=2.0)
    wind = Wind(r, 50, P.Ts, seed=1)
    a = np.array([wind.sample() for _ in range(2000)])  # (T, 50, 2)
    g = a - np.array(r.wind_mean)
    n = g.size
    assert abs(g.mean()) < 4 * 0.5 / np.sqrt(n / 20)  # ~20 samples per correlation time
    assert abs(g.std() / 0.5 - 1) < 0.05
    rho = np.mean(g[1:] * g[:-1]) / g.var()
    assert rho == pytest.approx(np.exp(-P.Ts / 2.0), abs=0.01)


def test_the_controller_does_not_know_the_wind() -> None:
    """A mean wind leaves a steady offset from the center (no integral action), which the
    success criteria count; the wind record is the mean plus the seeded gusts."""
    sc = _with("deploy", 40.0, wind_mean=(0.3, 0.0))
    traj = simulate(sc)
    np.testing.assert_array_equal(traj.realism.wind[:-1], np.broadcast_to([0.3, 0.0], (200, 7, 2)))
    offset = traj.x[-1, :, 0] - traj.cell_center[-1, :, 0]
    assert np.all((offset > 0.05) & (offset < 0.3))  # pushed along +x, stays pushed
    assert any("from its Chebyshev center" in f for f in check_success(traj))


# --- the noisy built-in ---------------------------------------------------------------------
def test_noisy_builtin_meets_its_success_criteria(noisy) -> None:
    assert noisy.scenario.realism == NOISY and NOISY.rotor_lag and NOISY.sensor_noise
    assert NOISY.network and NOISY.wind
    assert check_success(noisy) == []
    assert np.isfinite(convergence_time(noisy))
    assert noisy.closest[0] > noisy.scenario.safety_distance
    rec = noisy.realism
    assert abs(rec.loss_rate - NOISY.packet_loss) < 0.02
    assert np.nanstd(rec.measured[..., 0] - noisy.x[..., 0]) == pytest.approx(0.01, rel=0.1)
    assert np.nanmean(rec.wind[..., 0]) == pytest.approx(0.05, abs=0.01)


def test_the_criteria_see_the_noise_only_through_documented_adaptations(noisy) -> None:
    """Without the rest window the noisy run fails "at rest" at the last sample; the safety
    distance still counts in full."""
    from uavmpc.sim import metrics

    assert metrics.rest_window(noisy) == metrics.REST_WINDOW
    assert metrics.rest_window(simulate(_with("deploy", 2.0, delay=0.2))) == 0.0
    last = metrics.final_speed(noisy)
    assert last.max() > 0.5 * metrics.FIXED_POINT_SPEED  # it jitters
    strict = dataclasses.replace(noisy.scenario, safety_distance=noisy.closest[0] + 0.01)
    assert any("came" in f for f in check_success(dataclasses.replace(noisy, scenario=strict)))


# --- the schema -----------------------------------------------------------------------------
def test_realism_table_round_trips() -> None:
    sc = builtin("noisy")
    data = sc.to_dict()
    assert data["realism"]["rotor_tau"] == NOISY.rotor_tau
    again = Scenario.from_dict(data)
    assert again.realism == sc.realism and again.to_dict() == data


def test_rotor_tau_true_is_the_qball_x4_time_constant(tmp_path) -> None:
    path = tmp_path / "lag.toml"
    path.write_text(
        "duration = 5.0\n[workspace]\nvertices = [[-10, -10], [10, -10], [10, 10], [-10, 10]]\n"
        "[[agents]]\nposition = [1.0, 2.0]\n[realism]\nrotor_tau = true\nwind_mean = [1, 0]\n"
    )
    sc = Scenario.from_toml(path)
    assert sc.realism.rotor_tau == ROTOR_TAU == P.tau_m == 1 / 15
    assert sc.realism.wind_mean == (1.0, 0.0)


@pytest.mark.parametrize(
    ("key", "value", "allowed"),
    [
        ("rotor_tau", "-0.1", "0 \\(no rotor lag\\) or a number in"),
        ("rotor_tau", "0.0001", "0 \\(no rotor lag\\) or a number in"),
        ("position_noise", "-1", "a number >= 0"),
        ("velocity_noise", '"big"', "a number >= 0"),
        ("delay", "-0.2", "a number >= 0"),
        ("packet_loss", "1.0", "a probability in \\[0, 1\\)"),
        ("wind_mean", "1.0", "\\[ax, ay\\], two numbers"),
        ("wind_mean", "[1, 2, 3]", "\\[ax, ay\\], two numbers"),
        ("wind_gust", "false", "a number >= 0"),
        ("wind_tau", "0", "a number > 0"),
        ("gusts", "1", "unknown key; allowed: rotor_tau, position_noise"),
    ],
)
def test_realism_errors_name_the_file_and_the_key(tmp_path, key, value, allowed) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(
        "duration = 5.0\n[workspace]\nvertices = [[-10, -10], [10, -10], [10, 10], [-10, 10]]\n"
        f"[[agents]]\nposition = [1.0, 2.0]\n[realism]\n{key} = {value}\n"
    )
    with pytest.raises(ScenarioError, match=rf"bad.toml: realism.{key}: .*{allowed}") as err:
        Scenario.from_toml(path)
    assert err.value.key == f"realism.{key}"


def test_realism_must_be_a_realism() -> None:
    W = Workspace.square(20.0)
    with pytest.raises(ScenarioError, match="realism: got dict; allowed: a Realism"):
        Scenario("x", W, (AgentSpec((0.0, 0.0)),), 5.0, realism={"delay": 0.2})
    with pytest.raises(ValueError, match="packet_loss must be a probability"):
        Realism(packet_loss=1.5)


def test_realism_figure_draws_every_option(tmp_path) -> None:
    from uavmpc.plots import realism_figure

    rows = [
        {
            "option": o,
            "level": lv,
            "seed": s,
            "convergence_time": t,
            "min_separation": 2.0 - lv,
            "success": bool(np.isfinite(t)),
        }
        for o in ("delay", "wind_gust")
        for lv, t in ((0.0, 20.0), (0.2, 25.0), (0.5, float("nan")))
        for s in (0, 1)
    ]
    out = realism_figure(rows, tmp_path / "r.png", 60.0, 1.0)
    assert out.stat().st_size > 10_000


def test_shared_tessellation_survives_two_agents_beyond_one_corner() -> None:
    """Two formation agents pushed out beyond the same corner of W project onto it: each
    then gets its cell without the other instead of the run stopping."""
    from uavmpc.sim.simulator import _Run

    W = Workspace.square(20.0)
    sc = Scenario(
        "corner", W, tuple(AgentSpec(p) for p in ((0.0, 0.0), (5.0, 5.0), (-5.0, 3.0))), 5.0
    )
    run = _Run(sc, load_library(), False, onboard=False)
    run.apply_events(0)
    run.x[0, :2], run.x[1, :2] = (11.0, 10.5), (10.5, 11.0)  # both beyond the corner (10, 10)
    run.sense(0)
    agents = run.swarm
    agents.switch_modes()
    for i in run.present:
        run.controllers[i].measure(0.0, run.xm[i])
    with pytest.raises(ValueError, match="coincide"):
        tessellate(W.closest_point(run.x[:, :2]), W)
    views = agents.neighbourhoods(0.0, run.x)
    assert sorted(views) == [0, 1, 2]
    for i in (0, 1):
        np.testing.assert_array_equal(views[i].positions[views[i].index], [10.0, 10.0])
        assert len(views[i].positions) == 2  # the other one dropped
    assert len(views[2].positions) == 2  # the two at the corner are one bisector for it
    assert views[2].cell.neighbours.tolist() == [1 - views[2].index]
