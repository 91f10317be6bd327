"""The realism models of a simulation (``uavmpc.realism`` lists the options and what each
does): the sensors, the network and the wind, with their own random streams, and
:class:`Disturbances`, what one run holds of them and records.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from uavmpc.agent.checks import MSG_LEAVING
from uavmpc.model import NU, NX
from uavmpc.realism import Realism

#: The random streams, one per model: ``default_rng([seed, STREAMS[model]])``.
STREAMS = {"sensors": 1, "network": 2, "wind": 3, "frames": 4, "glitches": 5}


# --- the sensors ----------------------------------------------------------------------------
class Sensors:
    """Each agent's measurement of its own state: the truth plus Gaussian white noise on the
    position and the velocity (module docstring).

    Parameters
    ----------
    realism : Realism
    seed : int
        The scenario's seed.
    """

    def __init__(self, realism: Realism, seed: int) -> None:
        self.std = np.zeros(NX)
        self.std[0:3] = realism.position_noise
        self.std[6:9] = realism.velocity_noise
        self.rng = np.random.default_rng([seed, STREAMS["sensors"]])

    def measure(self, x: np.ndarray) -> np.ndarray:
        """Measured states (N, 12) of the true states ``x`` (N, 12); NaN rows stay NaN."""
        return x + self.std * self.rng.standard_normal(x.shape)


# --- the network ----------------------------------------------------------------------------
class Network:
    """What reaches whom at every sample (module docstring of ``uavmpc.realism``): it only
    delivers; what each agent keeps of it is its own (``uavmpc.agent.neighbours``).

    Parameters
    ----------
    n : int
        Number of agents of the scenario.
    delay_steps : int
        Samples between a broadcast and its arrival.
    packet_loss : float
        Probability that one receiver misses one broadcast.
    frame_loss : float
        Probability that one receiver misses every broadcast of a sample.
    seed : int
        The scenario's seed.
    """

    def __init__(
        self, n: int, delay_steps: int, packet_loss: float, frame_loss: float, seed: int
    ) -> None:
        self.n, self.delay_steps = n, delay_steps
        self.packet_loss, self.frame_loss = packet_loss, frame_loss
        self.rng = np.random.default_rng([seed, STREAMS["network"]])
        self.frames = np.random.default_rng([seed, STREAMS["frames"]])
        self._in_flight: deque[tuple[np.ndarray, np.ndarray]] = deque()

    def exchange(
        self, msgs: np.ndarray, sent: np.ndarray, listening: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One sample: send this sample's broadcasts, deliver those sent ``delay_steps`` ago.

        Parameters
        ----------
        msgs : (n,) record array
            What each agent broadcasts (``agent.h``'s message; row i agent i's).
        sent, listening : (n,) bool arrays
            Which agents broadcast and which receive (the present ones with a link).

        Returns
        -------
        attempted, delivered : (n, n) bool arrays
            ``[r, s]``: a broadcast of s reached r's antenna / was received (not lost); the
            alarms, delivered apart, are in neither.
        receivers, arrivals : (m,) int array, (m,) record array
            What arrived: ``arrivals[j]`` at ``receivers[j]``, by receiver, the alarms (this
            sample's broadcasts of faulty agents inside W, at once and never lost) after the
            delayed broadcasts.
        """
        n = self.n
        alarm = sent & ((msgs["flags"] & MSG_LEAVING) != 0)
        self._in_flight.append((msgs.copy(), sent & ~alarm))
        lost = self.rng.random((n, n)) < self.packet_loss  # drawn at every sample
        if self.frame_loss > 0:
            lost |= (self.frames.random(n) < self.frame_loss)[:, None]
        attempted = np.zeros((n, n), dtype=bool)
        delivered = attempted.copy()
        then = msgs[:0]
        if len(self._in_flight) > self.delay_steps:
            then, was_sent = self._in_flight.popleft()
            attempted = listening[:, None] & was_sent[None, :] & ~np.eye(n, dtype=bool)
            delivered = attempted & ~lost
        rows, cols = np.nonzero(delivered)
        a_rows, a_cols = np.nonzero(listening[:, None] & alarm[None, :] & ~np.eye(n, dtype=bool))
        receivers = np.concatenate([rows, a_rows])
        arrivals = np.concatenate([then[cols], msgs[a_cols]])
        order = np.argsort(receivers, kind="stable")
        return attempted, delivered, receivers[order], arrivals[order]


def everyone_hears(msgs: np.ndarray, sent: np.ndarray, listening: np.ndarray):
    """The perfect network: every broadcast of the sample reaches every other listening
    agent at once: ``(receivers, arrivals)`` as :meth:`Network.exchange`'s."""
    n = len(msgs)
    rows, cols = np.nonzero(listening[:, None] & sent[None, :] & ~np.eye(n, dtype=bool))
    return rows, msgs[cols]


# --- the sensors' glitches ------------------------------------------------------------------
#: The components a motion capture measures (x, y, z, the angles, the velocity): an outlier
#: (a marker swap) is one of them
MOCAP = 9


class Glitches:
    """Measurements gone wrong: at each sample and agent, with probability ``nan_rate`` one
    component is NaN, with probability ``outlier_rate`` one of those a motion capture gives
    (position, attitude, velocity; not the gyro's body rates) is off by ``+-outlier_size``
    (``uavmpc.realism``).

    Parameters
    ----------
    realism : Realism
    seed : int
        The scenario's seed.
    """

    def __init__(self, realism: Realism, seed: int) -> None:
        self.nan_rate, self.outlier_rate = realism.nan_rate, realism.outlier_rate
        self.size = realism.outlier_size
        self.rng = np.random.default_rng([seed, STREAMS["glitches"]])

    def corrupt(self, xm: np.ndarray) -> np.ndarray:
        """The measurements ``xm`` (N, 12) with this sample's glitches (a copy)."""
        n = len(xm)
        draw = self.rng.random((n, 2))  # drawn at every sample
        component = self.rng.integers(0, NX, (n, 2)) % [NX, MOCAP]
        sign = self.rng.choice([-1.0, 1.0], n)
        out = np.array(xm, dtype=float)
        rows = np.arange(n)
        hit = draw[:, 1] < self.outlier_rate
        out[rows[hit], component[hit, 1]] += sign[hit] * self.size
        nan = draw[:, 0] < self.nan_rate
        out[rows[nan], component[nan, 0]] = np.nan
        return out


# --- the wind -------------------------------------------------------------------------------
class Wind:
    """Horizontal disturbance accelerations: a common mean plus an Ornstein-Uhlenbeck gust
    per agent and axis, sampled exactly at ``Ts`` (module docstring).

    Parameters
    ----------
    realism : Realism
    n : int
        Number of agents of the scenario.
    Ts : float
        Sampling time [s].
    seed : int
        The scenario's seed.
    """

    def __init__(self, realism: Realism, n: int, Ts: float, seed: int) -> None:
        self.mean = np.asarray(realism.wind_mean, dtype=float)
        self.sigma = realism.wind_gust
        self.decay = float(np.exp(-Ts / realism.wind_tau))
        self.rng = np.random.default_rng([seed, STREAMS["wind"]])
        self.gust = self.sigma * self.rng.standard_normal((n, 2))  # stationary start

    def sample(self) -> np.ndarray:
        """(n, 2) accelerations for the coming period [m/s^2]; advances the gusts by Ts."""
        accel = self.mean + self.gust
        innovation = self.rng.standard_normal(self.gust.shape)
        self.gust = self.decay * self.gust + self.sigma * np.sqrt(1 - self.decay**2) * innovation
        return accel


# --- one run's realism ----------------------------------------------------------------------
class Disturbances:
    """The realism models a scenario switches on, for one run of ``n`` agents over ``T``
    samples, and what they did (:attr:`rec`, the fields of ``RealismRecord``).

    ``rotor`` holds the applied rotor inputs of the disturbed plant (rotor lag or wind),
    None for the paper's plant.
    """

    def __init__(self, realism: Realism, seed: int, n: int, T: int, Ts: float) -> None:
        r = realism
        self.realism = r
        self.sensors = Sensors(r, seed) if r.sensor_noise else None
        self.network = None
        if r.network:
            self.network = Network(n, r.delay_steps(Ts), r.packet_loss, r.frame_loss, seed)
        self.glitches = Glitches(r, seed) if r.glitches else None
        self.wind = Wind(r, n, Ts, seed) if r.wind else None
        self.rotor = np.full((n, NU), np.nan) if r.disturbed_plant else None
        shapes = {
            "measured": ((T, n, NX), self.sensors or self.glitches),
            "rotor": ((T, n, NU), self.rotor),
            "wind": ((T, n, 2), self.wind),
            "seen": ((T, n, n, 2), self.network),
        }
        self.rec = {k: np.full(s, np.nan) for k, (s, on) in shapes.items() if on is not None}
        if self.network is not None:
            self.rec |= {k: np.zeros((T, n, n), bool) for k in ("attempted", "delivered")}

    def measure(self, k: int, x: np.ndarray) -> np.ndarray:
        """What every agent measures at sample k: ``x`` itself without sensor noise or
        glitches."""
        if self.sensors is None and self.glitches is None:
            return x
        xm = x if self.sensors is None else self.sensors.measure(x)
        if self.glitches is not None:
            xm = self.glitches.corrupt(xm)
        self.rec["measured"][k] = xm
        return xm

    def exchange(
        self, k: int, msgs: np.ndarray, sent: np.ndarray, listening: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The network's sample k (:meth:`Network.exchange`), its attempts and deliveries
        recorded; returns what arrived, ``(receivers, arrivals)``."""
        attempted, delivered, receivers, arrivals = self.network.exchange(msgs, sent, listening)
        self.rec["attempted"][k], self.rec["delivered"][k] = attempted, delivered
        return receivers, arrivals

    def plant_inputs(self, k: int, present: list[int], hover: np.ndarray) -> dict:
        """The disturbed plant's arguments for sample k (``Plant.advance``: ``rotor``,
        ``accel``, ``rotor_tau``); empty for the paper's plant. An agent that just joined
        starts with its rotors at ``hover``."""
        if self.rotor is None:
            return {}
        fresh = np.asarray(present)[np.isnan(self.rotor[present, 0])]
        self.rotor[fresh] = hover  # joined hovering
        rotor = self.rotor[present]
        self.rec["rotor"][k, present] = rotor
        accel = np.zeros((len(present), 2))
        if self.wind is not None:
            self.rec["wind"][k] = self.wind.sample()
            accel = self.rec["wind"][k, present]
        return {"rotor": rotor, "accel": accel, "rotor_tau": self.realism.rotor_tau}

    def plant_moved(self, k: int, present: list[int], rotor: np.ndarray) -> None:
        """Keep the applied rotor inputs ``rotor`` (of the ``present`` agents) at ``t_{k+1}``
        after :meth:`plant_inputs`."""
        if self.rotor is not None:
            self.rotor[present] = rotor
            self.rec["rotor"][k + 1, present] = rotor

    def truncate(self, T: int) -> None:
        """Keep the first T samples (a run stopped early)."""
        self.rec = {
            name: a[:T] if isinstance(a, np.ndarray) and len(a) > T else a
            for name, a in self.rec.items()
        }
