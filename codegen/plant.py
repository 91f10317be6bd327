"""The nonlinear plant of eqs. (3)-(14) as one fixed RK4 step, built in CasADi from the
same formula as ``uavmpc.model.dynamics`` (``state_rates``), for the simulator."""

from __future__ import annotations

import casadi as ca

from uavmpc.model import NU, NX, QuadrotorParams, mixer, state_rates


def plant_rk4_function(params: QuadrotorParams) -> ca.Function:
    """``x+ = uavmpc_plant_rk4(x, u, eta, h)``: one RK4 step of length h, inputs held."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", NU)
    eta = ca.SX.sym("eta", NU)
    h = ca.SX.sym("h")
    wrench = ca.mtimes(ca.DM(mixer(params)), eta * u)
    wrench = [wrench[k] for k in range(NU)]

    def f(s: ca.SX) -> ca.SX:
        return ca.vertcat(*state_rates([s[k] for k in range(NX)], wrench, params, ca.sin, ca.cos))

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    x_next = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("uavmpc_plant_rk4", [x, u, eta, h], [x_next], ["x", "u", "eta", "h"], ["x_next"])
