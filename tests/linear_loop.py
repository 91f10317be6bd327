"""An independent small-signal model of one agent's loop: the unconstrained MPC (23) as a
linear feedback, derived here with numpy from the cost (not from the generated code), the
on-board Kalman filter, and the linearised plant with a motor lag of its own."""

from __future__ import annotations

import dataclasses

import numpy as np

from uavmpc.agent.estimation import EstimatorSettings, kalman_gain
from uavmpc.design import MpcDesign
from uavmpc.model import NU, NX, augmented_linearization, zoh


def mpc_feedback(d: MpcDesign) -> tuple[np.ndarray, np.ndarray]:
    """``(Kx, Ku)`` with ``v_0 = Kx x0 + Ku u_prev`` minimising (23a) without constraints,
    the objective being the equilibrium for the disturbance in ``x0`` (``objective``)."""
    F, G = d.prediction_model()
    N, n = d.horizon, d.nx
    Phi = np.vstack([np.linalg.matrix_power(F, k + 1) for k in range(N)])
    Gam = np.zeros((N * n, N * NU))
    for k in range(N):
        for j in range(k + 1):
            Gam[k * n : (k + 1) * n, j * NU : (j + 1) * NU] = np.linalg.matrix_power(F, k - j) @ G
    Qb = np.kron(np.eye(N), d.Q_prediction)
    Qb[-n:, -n:] += d.terminal_weight()
    D = np.eye(N * NU) - np.eye(N * NU, k=-NU)  # input increments
    E1 = np.eye(N * NU, NU)
    R2b = np.kron(np.eye(N), d.R2)
    H = Gam.T @ Qb @ Gam + np.kron(np.eye(N), d.R1) + D.T @ R2b @ D
    obj = np.zeros((n, n))  # x0 -> the objective: the equilibrium for x0's disturbance
    if d.disturbance:
        obj[:, n - 2 :] = np.column_stack([d.objective(np.zeros(NX), e) for e in np.eye(2)])
    V = np.linalg.solve(H, np.hstack([Gam.T @ Qb @ (np.vstack([obj] * N) - Phi), D.T @ R2b @ E1]))
    return V[:NU, :n], V[:NU, n:]


def spectral_radius(d: MpcDesign, plant_tau: float, est: EstimatorSettings | None = None) -> float:
    """Of the loop plant (motor lag ``plant_tau``, 0: none) - filter - MPC, linearised."""
    Kx, Ku = mpc_feedback(d)
    F, G = d.prediction_model()
    n = d.nx
    L = kalman_gain(d, est or EstimatorSettings()) if n > NX else np.eye(n, NX)
    p = dataclasses.replace(d.params, tau_m=plant_tau) if plant_tau > 0 else d.params
    Fp, Gp = zoh(*augmented_linearization(p, plant_tau > 0, False), d.params.Ts)
    m = len(Fp)
    Cp, C = np.eye(NX, m), np.eye(NX, n)
    # state [plant, predicted estimate, previous input]; the estimate is corrected first
    corr_p, corr_m = L @ Cp, np.eye(n) - L @ C
    vp, vm = Kx @ corr_p, Kx @ corr_m
    M = np.block(
        [
            [Fp + Gp @ vp, Gp @ vm, Gp @ Ku],
            [F @ corr_p + G @ vp, F @ corr_m + G @ vm, G @ Ku],
            [vp, vm, Ku],
        ]
    )
    return float(max(abs(np.linalg.eigvals(M))))


def steady_offset(d: MpcDesign, accel: np.ndarray) -> np.ndarray:
    """Steady state (12,) of the paper-style loop (MPC on the measured state, no
    disturbance model) under a constant horizontal acceleration ``accel`` on the model."""
    Kx, Ku = mpc_feedback(d)
    F, G = d.prediction_model()
    Fd, _ = zoh(*augmented_linearization(d.params, False, True), d.params.Ts)
    e = Fd[:NX, NX:] @ accel  # what the wind adds over one sample
    K = np.linalg.solve(np.eye(NU) - Ku, Kx)  # u = Kx x + Ku u at rest
    return np.linalg.solve(np.eye(NX) - F - G @ K, e)
