"""What an agent takes itself to be at a sample: its own measurement checked, or, where it is
rejected, what stands in for it (the Python twin of ``measure`` in ``agent.c``).

A measurement that is not finite or not physically possible (``checks.state_plausible``),
or, with the flight design, whose innovation fails the chi-square gate
(``ControllerSettings.gate``), is rejected. Then, for at most ``hold_time`` after the last
accepted one, the paper design acts on that last one (held) and the flight design on its
estimate predicted through (``HELD``); after that the agent hovers without solving
(``NO_MEASUREMENT``) until a measurement is accepted. The gate is never applied past
``hold_time``: the next plausible measurement restarts the estimate (a real jump, or an
estimate gone astray, is then believed).
"""

from __future__ import annotations

import numpy as np

from uavmpc.agent.checks import CHECK_BITS, CHECKS, state_plausible
from uavmpc.agent.estimation import KalmanEstimator

#: Step flags (``UAVMPC_AGENT_*``): the measurement was rejected and the held or predicted
#: state stands in; none was accepted for ``hold_time``: the agent hovers without a QP
HELD, NO_MEASUREMENT = 1 << 20, 1 << 21
#: Times within this are equal [s]: sample times are sums of Ts (5.4 - 4.8 > 0.6 in double)
TIME_TOL = 1e-6


class OwnState:
    """An agent's own state from its measurements, one :meth:`measure` per sample.

    Parameters
    ----------
    settings : ControllerSettings
        ``hold_time`` and ``gate``.
    params : QuadrotorParams
        The model's: its flight altitude (model coordinates: ``z - z_bar``) and Ts.
    estimator : KalmanEstimator or None
        The flight design's estimate (corrected here), None for the paper design.

    Attributes
    ----------
    x : (12,) array
        The state the agent acts on and broadcasts (absolute); zeros before any
        measurement was accepted.
    stamp : float
        When ``x`` is of, as broadcast: this sample, or the held measurement's time (-inf
        before any was accepted: nothing to send).
    flags : int
        The last sample's ``HELD``, ``NO_MEASUREMENT`` and rejection bits.
    rejections : (len(CHECKS),) int array
        Own inputs rejected so far, by kind.
    fault_time : float
        When a fault was diagnosed (-inf: none): no gate for ``hold_time`` from then.
    """

    def __init__(self, settings, params, estimator: KalmanEstimator | None) -> None:
        self.hold_time, self.gate = settings.hold_time, settings.gate
        self.z_bar, self.Ts, self.estimator = params.z_bar, params.Ts, estimator
        self.x, self.stamp, self.flags, self.t = np.zeros(12), -np.inf, 0, None
        self.restarted = False
        self.fault_time = -np.inf  # a diagnosed fault's (AgentController.fail)
        self._measured, self._measured_time = np.zeros(12), -np.inf
        self.rejections = np.zeros(len(CHECKS), dtype=np.int64)

    def _reject(self, kind: str) -> int:
        self.rejections[CHECKS.index(kind)] += 1
        return CHECK_BITS[kind]

    def next_time(self) -> float:
        """The time of the next sample for a caller without a clock: the last one's plus
        ``Ts``, from 0."""
        return 0.0 if self.t is None else self.t + self.Ts

    def measure(self, t: float, x: np.ndarray) -> int:
        """The measurement ``x`` (12, absolute) of the sample at ``t``; returns its flags.
        :attr:`restarted` says whether it restarted the estimate (the governor restarts
        with it, so that the tracking error does not step)."""
        self.t, self.restarted = t, False
        recent = t - self._measured_time <= self.hold_time + TIME_TOL
        est, flags = self.estimator, 0
        ok = state_plausible(x)
        if ok:
            y = np.array(x, dtype=float)
            y[2] -= self.z_bar
            # within hold_time of a diagnosed fault the model is wrong until the estimate
            # learns it: no gate (the faulty vehicle's attitude steps from the prediction)
            learning = t - self.fault_time <= self.hold_time + TIME_TOL
            gated = est is not None and recent and est.x is not None and not learning
            if gated and not est.innovation(y) <= self.gate:
                flags, ok = self._reject("outlier"), False
        else:
            flags = self._reject("state")
        if ok:
            if est is not None and not recent and est.x is not None:
                est.restart(y)  # none for hold_time: it starts anew from y
                self.restarted = True
            elif est is not None:
                est.correct(y)
            self._measured, self._measured_time = np.array(x, dtype=float), t
            self.x, self.stamp = self._measured, t
        elif not recent:  # hover on the last measurement known
            self.x, self.stamp = self._measured, self._measured_time
            flags |= NO_MEASUREMENT
        elif est is not None:  # the estimate predicted through the rejected measurement
            self.x, self.stamp = est.x[:12].copy(), t
            self.x[2] += self.z_bar
            flags |= HELD
        else:  # the last accepted measurement, held
            self.x, self.stamp = self._measured, self._measured_time
            flags |= HELD
        self.flags = flags
        return flags

    @property
    def model_state(self) -> np.ndarray:
        """The state the QP starts from, in model coordinates: the estimate, else ``x``."""
        if self.estimator is not None and self.estimator.x is not None:
            return self.estimator.x.copy()
        x = self.x.copy()
        x[2] -= self.z_bar
        return x
