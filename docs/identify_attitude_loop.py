"""The attitude loop is identified, not copied: the second-order model the setpoint design
predicts with (``Airframe.attitude_loop``) is fitted to step responses of the vehicles'
own attitude loop (``python docs/identify_attitude_loop.py [--airframe NAME ...]``, about
a minute; the first run also generates a plant tree per airframe into the cache, ~5 s
each). Writes docs/attitude_loop_fit.json and docs/attitude_loop_fit.png (all airframes
only: with ``--airframe`` it prints).

For each built-in airframe, from hover, the loop flies a step of the roll, the pitch and the
yaw setpoint (``STEP``, 0.1 rad, halved until no rotor command reaches its limits: the
linear range the MPC predicts in) and of the collective thrust (+10 %), on two plants:

(a) ``rotorpy``: RotorPy 3.0.0's own ``Multirotor`` with ``control_abstraction="cmd_ctatt"``
    and its own ``step`` (its solve_ivp, RK45, default tolerances) at 500 Hz, aero off, no
    wind, ``quad_params`` of the airframe with its ``attitude_gains`` as ``kp_att``,
    ``kd_att``; its rotors lag in speed, ``w' = (w_cmd - w) / tau_m``, thrust ``k_eta w^2``;
(b) ``builtin``: our generated plant (``Plant.rk4_step``) with its first-order rotor lag on
    the input ``u`` (thrust ``K u``), flown by ``uavmpc.sim.attitude_loop`` at 500 Hz.

Per axis it fits ``a'' + 2 zeta a' / T + a / T^2 = k a_sp / T^2`` (``T``, ``zeta``, ``k``;
``scipy.optimize.least_squares`` on the simulated response over ``SETTLE`` slowest time
constants of the linearised loop; ``zeta`` may exceed 1), and to the vertical acceleration
after the thrust step a first-order lag (time constant and gain). The fit's RMS is relative
to the step. As a diagnostic it also gives the RMS of the linearised loop itself, ``kp /
(tau_m s^3 + s^2 + kd s + kp)``, which is third order: the second-order model's structure
cannot follow the rotor lag's pole where it is not fast beside the loop's.

Which fit each built-in's ``[attitude_loop]`` uses: RotorPy's for the Hummingbird and the
Crazyflie (RotorPy publishes their vehicles, ``rotorpy/vehicles/*_params.py``, and their
gains: kp_att 544, kd_att 46.64 and 310, 57), the builtin modelled loop's for the Qball-X4
(no RotorPy parameter file; its gains are ``damped_gains(1/15)``, 33.3 and 10, the rule in
``qball-x4.toml``). How much (a) and (b) differ is printed (``max |a - b|`` of the responses,
relative to the step) and kept in the JSON.

What the run of 2026-12-23 found (the JSON has every number). (a) and (b) agree to 0.3 % of
the step on every attitude axis and 0.6 % on the thrust: the physics differ only in the
rotor lag, on the speed in RotorPy and on the thrust in ours (RotorPy's RK45 adds 1e-7);
the largest difference is the Hummingbird's yaw, whose 0.025 rad step (0.1 and 0.05 rad
saturate its rotors: its yaw moment is 0.024 m of thrust) moves its rotors furthest from
hover. The second-order model fits the Hummingbird well (poles -18, -44, -138: RMS 0.5 %,
max 2.3 %), the Qball-X4 less (its rule puts all three poles at the real part -5: RMS 2.6
%, max 7.8 %) and the Crazyflie badly (a slow real pole at -5.8 under a pair at -4 +- 27j,
zeta 0.15: RMS 2.7 %, max 12 %; the fit is overdamped, zeta 1.36, and misses the ringing).
The linearised loop's own third-order response (``rms 3rd``, nothing fitted) is within 0.1-
0.4 % RMS for all three: that structure, the PD loop through a first-order rotor lag
(``kp / (tau_m s^3 + s^2 + kd s + kp)``: a double integrator, the rotors' lag, the PD), is
the one to predict with where the second order fits badly. The fitted gains ``k`` are just
below 1 (0.992-0.998), though the loop's steady-state gain is exactly 1 (``e = sin(a -
a_sp)``): the second order's compromise over the transient.
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from pathlib import Path

import numpy as np
import scipy.optimize
import scipy.signal

from uavmpc.airframe import ATTITUDE_AXES, BUILTIN_AIRFRAMES, Airframe, builtin_airframe
from uavmpc.design import MpcDesign
from uavmpc.model import dynamics
from uavmpc.sim.attitude_loop import H_INNER, AttitudeController, damped_gains, fly
from uavmpc.sim.plant import Plant
from uavmpc.sim.rotorpy_plant import euler_to_quat, hover_rotor_speeds, quad_params, quat_to_euler
from uavmpc.trees import library_for

HERE = Path(__file__).parent
#: Attitude setpoint step [rad] (halved until no rotor command saturates) and thrust step
STEP, THRUST_STEP = 0.1, 0.10
#: The response is fitted over SETTLE times the slowest time constant of the linear loop
SETTLE = 12.0
#: The fit of each built-in's [attitude_loop]
USED = {"qball-x4": "builtin", "hummingbird": "rotorpy", "crazyflie": "rotorpy"}
PLANTS = ("rotorpy", "builtin")


def linear_poles(af: Airframe) -> np.ndarray:
    """Poles of ``tau_m s^3 + s^2 + kd s + kp`` (each axis about hover)."""
    kp, kd = af.attitude_gains
    return np.roots([af.motor_time_constant, 1.0, kd, kp])


def window(af: Airframe) -> int:
    """Inner steps simulated: SETTLE slowest time constants of the linear loop."""
    return int(np.ceil(SETTLE / -linear_poles(af).real.max() / H_INNER))


def rotorpy_run(af: Airframe, sp: np.ndarray, thrust: float, n: int) -> np.ndarray:
    """(n + 1, 4): roll, pitch, yaw and vertical acceleration of RotorPy's cmd_ctatt loop."""
    from rotorpy.vehicles.multirotor import Multirotor

    kp, kd = af.attitude_gains
    v = Multirotor(quad_params(af) | {"kp_att": kp, "kd_att": kd}, control_abstraction="cmd_ctatt",
                   aero=False, enable_ground=False)  # fmt: skip
    s = {"x": np.array([0.0, 0.0, 1.0]), "v": np.zeros(3), "q": np.array([0.0, 0, 0, 1]),
         "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": hover_rotor_speeds(v)}  # fmt: skip
    control = {"cmd_thrust": thrust, "cmd_q": euler_to_quat(sp)}
    out = np.empty((n + 1, 4))
    for k in range(n + 1):
        out[k, :3] = quat_to_euler(s["q"], None if k == 0 else out[k - 1, :3])
        out[k, 3] = v.statedot(s, control, H_INNER)["vdot"][2]
        if k < n:
            s = v.step(s, control, H_INNER)
    return out


def builtin_run(af: Airframe, sp: np.ndarray, thrust: float, n: int) -> tuple[np.ndarray, bool]:
    """As :func:`rotorpy_run` on the builtin plant and our modelled loop, and whether a rotor
    command reached its limits."""
    ctl = AttitudeController.for_airframe(af)
    plant, p = Plant(library_for(MpcDesign.for_airframe(af))), ctl.params
    x, rotor = np.zeros((1, 12)), np.full((1, 4), af.hover_input)
    x[0, 2] = 1.0
    eta, out, clipped = np.ones((1, 4)), np.empty((n + 1, 4)), False
    for k in range(n + 1):
        out[k, :3], out[k, 3] = x[0, 3:6], dynamics(x[0], rotor[0], p)[8]
        u = ctl.rotor_inputs(x, sp[None], [thrust])
        clipped |= bool(np.isin(u, af.rotor_limits).any())
        if k < n:
            x, rotor = fly(plant, ctl, x, rotor, sp[None], [thrust], eta, 1,
                           rotor_tau=af.motor_time_constant)  # fmt: skip
    return out, clipped


def second_order(t: np.ndarray, T: float, zeta: float, k: float) -> np.ndarray:
    """Unit-step response of ``k / (T^2 s^2 + 2 zeta T s + 1)``."""
    return scipy.signal.step(([k], [T * T, 2 * zeta * T, 1.0]), T=t)[1]


def errors(resid: np.ndarray) -> dict[str, float]:
    """RMS and largest absolute residual (relative to the step: the responses are unit)."""
    return {"rms": float(np.sqrt(np.mean(resid**2))), "max": float(np.abs(resid).max())}


def fit_axis(t: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """T, zeta, k of the second-order model fitted to the unit-step response ``y``."""

    def resid(q: np.ndarray) -> np.ndarray:
        return second_order(t, np.exp(q[0]), np.exp(q[1]), q[2]) - y

    starts = [(np.log(T), np.log(z), y[-1]) for T in t[-1] * np.array([0.03, 0.1, 0.3])
              for z in (0.2, 0.7, 2.0)]  # fmt: skip
    best = min((scipy.optimize.least_squares(resid, s, x_scale=[1, 1, 0.1]) for s in starts),
               key=lambda r: r.cost)  # fmt: skip
    T, zeta, k = float(np.exp(best.x[0])), float(np.exp(best.x[1])), float(best.x[2])
    return {"T": T, "zeta": zeta, "k": k} | errors(best.fun)


def fit_thrust(t: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Time constant and gain of ``k (1 - exp(-t / tau))`` fitted to the normalised vertical
    acceleration ``y``."""

    def resid(q: np.ndarray) -> np.ndarray:
        return q[1] * (1.0 - np.exp(-t / np.exp(q[0]))) - y

    r = scipy.optimize.least_squares(resid, [np.log(t[-1] / 10), y[-1]])
    return {"tau": float(np.exp(r.x[0])), "k": float(r.x[1])} | errors(r.fun)


def third_order_rms(af: Airframe, t: np.ndarray, y: np.ndarray) -> float:
    """RMS of the linearised loop's own unit-step response against ``y`` (no fit)."""
    kp, kd = af.attitude_gains
    lin = scipy.signal.step(([kp], [af.motor_time_constant, 1.0, kd, kp]), T=t)[1]
    return float(np.sqrt(np.mean((lin - y) ** 2)))


def identify(af: Airframe) -> dict:
    """Both plants' responses and fits for one airframe (the JSON's entry, with the
    responses under ``_responses`` for the figure)."""
    n, m = window(af), af.mass * 9.81
    t = np.arange(n + 1) * H_INNER
    entry = {
        "attitude_gains": list(af.attitude_gains),
        "motor_time_constant": af.motor_time_constant,
        "linear_poles": [str(np.round(p, 3)) for p in linear_poles(af)],
        "window_s": float(t[-1]),
        "steps": {},
        "used": USED[af.name],
    }
    responses: dict[str, dict[str, np.ndarray]] = {p: {} for p in PLANTS}
    fits: dict[str, dict[str, dict]] = {p: {} for p in PLANTS}
    for i, axis in enumerate(ATTITUDE_AXES):
        step = STEP
        while True:
            sp = np.zeros(3)
            sp[i] = step
            b, clipped = builtin_run(af, sp, m, n)
            if not clipped:
                break
            step /= 2
        a = rotorpy_run(af, sp, m, n)
        entry["steps"][axis] = step
        for plant, run in (("rotorpy", a), ("builtin", b)):
            y = run[:, i] / step
            responses[plant][axis] = y
            fits[plant][axis] = fit_axis(t, y) | {"rms_third_order": third_order_rms(af, t, y)}
    entry["steps"]["thrust"] = THRUST_STEP
    up = m * (1 + THRUST_STEP)
    for plant, run in (("rotorpy", rotorpy_run(af, np.zeros(3), up, n)),
                       ("builtin", builtin_run(af, np.zeros(3), up, n)[0])):  # fmt: skip
        y = run[:, 3] / (9.81 * THRUST_STEP)
        responses[plant]["thrust"] = y
        fits[plant]["thrust"] = fit_thrust(t, y)
    entry["fits"] = fits
    a, b = responses["rotorpy"], responses["builtin"]
    entry["max_difference"] = {ax: float(np.abs(a[ax] - b[ax]).max()) for ax in a}
    entry["_responses"] = {"t": t, **responses}
    return entry


def toml_table(entry: dict, date: str) -> str:
    """The airframe's ``[attitude_loop]`` from the fit it uses."""
    f = entry["fits"][entry["used"]]

    def row(key: str) -> str:
        return "[" + ", ".join(f"{f[ax][key]:.4g}" for ax in ATTITUDE_AXES) + "]"

    return "\n".join([
        "[attitude_loop]",
        f"time_constant = {row('T')}",
        f"damping = {row('zeta')}",
        f"gain = {row('k')}",
        f"thrust_time_constant = {f['thrust']['tau']:.4g}",
        f'source = "docs/identify_attitude_loop.py: {entry["used"]} cmd_ctatt steps, {date}"',
    ])  # fmt: skip


def print_table(results: dict[str, dict]) -> None:
    print(f"{'airframe':12} {'plant':8} {'axis':6} {'T [s]':>8} {'zeta':>6} {'k':>6} "
          f"{'rms':>7} {'max':>7} {'rms 3rd':>8} {'max|a-b|':>9}")  # fmt: skip
    for name, e in results.items():
        for plant in PLANTS:
            for ax, f in e["fits"][plant].items():
                T, z = (f["tau"], "-") if ax == "thrust" else (f["T"], f"{f['zeta']:.3f}")
                third = f"{f['rms_third_order']:.2%}" if "rms_third_order" in f else "-"
                print(f"{name:12} {plant:8} {ax:6} {T:8.4f} {z:>6} {f['k']:6.3f} "
                      f"{f['rms']:7.2%} {f['max']:7.2%} {third:>8} "
                      f"{e['max_difference'][ax]:9.2%}")  # fmt: skip


def rule_check(tau: float, n: int = 300) -> tuple[float, float]:
    """The slowest-pole decay of :func:`damped_gains` and the best on a grid of ``n x n``
    gains (log-spaced around it) with every pole's zeta >= 0.5."""
    kp0, kd0 = damped_gains(tau)
    best = 0.0
    for kp in kp0 * np.logspace(-1.5, 1.5, n):
        for kd in kd0 * np.logspace(-1.5, 1.5, n):
            r = np.roots([tau, 1.0, kd, kp])
            if (r.real < 0).all() and (-r.real / np.abs(r) >= 0.5 - 1e-9).all():
                best = max(best, float(-r.real.max()))
    return float(-np.roots([tau, 1.0, kd0, kp0]).real.max()), best


def fitted(f: dict[str, float], t: np.ndarray, thrust: bool) -> np.ndarray:
    """A fit's response at ``t`` (the thrust's first-order lag, else the second order)."""
    if thrust:
        return f["k"] * (1 - np.exp(-t / f["tau"]))
    return second_order(t, f["T"], f["zeta"], f["k"])


def figure(results: dict[str, dict], path: Path) -> None:
    """Responses (RotorPy thick, builtin thin) and fits (dashed), one row per airframe."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = (*ATTITUDE_AXES, "thrust")
    fig, axs = plt.subplots(len(results), 4, figsize=(14, 3.2 * len(results)), squeeze=False)
    for row, (name, e) in zip(axs, results.items(), strict=True):
        t = e["_responses"]["t"]
        for ax, col in zip(row, cols, strict=True):
            for plant, colour, lw in (("rotorpy", "C0", 3.0), ("builtin", "C1", 1.2)):
                y = e["_responses"][plant][col]
                ax.plot(t, y, colour, lw=lw, alpha=0.6 if lw > 2 else 1, label=plant)
                fit = fitted(e["fits"][plant][col], t, col == "thrust")
                ax.plot(t, fit, colour, ls="--", lw=1, label=f"{plant} fit")
            f = e["fits"][e["used"]][col]
            what = (f"tau {f['tau']:.4f} s" if col == "thrust" else
                    f"T {f['T']:.4f} s, zeta {f['zeta']:.3f}, k {f['k']:.3f}")  # fmt: skip
            ax.text(0.97, 0.05, f"{e['used']} fit: {what}\nrms {f['rms']:.2%}, max "
                    f"{f['max']:.2%}", transform=ax.transAxes, ha="right", fontsize=7)  # fmt: skip
            if col == "thrust":
                ax.set_xlim(0, min(t[-1], 10 * f["tau"]))
            unit = " (a_z / 0.1 g)" if col == "thrust" else f" ({e['steps'][col]:g} rad step)"
            ax.set_title(f"{name}: {col}{unit}", fontsize=9)
            ax.set_xlabel("t [s]")
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=7, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--airframe", action="append", choices=BUILTIN_AIRFRAMES)
    args = ap.parse_args()
    names = args.airframe or list(BUILTIN_AIRFRAMES)
    date, t0 = datetime.date.today().isoformat(), time.perf_counter()
    results = {}
    for name in names:
        t1 = time.perf_counter()
        results[name] = identify(builtin_airframe(name))
        print(f"{name}: {time.perf_counter() - t1:.1f} s", flush=True)
    print_table(results)
    tau = builtin_airframe("qball-x4").motor_time_constant
    rule, grid = rule_check(tau)
    print(
        f"\nqball-x4 rule damped_gains(1/15) = {damped_gains(tau)}: slowest decay {rule:.4f} "
        f"1/s (bound 1/(3 tau) = {1 / (3 * tau):.4f}); grid search best {grid:.4f}"
    )
    for name, e in results.items():
        print(f"\n# {name}\n{toml_table(e, date)}")
    if args.airframe is None:
        out = {"date": date, "h_inner": H_INNER, "settle": SETTLE,
               "qball_rule": {"gains": damped_gains(tau), "decay": rule, "grid_best": grid},
               "airframes": {k: {f: v for f, v in e.items() if f != "_responses"}
                             for k, e in results.items()}}  # fmt: skip
        (HERE / "attitude_loop_fit.json").write_text(json.dumps(out, indent=1) + "\n")
        figure(results, HERE / "attitude_loop_fit.png")
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
