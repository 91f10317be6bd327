"""RotorPy as the second plant engine (``uavmpc.sim.rotorpy_plant``, ``uavmpc.sim.dryden``)
against independent references: RotorPy's own ``Multirotor.step`` under a tight integrator,
the builtin plant (the generated C), RotorPy's ``DrydenGust``, and closed forms."""

from __future__ import annotations

import copy
import subprocess
import sys
import types
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("rotorpy", reason="the RotorPy plant engine: pip install 'uavmpc[rotorpy]'")

from rotorpy.vehicles.hummingbird_params import quad_params as HUMMINGBIRD  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from uavmpc.airframe import builtin_airframe  # noqa: E402
from uavmpc.model import QuadrotorParams, dynamics, hover_state  # noqa: E402
from uavmpc.sim import rotorpy_plant as rp  # noqa: E402
from uavmpc.sim.dryden import DrydenGusts  # noqa: E402
from uavmpc.sim.plant import Plant, PlantStep  # noqa: E402

QBALL = builtin_airframe("qball-x4")

TS = 0.2
WIND = {"wind_mean": (2.0, 0.0, 0.0), "wind_sigma": (0.5, 0.5, 0.2)}
TIGHT = {"method": "DOP853", "rtol": 1e-11, "atol": 1e-11}


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant()


def steps(t: float) -> np.ndarray:
    """Hover, then input steps (per rotor, in units of the amplitude) at sample instants:
    the roll pair, the pitch pair, yaw, a collective climb."""
    d = np.zeros(4)
    for t0, t1, s in ((0.4, 0.8, [1, -1, 0, 0]), (0.8, 1.2, [-1, 1, 0, 0]),
                      (1.6, 2.0, [0, 0, 1, -1]), (2.0, 2.4, [0, 0, -1, 1]),
                      (2.4, 3.0, [1, 1, -1, -1]), (3.0, np.inf, [2, 2, 2, 2])):  # fmt: skip
        if t0 <= t < t1:
            d += s
    return d


def engine(qp, K, x, h=0.02, eta=None, rows=None, substeps=None, **kw) -> rp.RotorPyStep:
    """The engine on the agents ``x`` (all rows by default), ``TS / h`` sub-steps."""
    n = len(x)
    eta = np.ones((n, 4)) if eta is None else eta
    rows = slice(0, n) if rows is None else rows
    substeps = int(round(TS / h)) if substeps is None else substeps
    return rp.RotorPyStep(qp, K, rows, x, np.full((n, 12), np.nan), eta, h, substeps, **kw)


def with_tau(qp: dict, tau: float) -> dict:
    return {**qp, "tau_m": tau}


# --- 1. against RotorPy's own step -----------------------------------------------------------
CASES = {  # quad_params, K, aero, wind, the largest position [m] and attitude [rad] errors
    "qball": (rp.quad_params(QBALL), 120.0, False, {}, 1e-6, 1.5e-7),
    "qball-aero-wind": (rp.quad_params(QBALL, aero=True), 120.0, True, WIND, 5e-7, 1.5e-7),
    "qball-tau-0.1": (with_tau(rp.quad_params(QBALL), 0.1), 120.0, False, {}, 5e-7, 1e-7),
    "qball-tau-2ms": (with_tau(rp.quad_params(QBALL), 0.002), 120.0, False, {}, 5e-7, 1e-7),
    "hummingbird": (HUMMINGBIRD, 1.0, False, {}, 5e-6, 1e-6),
    "hummingbird-aero-wind": (HUMMINGBIRD, 1.0, True, WIND, 3e-6, 6e-7),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_engine_follows_rotorpys_own_step_under_a_tight_integrator(case: str) -> None:
    """4 s (2 s for the 2 ms motors) of hover and 1 % input steps at h = 0.02: the engine
    and ``Multirotor.step`` (DOP853, rtol = atol = 1e-11) stepped at h with the same
    commands and the same gusts (aero: wind 2 m/s + Dryden), compared at every sample.
    The Hummingbird's 5 ms and the 2 ms motors are where plain RK4 diverges (h / tau_m >
    2.8); excursions reach 0.5-4 m and 0.1-1.2 rad; the tolerances are 2-5 times the
    errors measured (1e-7 to 2e-6 m)."""
    qp, K, aero, wind, tol_x, tol_q = CASES[case]
    h, T = 0.02, (2.0 if "2ms" in case else 4.0)
    x = hover_state(np.zeros(2), QuadrotorParams())[None].copy()
    step = engine(qp, K, x, h, aero=aero, seed=5, **wind)
    gusts = copy.deepcopy(step.wind)
    ref = Multirotor(rp._checked_params(qp), None, "cmd_motor_thrusts", aero=aero,
                     integrator_kwargs=TIGHT)  # fmt: skip
    s = rp.rotorpy_state(x[0], step.hover_speeds)
    state = {k: v.copy() for k, v in Multirotor._unpack_state(s).items()}
    u_hover, err_x, err_q, reach = qp["mass"] * 9.81 / 4 / K, 0.0, 0.0, 0.0
    for k in range(int(round(T / TS))):
        u = u_hover * (1 + 0.01 * steps(k * TS))
        assert step.advance(u[None], np.inf) == -1
        for _ in range(step.substeps):
            if gusts is not None:
                state["wind"] = gusts.sample()[0]
            state = ref.step(state, {"cmd_motor_thrusts": K * u}, h)
        err_x = max(err_x, np.abs(state["x"] - x[0, :3]).max())
        R = Rotation.from_euler("ZYX", x[0, 5:2:-1]).inv() * Rotation.from_quat(state["q"])
        err_q, reach = max(err_q, R.magnitude()), max(reach, np.abs(x[0, :3] - [0, 0, 1]).max())
    assert reach > 0.3  # it went somewhere
    assert err_x < tol_x and err_q < tol_q, (err_x, err_q)
    np.testing.assert_allclose(step.rotor_speeds[0], state["rotor_speeds"], rtol=1e-9)


# --- 2. against the builtin plant ------------------------------------------------------------
def test_rotorpys_derivative_with_the_models_params_is_the_model(plant: Plant) -> None:
    """``quad_params``: RotorPy's derivative at rotor speeds ``sqrt(eta K u /
    k_eta)`` is ``uavmpc.model.dynamics`` (aero off) at random states, inputs, faults."""
    p, rng = plant.params, np.random.default_rng(4)
    veh = Multirotor(rp._checked_params(rp.quad_params(QBALL)), None, aero=False)
    for _ in range(50):
        x = np.r_[rng.normal(size=3), rng.uniform(-0.5, 0.5, 2), rng.uniform(-3, 3),
                  rng.normal(size=3), rng.normal(size=3)]  # fmt: skip
        u, eta = p.hover_input() * rng.uniform(0.5, 1.5, 4), rng.uniform(0.3, 1.0, 4)
        w = np.sqrt(eta * p.K * u / veh.k_eta)
        got = veh._s_dot_fn(0.0, rp.rotorpy_state(x, w), w)
        want = dynamics(x, u, p, eta)
        np.testing.assert_allclose(got[0:3], want[0:3], rtol=0, atol=1e-14)
        np.testing.assert_allclose(got[3:6], want[6:9], rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[10:13], want[9:12], rtol=0, atol=1e-11)
        eps = 1e-6  # q' against the Euler rates, through the conversion
        fd = rp.euler_to_quat(x[3:6] + eps * want[3:6]) - rp.euler_to_quat(x[3:6] - eps * want[3:6])
        np.testing.assert_allclose(got[6:10], fd / (2 * eps), rtol=0, atol=1e-8)


def builtin_and_engine(plant: Plant, amp: float, tau_builtin: float, tau: float):
    """4 s of input steps of ``amp`` for two agents (one with a rotor at 0.6), h = 0.02:
    the largest differences in position and Euler angles between the builtin plant (rotor
    lag ``tau_builtin`` on the thrust, 0: none) and the engine (``tau`` on the speed), and
    the largest excursion."""
    p = plant.params
    x = np.array([hover_state(np.zeros(2), p), hover_state(np.array([3.0, 1.0]), p)])
    x[1, 5] = 0.4
    x0, eta = x.copy(), np.ones((2, 4))
    eta[1, 1] = 0.6
    xe, peak = x.copy(), np.full((2, 12), np.nan)
    builtin = PlantStep(plant, slice(0, 2), x, peak, eta, 0.02, 10, tau_builtin > 0, tau_builtin)
    builtin.rotor[:] = p.hover_input(eta)
    eng = engine(with_tau(rp.quad_params(QBALL), tau), p.K, xe, eta=eta)
    dx = da = reach = 0.0
    for k in range(20):
        u = p.hover_input(eta) * (1 + amp * steps(k * TS))
        assert builtin.advance(u, np.inf) == -1 and eng.advance(u, np.inf) == -1
        dx = max(dx, np.abs(x[:, :3] - xe[:, :3]).max())
        da = max(da, np.abs(x[:, 3:6] - xe[:, 3:6]).max())
        reach = max(reach, np.abs(x[:, :3] - x0[:, :3]).max())
    return dx, da, reach


def test_engine_equals_the_builtin_plant_without_rotor_lag(plant: Plant) -> None:
    """Builtin without lag, the engine with 1 ns motors, 5 % input steps, a rotor at 0.6
    and a yawed agent: the same flight, 3e-8 m and 1.3e-9 rad apart over 4 s of up to 19 m
    excursions (both RK4 at h = 0.02, on Euler angles and on quaternions)."""
    dx, da, reach = builtin_and_engine(plant, 0.05, 0.0, 1e-9)
    assert reach > 10.0 and dx < 1e-7 and da < 1e-8, (reach, dx, da)


def test_engine_equals_the_builtin_plant_with_its_rotor_lag_near_hover(plant: Plant) -> None:
    """Both with the Qball-X4's 1/15 s lag: the builtin's lags the thrust, RotorPy's the
    rotor speed (thrust ~ w^2). Their thrusts after a step of relative size d differ by
    ``T d^2 e (1 - e) / 4`` at most (e the decay, ``T d^2 / 16``): second order, so near
    hover (0.1 % steps) the flights agree to 1e-5 m; ten times larger steps, 100 times
    further apart (the known difference, not an integration error)."""
    dx, da, _ = builtin_and_engine(plant, 0.001, 1 / 15, 1 / 15)
    assert dx < 1e-5 and da < 3e-6, (dx, da)
    dx10, _, _ = builtin_and_engine(plant, 0.01, 1 / 15, 1 / 15)
    assert 50 < dx10 / dx < 200


# --- 3. the Dryden gusts -----------------------------------------------------------------------
@pytest.fixture
def rotorpy_dryden(monkeypatch: pytest.MonkeyPatch):
    """RotorPy's ``rotorpy.wind.dryden_winds``, imported under a stub ``torch`` (it imports
    torch at import time and evaluates ``torch.tensor`` in default arguments); the stub
    and the modules imported under it are gone afterwards."""
    try:
        import torch  # noqa: F401
    except ImportError:
        stub = types.ModuleType("torch")
        stub.tensor = lambda *a, **k: None
        monkeypatch.setitem(sys.modules, "torch", stub)
    before = set(sys.modules)
    import rotorpy.wind.dryden_winds as dryden_winds

    yield dryden_winds
    for name in set(sys.modules) - before:
        del sys.modules[name]


@pytest.mark.parametrize("dt", [0.02, 0.2])
def test_dryden_port_equals_rotorpys_drydengust(rotorpy_dryden, dt: float) -> None:
    """RotorPy's meaning of sigma and its draws (a RandomState seeded as its global
    ``np.random``): the port's winds are RotorPy's, for 3 vehicles, at a step that RotorPy
    cuts into 0.05 s filter steps (0.2) and one it does not (0.02)."""
    mean, sigma, n, seed = np.array([2.0, -1.0, 0.3]), np.array([0.5, 0.8, 0.2]), 3, 17
    saved = np.random.get_state()  # noqa: NPY002 (RotorPy draws from the global RNG)
    try:
        np.random.seed(seed)  # noqa: NPY002
        gusts = [rotorpy_dryden.DrydenGust(dt, mean, sigma, altitude=1.0) for _ in range(n)]
        want = np.array([[g.update(0.0, np.zeros(3)) for g in gusts] for _ in range(400)])
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    port = DrydenGusts(n, dt, mean, sigma, altitude=1.0, rng=np.random.RandomState(seed),
                       sigma_is_std=False)  # fmt: skip
    got = np.array([port.sample() for _ in range(400)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.abs(want - mean).max() > 1e-3  # gusts, not just the mean


def test_gusts_standard_deviation_is_sigma() -> None:
    """Ours: sigma is the gusts' standard deviation per axis (500 vehicles x 300 s at
    dt = 0.02, after 100 s from rest; at 1 m the horizontal gusts' time constant 2 L / V is
    16 s, the vertical 2 s); RotorPy's meaning gives sigma sqrt(dt / (3 pi))."""
    sigma, dt, n = np.array([0.5, 0.5, 0.2]), 0.02, 500
    for is_std, scale in ((True, 1.0), (False, np.sqrt(dt / (3 * np.pi)))):
        gusts = DrydenGusts(n, dt, (2.0, 0.0, 0.0), sigma, altitude=1.0, rng=9,
                            sigma_is_std=is_std)  # fmt: skip
        for _ in range(int(100 / dt)):
            gusts.sample()
        m, total, squares = int(300 / dt), np.zeros(3), np.zeros(3)
        for _ in range(m):
            w = gusts.sample()
            total += w.sum(axis=0)
            squares += (w * w).sum(axis=0)
        mean = total / (m * n)
        std = np.sqrt(squares / (m * n) - mean**2)
        np.testing.assert_allclose(std, scale * sigma, rtol=0.03)
        assert (np.abs(mean - [2, 0, 0]) < 0.05 * scale * sigma).all(), mean


def test_wind_is_deterministic_for_a_seed_and_leaves_the_global_rng_alone() -> None:
    qp = {**rp.quad_params(QBALL, aero=True), "motor_noise_std": 2.0}
    saved, runs = np.random.get_state(), []  # noqa: NPY002 (checked untouched)
    for seed in (1, 1, 2):
        x = hover_state(np.zeros(2), QuadrotorParams())[None].copy()
        step = engine(qp, 120.0, x, aero=True, seed=seed, **WIND)
        for _ in range(3):
            step.advance(np.full((1, 4), 1.4 * 9.81 / 480), np.inf)
        runs.append(x.copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.abs(runs[0] - runs[2]).max() > 1e-6
    now = np.random.get_state()  # noqa: NPY002
    assert all(np.array_equal(a, b) for a, b in zip(saved[1:], now[1:], strict=True))


# --- 4. effectiveness ------------------------------------------------------------------------
def test_a_rotor_at_half_effectiveness_gives_half_its_thrust(plant: Plant) -> None:
    """Hover, then rotor 3 at eta = 0.5 (written in place between calls): over 0.02 s
    with instant motors, vz' = (3.5 / 4 - 1) g, and the pitch and yaw rates grow by
    l T / 2 / Iy and c T / 2 / Iz (T = K u the hover thrust: the yaw moment scales too);
    with the Qball's 1/15 s motors the rotor settles at sqrt(1/2) of the hover speed."""
    p = plant.params
    x, eta = hover_state(np.zeros(2), p)[None].copy(), np.ones((1, 4))
    qp = rp.quad_params(QBALL)
    step = engine(with_tau(qp, 1e-7), p.K, x, h=0.01, eta=eta, substeps=2)  # 0.02 s
    u = p.hover_input()[None]
    assert step.advance(u, np.inf) == -1 and np.abs(x[0, 6:]).max() < 1e-12
    eta[0, 2] = 0.5
    assert step.advance(u, np.inf) == -1
    t, T = 0.02, p.K * u[0, 2]
    arm = abs(p.rotor_positions[2][0]) if hasattr(p, "rotor_positions") else p.l
    assert x[0, 8] / t == pytest.approx(-p.g / 8, rel=1e-4)
    assert x[0, 10] / t == pytest.approx(arm * T / 2 / p.Iy, rel=1e-4)
    assert x[0, 11] / t == pytest.approx(p.c * T / 2 / p.Iz, rel=1e-4)
    x2 = hover_state(np.zeros(2), p)[None].copy()
    eta2 = np.array([[1.0, 1.0, 0.5, 1.0]])
    slow = engine(qp, p.K, x2, eta=eta2)
    for _ in range(10):  # 30 time constants
        slow.advance(u, np.inf)
    w = slow.rotor_speeds[0]
    np.testing.assert_allclose(w / slow.hover_speeds, [1, 1, np.sqrt(0.5), 1], rtol=1e-12)


# --- 5. PlantStep's contract -----------------------------------------------------------------
@pytest.mark.parametrize("rows", [slice(0, 4), np.array([1, 3, 4, 6])])
def test_peak_closest_and_divergence_as_plantstep(plant: Plant, rows) -> None:
    """The engine (1 ns motors) and PlantStep on the same agents: two pass each other
    mid-sample; the same closest approach (distance, sub-step, rows), peaks and states, call
    after call; then a NaN input: the same diverged row, the rows before it moved one
    sub-step, it and those after not. Rows outside ``rows`` are never touched."""
    p, N = plant.params, 8
    x = np.array([hover_state(np.array([3.0 * i, 0.5 * i]), p) for i in range(N)])
    idx = np.arange(N)[rows]
    x[idx[0], :2], x[idx[1], :2], x[idx[0], 6:8], x[idx[1], 6:8] = (
        [0, 0],
        [0.8, 0.3],
        [4, 0],
        [-4, 0],
    )
    x[idx[2], 5], x[idx[2], 11] = 3.0, 1.5  # psi goes through pi, unwrapped
    xe, eta = x.copy(), np.ones((N, 4))
    eta[idx[3], 0] = 0.7
    pb, pe = np.full((N, 12), np.nan), np.full((N, 12), np.nan)
    builtin = PlantStep(plant, rows, x, pb, eta, 0.02, 10)
    eng = rp.RotorPyStep(with_tau(rp.quad_params(QBALL), 1e-9), p.K, rows, xe, pe, eta,
                         0.02, 10)  # fmt: skip
    others = np.setdiff1d(np.arange(N), idx)
    untouched = xe[others].copy()
    best = np.inf
    for k in range(3):
        u = p.hover_input(eta[idx]) * (1 + 0.02 * steps(0.4 + 0.4 * k))
        assert builtin.advance(u, best) == -1 and eng.advance(u, best) == -1
        np.testing.assert_allclose(xe, x, rtol=0, atol=1e-8)
        np.testing.assert_allclose(pe, pb, rtol=0, atol=1e-8)
        assert eng.closest[0] == pytest.approx(builtin.closest[0], abs=1e-8)
        np.testing.assert_array_equal(eng.closest[1:], builtin.closest[1:])
        best = min(best, builtin.closest[0])
    assert builtin.closest[2] == -1 and 0.0 < best < 0.31  # the pass was in the first call
    assert xe[idx[2], 5] > np.pi
    u[2] = np.nan
    before, peak_before = xe.copy(), pe.copy()
    assert builtin.advance(u, best) == 2 and eng.advance(u, best) == 2
    np.testing.assert_allclose(xe, x, rtol=0, atol=1e-8)
    np.testing.assert_allclose(pe, pb, rtol=0, atol=1e-8)
    assert (xe[idx[:2]] != before[idx[:2]]).any()
    np.testing.assert_array_equal(xe[idx[2:]], before[idx[2:]])
    np.testing.assert_array_equal(pe[idx[2:]], peak_before[idx[2:]])
    np.testing.assert_array_equal(xe[others], untouched)


def test_rotor_speeds_persist_across_rows_and_a_row_joins_at_hover() -> None:
    qp, p = rp.quad_params(QBALL), QuadrotorParams()
    x = np.array([hover_state(np.array([2.0 * i, 0.0]), p) for i in range(3)])
    step = engine(qp, p.K, x, rows=np.array([0]))
    step.advance(p.hover_input()[None] * 1.1, np.inf)
    w0 = step.rotor_speeds[0].copy()
    assert (w0 > step.hover_speeds).all() and np.isnan(step.rotor_speeds[1:]).all()
    step.set_rows(np.array([0, 2]))
    step.advance(np.tile(p.hover_input(), (2, 1)), np.inf)
    assert (step.rotor_speeds[0] < w0).all() and np.isnan(step.rotor_speeds[1]).all()
    np.testing.assert_allclose(step.rotor_speeds[2], step.hover_speeds, rtol=1e-14)
    step.hover(np.array([0]))
    np.testing.assert_array_equal(step.rotor_speeds[0], step.hover_speeds)


def test_euler_quaternion_conversions() -> None:
    rng = np.random.default_rng(2)
    e = np.c_[rng.uniform(-3, 3, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(-3, 3, 200)]
    q = rp.euler_to_quat(e)
    c, s = np.cos(e), np.sin(e)
    one, zero = np.ones(200), np.zeros(200)
    Rx = np.array([[one, zero, zero], [zero, c[:, 0], -s[:, 0]], [zero, s[:, 0], c[:, 0]]])
    Ry = np.array([[c[:, 1], zero, s[:, 1]], [zero, one, zero], [-s[:, 1], zero, c[:, 1]]])
    Rz = np.array([[c[:, 2], -s[:, 2], zero], [s[:, 2], c[:, 2], zero], [zero, zero, one]])
    R = np.einsum("ijn,jkn,kln->nil", Rz, Ry, Rx)  # Rz(psi) Ry(theta) Rx(phi)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), R, atol=1e-14)
    np.testing.assert_allclose(rp.quat_to_euler(q), e, atol=1e-12)
    shifted = e + [2 * np.pi, 0, -4 * np.pi]
    np.testing.assert_allclose(rp.quat_to_euler(q, near=shifted + 0.1), shifted, atol=1e-12)
    assert np.isnan(rp.quat_to_euler(np.array([[np.nan, 0, 0, 1.0], [0, 0, 0, 0.0]]))).all()
    s = rp.rotorpy_state(np.arange(12.0) / 10, np.full(4, 700.0), (1, 2, 3))
    np.testing.assert_allclose(rp.x12_state(s), np.arange(12.0) / 10, atol=1e-15)
    assert s[13:16].tolist() == [1, 2, 3] and s[16:].tolist() == [700.0] * 4


# --- 6. bad input --------------------------------------------------------------------------------
def good() -> dict:
    return {"quad_params": rp.quad_params(QBALL), "K": 120.0, "rows": slice(0, 2),
            "x": np.zeros((2, 12)), "peak": np.zeros((2, 12)), "effectiveness": np.ones((2, 4)),
            "h": 0.02, "substeps": 10}  # fmt: skip


@pytest.mark.parametrize(
    "change, match",
    [
        ({"quad_params": [1, 2]}, "quad_params must be a dict"),
        ({"quad_params": {"mass": 1.0}}, "quad_params lacks Ixx"),
        ({"quad_params": {**rp.quad_params(QBALL), "num_rotors": 6}}, "num_rotors must be 4"),
        ({"quad_params": {**rp.quad_params(QBALL), "tau_m": 0.0}}, "tau_m must be a finite"),
        (
            {"quad_params": {**rp.quad_params(QBALL), "rotor_directions": [1, 2, 1, 1]}},
            "rotor_directions must be 4 of",
        ),  # fmt: skip
        ({"K": -1.0}, "K must be a finite number > 0"),
        ({"h": np.nan}, "h must be a finite number > 0"),
        ({"substeps": 0}, "substeps must be an integer >= 1"),
        ({"substeps": 2.5}, "substeps must be an integer >= 1"),
        ({"x": np.zeros((2, 11))}, r"x must be a C-contiguous float array of shape \(N, 12\)"),
        ({"x": np.zeros((12, 2)).T}, "x must be a C-contiguous"),
        ({"peak": np.zeros((3, 12))}, "peak must be"),
        ({"effectiveness": np.ones((2, 3))}, r"effectiveness must be .* \(N, 4\)"),
        ({"rows": np.array([0, 0])}, r"rows must be distinct rows in \[0, 2\)"),
        ({"rows": np.array([0, 2])}, r"rows must be distinct rows in \[0, 2\)"),
        ({"rows": [0.5]}, "rows must be a slice or a 1-D int array"),
        ({"aero": 1}, "aero must be True or False"),
        ({"wind_sigma": (0.5, -0.1, 0)}, "sigma must be 3 finite numbers >= 0"),
        ({"wind_mean": (1, 2)}, r"mean must be 3 numbers"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"wind_altitude": 0.0}, "altitude must be a finite number > 0"),
    ],
)
def test_bad_input_is_refused_with_what_is_allowed(change: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        rp.RotorPyStep(**{**good(), **change})


def test_bad_inputs_of_the_calls_and_the_helpers() -> None:
    step = rp.RotorPyStep(**good())
    with pytest.raises(ValueError, match=r"u must be \(2, 4\)"):
        step.advance(np.zeros((3, 4)), np.inf)
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        DrydenGusts(0, 0.02)
    with pytest.raises(ValueError, match="rng must be a seed"):
        DrydenGusts(1, 0.02, rng=np.random)
    with pytest.raises(ValueError, match="rotor_speed_max: got 0; allowed: a number > 0"):
        rp.quad_params(QBALL.with_changes({"rotor_speed_max": 0}))


def test_without_rotorpy_the_package_imports_and_the_engine_says_how_to_install(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "rotorpy.vehicles.multirotor", None)
    with pytest.raises(ImportError, match=r"pip install 'uavmpc\[rotorpy\]'") as err:
        rp.RotorPyStep(**good())
    assert isinstance(err.value, rp.RotorPyUnavailable)
    code = (
        "import sys; sys.modules['rotorpy'] = None\n"
        "import uavmpc, uavmpc.sim.simulator, uavmpc.sim.rotorpy_plant, uavmpc.sim.dryden\n"
        "try:\n"
        "    uavmpc.sim.rotorpy_plant.multirotor_class()\n"
        "except ImportError as e:\n"
        "    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "pip install 'uavmpc[rotorpy]'" in out.stdout


# --- 7. in the simulator ---------------------------------------------------------------------
def test_the_simulator_flies_a_scenario_on_rotorpy_as_on_the_builtin_plant() -> None:
    """``[plant] engine = "rotorpy"`` (aero off, no wind): the flight design's deploy ends
    where it ends on the builtin plant with the same 1/15 s motors, within 2 cm (RotorPy's
    rotors lag in speed, the builtin's in thrust: a second-order difference), both meeting
    every criterion; the engine keeps its rotor speeds across the run."""
    from uavmpc.realism import ROTOR_TAU, Realism
    from uavmpc.scenarios import PlantSpec, builtin
    from uavmpc.sim.metrics import check_success
    from uavmpc.sim.simulator import simulate

    base = builtin("deploy").with_overrides(design="flight", duration=30.0)
    builtin_run = simulate(replace(base, realism=Realism(rotor_tau=ROTOR_TAU)))
    rotorpy_run = simulate(base.with_overrides(plant=PlantSpec(engine="rotorpy")))
    assert check_success(builtin_run) == [] and check_success(rotorpy_run) == []
    np.testing.assert_allclose(rotorpy_run.x[-1, :, :3], builtin_run.x[-1, :, :3], atol=0.02)
    assert 0 < np.abs(rotorpy_run.x[-1] - builtin_run.x[-1]).max()  # not the same plant


def test_the_plants_own_substeps_fly_within_a_micrometre_of_finer_ones() -> None:
    """``[plant] substeps = 4`` (h = 0.05 s, examples/rotorpy-qball.toml's): RotorPy solves
    its rotor lag exactly, so the rigid body alone sets the step, and 10 s of the flight
    design's deploy end within 1e-5 m of 20 sub-steps (h = 0.01 s; measured 1.2e-6 m over
    30 s). The table reads and writes it, and refuses a non-integer."""
    from uavmpc.scenarios import PlantSpec, Scenario, ScenarioError, builtin
    from uavmpc.sim.simulator import simulate

    base = builtin("deploy").with_overrides(design="flight", duration=10.0)
    runs = {
        n: simulate(base.with_overrides(plant=PlantSpec(engine="rotorpy", substeps=n)))
        for n in (4, 20)
    }
    assert runs[4].scenario.plant_substeps == 4 and base.plant_substeps == 10
    np.testing.assert_allclose(runs[4].x[..., :3], runs[20].x[..., :3], rtol=0, atol=1e-5)
    data = runs[4].scenario.to_dict()
    assert data["plant"]["substeps"] == 4
    assert Scenario.from_dict(data).plant == runs[4].scenario.plant
    with pytest.raises(ScenarioError, match=r"plant.substeps: got 0.5; allowed: an integer >= 1"):
        Scenario.from_dict({**data, "plant": {"engine": "rotorpy", "substeps": 0.5}})
