"""Airframes as data (``uavmpc.airframe``): the built-ins and their sources, eq. (13) for any
layout against torques derived here from the rotors' positions, the paper exactly
reproduced by the default, the flight design's rule per airframe (``uavmpc.tuning``), the
errors of a bad airframe, and a tree generated on demand for another airframe."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import warnings

import numpy as np
import pytest

from uavmpc.airframe import (
    AERO_KEYS,
    BUILTIN_AIRFRAMES,
    AirframeError,
    airframe_from_dict,
    builtin_airframe,
    load_airframe,
)
from uavmpc.design import MpcDesign
from uavmpc.model import mixer
from uavmpc.realism import Realism
from uavmpc.scenarios import Scenario, ScenarioError, builtin, design_for
from uavmpc.sim.metrics import check_success
from uavmpc.sim.simulator import simulate
from uavmpc.trees import cache_tree, library_for
from uavmpc.tuning import (
    LAG_RANGE,
    MARGIN_CAPS,
    MAX_RADIUS,
    LinearLoop,
    stability_margins,
    tuned,
    tuning_report,
)

QBALL = builtin_airframe("qball-x4")


def test_the_default_airframe_is_the_papers_qball_x4_exactly() -> None:
    """Table I (reconstructed), the plus layout's B1 of eq. (13), the input bound of V-A
    and the bounds of (16)-(17): both designs of the default airframe are the packaged ones
    to the last bit."""
    assert MpcDesign.for_airframe(QBALL) == MpcDesign()
    assert MpcDesign.for_airframe(QBALL, "flight") == MpcDesign.flight()
    p = QBALL.params()
    B1 = np.array(
        [
            [1, 1, 1, 1],
            [0.2, -0.2, 0, 0],
            [0, 0, -0.2, 0.2],
            [1, 1, -1, -1] * np.r_[1, 1, 1, 1] / 30,
        ]
    )
    np.testing.assert_array_equal(mixer(p), p.K * B1)
    assert QBALL.qp_input_bound == 0.015 and QBALL.state_bounds(0.01) == MpcDesign().state_bounds


def test_mixer_of_any_layout_is_the_torque_of_its_rotors() -> None:
    """Eq. (13) for the x layout and a skewed one against r_i x (0, 0, T_i) and the yaw
    reactions d_i K_psi u_i, computed here in 3-D."""
    rng = np.random.default_rng(3)
    for name in ("hummingbird", "crazyflie"):
        af = builtin_airframe(name)
        p = af.params()
        for _ in range(5):
            u = rng.uniform(0, 1, 4)
            T = p.K * u
            r = np.column_stack([np.asarray(p.rotor_positions), np.zeros(4)])
            torque = np.cross(r, np.column_stack([np.zeros((4, 2)), T])).sum(axis=0)
            torque[2] += p.K_psi * np.dot(p.rotor_directions, u)
            np.testing.assert_allclose(mixer(p) @ u, np.r_[T.sum(), torque], rtol=1e-12)


def test_builtins_are_rotorpys_published_values() -> None:
    """hummingbird and crazyflie: RotorPy 3.0.0's ``quad_params`` (rotorpy/vehicles),
    through ``u = (w / w_max)^2``: K = k_eta w_max^2, K_psi = k_m w_max^2."""
    pytest.importorskip("rotorpy", reason="RotorPy: pip install 'uavmpc[rotorpy]'")
    from rotorpy.vehicles import crazyflie_params, hummingbird_params

    from uavmpc.sim.rotorpy_plant import quad_params

    for name, module in (("hummingbird", hummingbird_params), ("crazyflie", crazyflie_params)):
        theirs, ours = module.quad_params, quad_params(builtin_airframe(name), aero=True)
        for key in ("mass", "Ixx", "Iyy", "Izz", "k_eta", "k_m", "tau_m", "rotor_speed_max",
                    "rotor_speed_min", *AERO_KEYS):  # fmt: skip
            assert ours[key] == pytest.approx(theirs[key], rel=1e-12, abs=1e-15), (name, key)
        for i in range(4):
            np.testing.assert_allclose(
                ours["rotor_pos"][f"r{i + 1}"], theirs["rotor_pos"][f"r{i + 1}"]
            )
        np.testing.assert_array_equal(ours["rotor_directions"], theirs["rotor_directions"])
    assert importlib.metadata.version("rotorpy") == "3.0.0"


@pytest.mark.parametrize(
    ("change", "key", "message"),
    [
        ({"mass": 0}, "mass", "got 0; allowed: a number > 0"),
        ({"inertia": [1, 2]}, "inertia", "allowed: 3 numbers"),
        ({"rotor_directions": [1, 1, 1, 2]}, "rotor_directions", "each 1 or -1"),
        (
            {"rotor_positions": [[0, 0.2], [0, -0.2], [0.2, 0], [0.3, 0]]},
            "rotor_positions",
            "hovering must load the four rotors alike",
        ),
        (
            {"rotor_positions": [[0.2, 0], [-0.2, 0], [0.2, 0], [-0.2, 0]]},
            "rotor_positions",
            "no independent thrust, roll, pitch and yaw",
        ),
        ({"rotor_limits": [0, 0.02]}, "rotor_limits", "the hover input 0.02861 is not within"),
        ({"input_bound": 0.5}, "input_bound", "leaves the rotor limits"),
        ({"tilt_bound": 2.0}, "tilt_bound", "allowed: (0, pi/2) rad"),
        ({"colour": "red"}, "colour", "unknown field; allowed: name, mass"),
        ({"thrust_per_speed2": 1e-6}, "thrust_per_speed2", "either by thrust_coefficient"),
        ({"aero": {"c_Dq": 1.0}}, "aero.c_Dq", "unknown; allowed: c_Dx"),
    ],  # fmt: skip
)
def test_a_bad_airframe_names_the_field_and_what_is_allowed(change, key, message) -> None:
    data = {**QBALL.to_dict(), **change}
    with pytest.raises(AirframeError, match="^my.toml: ") as err:
        airframe_from_dict(data, "my.toml")
    assert err.value.key == key and message in err.value.problem


def test_a_missing_field_is_named_and_files_and_names_load(tmp_path) -> None:
    data = QBALL.to_dict()
    del data["mass"]
    with pytest.raises(AirframeError, match="mass: missing"):
        airframe_from_dict(data)
    path = tmp_path / "quad.toml"
    lines = ['name = "mine"', "mass = 0.9", "inertia = [0.01, 0.01, 0.02]",
             "rotor_positions = [[0.1, 0.1], [0.1, -0.1], [-0.1, -0.1], [-0.1, 0.1]]",
             "rotor_directions = [1, -1, 1, -1]", "thrust_per_speed2 = 4e-6",
             "moment_per_speed2 = 1e-7", "rotor_speed_limits = [100.0, 1600.0]",
             "motor_time_constant = 0.03", "tilt_bound = 0.3",
             "speed_bounds = [3.0, 0.2]"]  # fmt: skip
    path.write_text("\n".join(lines) + "\n")
    mine = load_airframe(path)
    assert mine.thrust_coefficient == pytest.approx(4e-6 * 1600**2)
    assert mine.rotor_limits == pytest.approx(((100 / 1600) ** 2, 1.0))
    assert mine.qp_input_bound == pytest.approx(mine.hover_input - (100 / 1600) ** 2)
    assert {n: load_airframe(n).name for n in BUILTIN_AIRFRAMES} == {
        n: n for n in BUILTIN_AIRFRAMES
    }
    with pytest.raises(AirframeError, match="no such airframe; built-ins: qball-x4"):
        load_airframe("qbal")
    scenario = tmp_path / "s.toml"
    body = 'name = "s"\nduration = 4.0\nairframe = "quad.toml"\n[workspace]\nvertices = '
    body += "[[-10, -10], [10, -10], [10, 10], [-10, 10]]\n[[agents]]\nposition = [1.0, 2.0]\n"
    scenario.write_text(body)
    assert Scenario.from_toml(scenario).airframe == mine
    scenario.write_text(body.replace('"quad.toml"', '"nope.toml"'))
    with pytest.raises(ScenarioError, match=r"airframe \(.*nope.toml\): \(file\): cannot read"):
        Scenario.from_toml(scenario)


def test_the_qball_flight_design_is_the_rules_fixed_point() -> None:
    """``tuning.tuned`` on the Qball-X4's flight design gives it back: its weights (R not
    scaled, no slow-down) and its governor speed, 1.1 m/s (the ramp's tilt 0.119 rad per
    m/s at twice the motor lag, half the pi/12 bound at 1.10 m/s; the faulty agent's the
    whole bound, 2.2 m/s)."""
    d = MpcDesign.flight()
    assert tuned(d) == d and d.objective_speed == 1.1 and d.exit_speed == 2.2
    report = tuning_report(d)
    assert report.slowdowns == 0 and max(report.radius) <= MAX_RADIUS
    assert report.lags == pytest.approx(tuple(f / 15 for f in LAG_RANGE))


@pytest.mark.parametrize("name", ["hummingbird", "crazyflie"])
def test_the_rule_makes_every_airframes_loop_stable_over_its_lag_range(name: str) -> None:
    """The rule's result, checked on the linearised loop independently of it: stable for
    every motor lag from half to twice the airframe's, with a governor whose ramp keeps
    within half the tilt bound."""
    d = design_for("flight", builtin_airframe(name))
    loop = LinearLoop(d)
    tau = d.params.tau_m
    assert all(loop.spectral_radius(f * tau) <= MAX_RADIUS for f in LAG_RANGE)
    assert 0 < d.objective_speed <= d.state_bounds[3]


@pytest.mark.parametrize("design", ["flight", "setpoint"])
@pytest.mark.parametrize("name", ["qball-x4", "hummingbird", "crazyflie"])
def test_the_margins_are_the_edges_of_stability_and_hold_the_swept_mismatches(
    name: str, design: str
) -> None:
    """Each margin (the flight design's: those of its manifest; the setpoint design's: on
    the vehicle's own attitude loop, its PD on the lagging rotors) is where the loop's
    spectral radius crosses 1: within it 1 % is stable and 1 % past it is not (unless the
    search reached its cap). On the Qball-X4 the flight design's cover every level of
    docs/mismatch_sweep.py: twice its motor lag, and thrusts of 1/1.2 to 1.15 times the
    model's (mass +-20 %, K +-15 %)."""
    af = builtin_airframe(name)
    d = design_for(design, af)
    gains = af.attitude_gains if design == "setpoint" else None
    loop, tau = LinearLoop(d, attitude_gains=gains), d.params.tau_m
    margins = stability_margins(loop)
    if design == "flight":
        assert tuning_report(d).margins == margins
    edges = {
        "lag_low": (lambda f: loop.spectral_radius(f * tau), 0.0),
        "lag": (lambda f: loop.spectral_radius(f * tau), MARGIN_CAPS["lag"]),
        "delay": (lambda t: loop.spectral_radius(tau, delay=t), MARGIN_CAPS["delay"]),
        "gain_low": (lambda g: loop.spectral_radius(tau, gain=g), 1 / MARGIN_CAPS["gain"]),
        "gain_high": (lambda g: loop.spectral_radius(tau, gain=g), MARGIN_CAPS["gain"]),
    }
    for key, (radius, cap) in edges.items():
        edge = margins[key]
        inward = 1.01 if key.endswith("_low") else 0.99
        assert radius(edge * inward) < 1.0, key
        if edge != cap:
            assert radius(edge / inward) > 1.0, key
    if design == "setpoint":  # no lag is needed; each airframe takes a heavier plant by 1.2
        assert margins["lag_low"] == 0.0 and margins["gain_low"] < 1 / 1.2
        return
    if name == "qball-x4":
        assert margins["lag"] > 2.0 and margins["gain_low"] < 1 / 1.2 < 1.15 < margins["gain_high"]
    assert (margins["lag_low"] == 0.0) == (name != "crazyflie")  # its loop needs some lag


def test_a_flight_design_on_rotors_it_cannot_fly_is_warned_of_and_flies_its_own() -> None:
    """The Crazyflie's flight design (R 9x the scaled Qball-X4's for its 72 ms motors) is
    unstable on rotors without lag, the builtin plant's default: the run says so, naming
    its margins and the fix. On its own motor lag it meets the deploy criteria; the
    Qball-X4's flight design is stable without lag, and is not warned of."""
    af = builtin_airframe("crazyflie")
    sc = builtin("deploy").with_overrides(design="flight", airframe=af, duration=60.0)
    with pytest.warns(RuntimeWarning, match=r"unstable on this plant's motor lag, 0 s .*from 0.4"):
        simulate(dataclasses.replace(sc, duration=1.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        own = simulate(dataclasses.replace(sc, realism=Realism(rotor_tau=af.motor_time_constant)))
        simulate(builtin("deploy").with_overrides(design="flight", duration=1.0))
    assert check_success(own) == []


def test_a_delayed_input_is_the_same_loop_either_side_of_a_whole_sample() -> None:
    """The latency's two branches (whole samples in the input queue, the rest in the hold)
    meet: a delay of Ts less 1 ns and of Ts give the same loop; no delay gives the loop
    without the queue, whose spectral radius the rule recorded."""
    loop, tau = LinearLoop(MpcDesign.flight()), 1.0 / 15.0
    Ts = loop.design.params.Ts
    assert loop.spectral_radius(tau, delay=Ts - 1e-9) == pytest.approx(
        loop.spectral_radius(tau, delay=Ts), rel=1e-6
    )
    assert loop.spectral_radius(tau, delay=0.0) == tuning_report(MpcDesign.flight()).radius[2]


def test_another_airframe_flies_on_a_tree_generated_on_demand() -> None:
    """The Hummingbird's paper design: generated into the cache on first use (how long that
    takes is measured in ``bench/test_bench_codegen.py``, not here: a loaded machine made a
    10 s bound fail), then the deploy meets its criteria on the builtin plant."""
    af = builtin_airframe("hummingbird")
    design = design_for("paper", af)
    lib = library_for(design)
    assert (cache_tree(design) / "manifest.json").exists()
    assert lib.design == design and lib.design.airframe == "hummingbird"
    traj = simulate(builtin("deploy").with_overrides(airframe=af))
    assert check_success(traj) == []
    assert traj.scenario.to_dict()["airframe"]["name"] == "hummingbird"
    assert Scenario.from_dict(traj.scenario.to_dict()).airframe == af


def test_a_plant_heavier_than_the_model_is_held_at_its_altitude_by_the_flight_design() -> None:
    """[plant] mass 10 % above the generated Qball-X4's. The paper's design, with no integral
    action, settles where the thrust deviation of its input bound's share pays for the
    weight: it sinks on (the vertical loop's steady state needs u_tilde = m g 0.1 / 4K =
    0.0029, which its objective never asks for); the flight design estimates the vertical
    disturbance and holds z_bar within 2 cm."""
    from uavmpc.scenarios import PlantSpec
    from uavmpc.sim.metrics import altitude_error

    heavy = PlantSpec(changes=(("mass", 1.54),))
    for design, worst in (("paper", None), ("flight", 0.02)):
        sc = builtin("deploy").with_overrides(design=design, plant=heavy)
        assert sc.plant_airframe.mass == 1.54 and sc.mpc_design.params.m == 1.4
        traj = simulate(sc)
        off = altitude_error(traj).max()
        if worst is None:
            assert off > 1.0 and any("off the flight altitude" in f for f in check_success(traj))
        else:
            assert off < worst and check_success(traj) == []


def test_a_bad_plant_table_is_named() -> None:
    data = builtin("deploy").to_dict()
    for table, key, message in (
        ({"mass": -1.0}, "plant.mass", "a number > 0"),
        ({"engine": "gazebo"}, "plant.engine", "allowed: builtin, rotorpy"),
        ({"aero": True}, "plant.aero", "RotorPy's only"),
        ({"engine": "rotorpy", "wind_sigma": [0.5, -1.0, 0.0]}, "plant.wind_sigma", ">= 0"),
        ({"colour": 1}, "plant", "colour"),
    ):
        with pytest.raises(ScenarioError, match=message) as err:
            Scenario.from_dict({**data, "plant": table})
        assert err.value.key.startswith(key.split(".")[0]), err.value
    rotorpy = {**data, "plant": {"engine": "rotorpy"}, "realism": {"rotor_tau": True}}
    with pytest.raises(ScenarioError, match="realism.rotor_tau: RotorPy's vehicle has its own"):
        Scenario.from_dict(rotorpy)


def test_changing_a_generated_setting_changes_the_cache_key() -> None:
    """A cache tree is keyed by the design and by the generator's code (the estimator's
    settings are in the generated tables but not in the design)."""
    d = design_for("flight", builtin_airframe("hummingbird"))
    assert cache_tree(d) != cache_tree(dataclasses.replace(d, r2=2 * d.r2))


def test_the_named_errors_cross_process_boundaries() -> None:
    """A campaign's worker raises them to the parent: they pickle with their fields (a
    ProcessPoolExecutor's pool broke on unpickling a ScenarioError before)."""
    import pickle

    for err in (AirframeError("f.toml", "mass", "got -1"), ScenarioError("s", "plant.x", "bad")):
        back = pickle.loads(pickle.dumps(err))
        assert type(back) is type(err) and str(back) == str(err)
        assert (back.source, back.key, back.problem) == (err.source, err.key, err.problem)
