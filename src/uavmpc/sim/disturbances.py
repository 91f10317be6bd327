"""The realism models of a simulation (``uavmpc.realism`` lists the options and what each
does): the sensors, the network and the wind, with their own random streams, and
:class:`Disturbances`, what one run holds of them and records.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from uavmpc.model import NU, NX
from uavmpc.realism import Realism

#: The random streams, one per model: ``default_rng([seed, STREAMS[model]])``.
STREAMS = {"sensors": 1, "network": 2, "wind": 3}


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
    """What every agent last received from every other one (module docstring).

    Parameters
    ----------
    n : int
        Number of agents of the scenario.
    delay_steps : int
        Samples between a broadcast and its arrival.
    packet_loss : float
        Probability that one receiver misses one broadcast.
    seed : int
        The scenario's seed.

    Attributes
    ----------
    known : (n, n) bool array
        ``known[r, s]``: receiver r got at least one broadcast from s.
    position, velocity : (n, n, 2) arrays
        Last position and velocity r received from s (NaN if none).
    stamp : (n, n) array
        When s sent that broadcast [s] (its time stamp).
    member : (n, n) bool array
        Whether s was in the tessellation when it sent that broadcast.
    """

    def __init__(self, n: int, delay_steps: int, packet_loss: float, seed: int) -> None:
        self.n, self.delay_steps, self.packet_loss = n, delay_steps, packet_loss
        self.rng = np.random.default_rng([seed, STREAMS["network"]])
        self.known = np.zeros((n, n), dtype=bool)
        self.position = np.full((n, n, 2), np.nan)
        self.velocity = np.full((n, n, 2), np.nan)
        self.stamp = np.full((n, n), np.nan)
        self.member = np.zeros((n, n), dtype=bool)
        self._in_flight: deque[tuple[np.ndarray, ...]] = deque()

    def exchange(
        self,
        positions: np.ndarray,
        member: np.ndarray,
        sent: np.ndarray,
        listening: np.ndarray,
        velocities: np.ndarray | None = None,
        time: float = np.nan,
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sample: send this sample's broadcasts, deliver those sent ``delay_steps`` ago.

        Parameters
        ----------
        positions : (n, 2) array
            What each agent broadcasts, with its ``velocities`` (n, 2) and the ``time``.
        member : (n,) bool array
            Whether each sender is in the tessellation.
        sent : (n,) bool array
            Which agents broadcast (the present ones).
        listening : (n,) bool array
            Which agents receive (the present ones).

        Returns
        -------
        attempted, delivered : (n, n) bool arrays
            ``[r, s]``: a broadcast of s reached r's antenna / was received (not lost).
        """
        n = self.n
        v = np.full_like(positions, np.nan) if velocities is None else velocities
        self._in_flight.append((positions.copy(), v.copy(), time, member.copy(), sent.copy()))
        lost = self.rng.random((n, n)) < self.packet_loss  # drawn at every sample
        attempted = np.zeros((n, n), dtype=bool)
        if len(self._in_flight) <= self.delay_steps:
            return attempted, attempted.copy()
        pos, vel, when, mem, snt = self._in_flight.popleft()
        attempted = listening[:, None] & snt[None, :] & ~np.eye(n, dtype=bool)
        delivered = attempted & ~lost
        self.position = np.where(delivered[..., None], pos[None], self.position)
        self.velocity = np.where(delivered[..., None], vel[None], self.velocity)
        self.stamp = np.where(delivered, when, self.stamp)
        self.member = np.where(delivered, mem[None], self.member)
        self.known |= delivered
        return attempted, delivered

    def predicted(self, receiver: int, senders: np.ndarray, now: float) -> np.ndarray:
        """Where ``receiver`` takes ``senders`` to be at ``now``: each last broadcast moved
        on at its velocity for its age (the flight design's stale-information rule)."""
        age = now - self.stamp[receiver, senders]
        return self.position[receiver, senders] + self.velocity[receiver, senders] * age[:, None]

    def neighbours(self, receiver: int) -> np.ndarray:
        """Agents ``receiver`` believes to be in the tessellation (sorted)."""
        return np.flatnonzero(self.known[receiver] & self.member[receiver])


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
            self.network = Network(n, r.delay_steps(Ts), r.packet_loss, seed)
        self.wind = Wind(r, n, Ts, seed) if r.wind else None
        self.rotor = np.full((n, NU), np.nan) if r.disturbed_plant else None
        shapes = {
            "measured": ((T, n, NX), self.sensors),
            "rotor": ((T, n, NU), self.rotor),
            "wind": ((T, n, 2), self.wind),
            "seen": ((T, n, n, 2), self.network),
        }
        self.rec = {k: np.full(s, np.nan) for k, (s, on) in shapes.items() if on is not None}
        if self.network is not None:
            self.rec |= {k: np.zeros((T, n, n), bool) for k in ("attempted", "delivered")}

    def measure(self, k: int, x: np.ndarray) -> np.ndarray:
        """What every agent measures at sample k: ``x`` itself without sensor noise."""
        if self.sensors is None:
            return x
        xm = self.sensors.measure(x)
        self.rec["measured"][k] = xm
        return xm

    def exchange(self, k: int, xm, member, present, now: float) -> None:
        """Every present agent broadcasts its measured position (and whether it is a
        ``member`` of the tessellation); the network delivers what it delivers."""
        self.rec["attempted"][k], self.rec["delivered"][k] = self.network.exchange(
            xm[:, :2], member, present, present, xm[:, 6:8], now
        )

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
