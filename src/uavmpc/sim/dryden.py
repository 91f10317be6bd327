"""Dryden wind gusts without torch: a numpy port of RotorPy's Dryden filter, vectorised over
vehicles, with its own random generator, and ``sigma`` the gusts' standard deviation.

Ported from RotorPy 3.0.0, ``rotorpy/wind/dryden_utils.py`` (``GustModelBase``,
``DrydenWind``) and ``rotorpy/wind/dryden_winds.py`` (``DrydenGust``), which RotorPy adapted
from github.com/goromal/wind-dynamics. RotorPy's licence (MIT):

    Copyright 2023 RotorPy Authors

    Permission is hereby granted, free of charge, to any person obtaining a copy of this
    software and associated documentation files (the "Software"), to deal in the Software
    without restriction, including without limitation the rights to use, copy, modify,
    merge, publish, distribute, sublicense, and/or sell copies of the Software, and to permit
    persons to whom the Software is furnished to do so, subject to the following conditions:
    The above copyright notice and this permission notice shall be included in all copies or
    substantial portions of the Software. THE SOFTWARE IS PROVIDED "AS IS", WITHOUT WARRANTY
    OF ANY KIND, EXPRESS OR IMPLIED, INCLUDING BUT NOT LIMITED TO THE WARRANTIES OF
    MERCHANTABILITY, FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN NO EVENT SHALL
    THE AUTHORS OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER LIABILITY,
    WHETHER IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM, OUT OF OR IN
    CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE SOFTWARE.

(RotorPy's own module imports torch at import time, so the package never imports it.)

The filter, per axis: the Tustin discretisation at the step ``dt`` of

    H(s) = alpha (1 + b s) / (1 + c s)^2,  alpha = sigma sqrt(2 L / (pi V)),
    b = 2 sqrt(3) L / V,  c = 2 L / V,  V = 1 m/s (RotorPy's),

driven by one draw of U(-1, 1) per step and axis; steps longer than 0.05 s are cut into
steps of at most 0.05 s and the last output is returned. Length scales (MIL-F-8785C, low
altitude): ``L_z = altitude``, ``L_x = L_y = L_z / (0.177 + 0.000823 L_z)^1.2`` (in feet).

The one change: RotorPy's ``sig_wind`` is *not* the gusts' standard deviation (driven by
U(-1, 1), of variance 1/3, the output's standard deviation is ``sigma sqrt(dt / (3 pi))``:
4.6 % of ``sigma`` at dt = 0.02 s). Here, by default (``sigma_is_std=True``), the noise is
multiplied by ``sqrt(3 pi / dt)`` (dt: that filter step's length), so that the stationary
standard deviation is ``sigma`` per axis, to within the Tustin discretisation: from 0.05 %
(L = 15 m, dt = 0.02 s) to 1 % (L = 1 m, dt = 0.05 s) low. ``sigma_is_std=False`` keeps
RotorPy's meaning (for the equivalence test: then, with a ``RandomState`` seeded as
RotorPy's global ``np.random``, the same draws in the same order, the same winds).
"""

from __future__ import annotations

import numpy as np

#: GustModelBase's step: longer steps are cut into steps of at most this [s].
INNER_DT = 0.05
#: RotorPy's airspeed through the gusts [m/s], hard-coded in DrydenWind.
AIRSPEED = 1.0


def length_scales(altitude: float) -> np.ndarray:
    """Dryden length scales ``(L_x, L_y, L_z)`` [m] at ``altitude`` [m] (DrydenWind)."""
    lz_ft = 3.281 * altitude
    lx_ft = lz_ft / ((0.177 + 0.000823 * lz_ft) ** 1.2)
    return np.array([lx_ft, lx_ft, lz_ft]) / 3.281


def _triple(name: str, value: object, nonnegative: bool) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers (x, y, z) [m/s], got {value!r}") from None
    if not np.isfinite(a).all() or (nonnegative and (a < 0).any()):
        what = "finite numbers >= 0" if nonnegative else "finite numbers"
        raise ValueError(f"{name} must be 3 {what} (x, y, z) [m/s], got {value!r}")
    return a


class DrydenGusts:
    """Dryden gusts of ``n`` vehicles, independent per vehicle and axis; :meth:`sample`
    advances them by ``dt`` and returns the world wind (mean + gust).

    Parameters
    ----------
    n : int
        Number of vehicles (>= 1).
    dt : float
        Time between two samples [s] (> 0): call :meth:`sample` once per ``dt``.
    mean : 3 numbers
        Mean wind, world frame [m/s].
    sigma : 3 numbers >= 0
        Gust standard deviation per world axis [m/s] (RotorPy's ``sig_wind`` with
        ``sigma_is_std=False``).
    altitude : float
        Altitude the length scales are computed for [m] (> 0; RotorPy's default 2).
    rng : int, numpy Generator or RandomState
        The noise: a seed (``np.random.default_rng(seed)``) or a generator of ours (never
        numpy's global one). Draws are in RotorPy's order: vehicle, axis, filter step.
    sigma_is_std : bool
        ``sigma`` is the standard deviation (default), or RotorPy's ``sig_wind``.
    """

    def __init__(
        self,
        n: int,
        dt: float,
        mean: object = (0.0, 0.0, 0.0),
        sigma: object = (0.0, 0.0, 0.0),
        *,
        altitude: float = 2.0,
        rng: int | np.random.Generator | np.random.RandomState = 0,
        sigma_is_std: bool = True,
    ) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be an integer >= 1 (vehicles), got {n!r}")
        for name, v in (("dt", dt), ("altitude", altitude)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < v < np.inf):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0:
            rng = np.random.default_rng(int(rng))
        elif not isinstance(rng, (np.random.Generator, np.random.RandomState)):
            raise ValueError(
                f"rng must be a seed (an integer >= 0) or a numpy Generator, got {rng!r}"
            )
        self.n, self.dt, self.rng, self.sigma_is_std = int(n), float(dt), rng, bool(sigma_is_std)
        self.mean = _triple("mean", mean, False)
        self.sigma = _triple("sigma", sigma, True)
        L = length_scales(float(altitude))[:, None]  # (3, 1)
        alpha = self.sigma[:, None] * np.sqrt(2 * L / np.pi / AIRSPEED)
        self.alpha = np.broadcast_to(alpha, (3, self.n)).copy()
        self.beta = self.alpha * 2 * np.sqrt(3) * L / AIRSPEED
        c = 2 * L / AIRSPEED
        self.delta, self.gamma = 2 * c, c * c
        # the filter's last two inputs and outputs per axis and vehicle (3, n), from rest
        self.u1, self.u2, self.y1, self.y2 = (np.zeros((3, self.n)) for _ in range(4))
        steps, t = [], 0.0
        while t < self.dt:  # GustModelBase.integrate's cut of dt
            steps.append(min(INNER_DT, self.dt - t) if self.dt > INNER_DT else self.dt)
            t += steps[-1]
        self.steps = steps

    def _run(self, dt: float, u: np.ndarray) -> np.ndarray:
        """GustModelBase.run for every axis and vehicle, with the draws ``u`` (3, n)."""
        d, g = self.delta, self.gamma
        c1 = 1.0 + 2 * d / dt + 4 * g / dt / dt
        c2 = 2.0 - 8 * g / dt / dt
        c3 = 1.0 - 2 * d / dt + 4 * g / dt / dt
        c4 = self.alpha + 2 * self.beta / dt
        c5 = 2 * self.alpha
        c6 = self.alpha - 2 * self.beta / dt
        if self.sigma_is_std:
            u = u * np.sqrt(3 * np.pi / dt)
        y = (c4 * u + c5 * self.u1 + c6 * self.u2 - c2 * self.y1 - c3 * self.y2) / c1
        self.u2, self.u1, self.y2, self.y1 = self.u1, u, self.y1, y
        return y

    def sample(self) -> np.ndarray:
        """Advance by ``dt``; the wind of every vehicle (n, 3), world frame [m/s]."""
        draws = self.rng.uniform(-1.0, 1.0, size=(self.n, 3, len(self.steps)))
        y = None
        for j, dt in enumerate(self.steps):
            y = self._run(dt, draws[:, :, j].T)
        return self.mean + y.T
