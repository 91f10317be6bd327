"""The onboard agent's input checks, the Python twin of ``checks.h``: what a sensor or radio
hands an agent that is not finite or not physically possible is rejected before it reaches
the cell, the estimator or the QP, each kind with its own flag bit and counter."""

from __future__ import annotations

import numpy as np

#: The kinds of rejection, in the order of ``checks.h`` (``UAVMPC_CHECK_*``): the own inputs
#: of a sample, then a message's; a message is rejected for the first it fails.
CHECKS = (
    "time", "state", "outlier", "workspace", "altitude", "fault",
    "msg_field", "msg_id", "msg_own", "msg_future", "msg_old", "msg_duplicate",
)  # fmt: skip
#: The ``uavmpc_agent_output.flags`` bit of a kind of rejection (``UAVMPC_CHECK_BIT``)
CHECK_BITS = {name: 256 << k for k, name in enumerate(CHECKS)}
#: ``UAVMPC_CHECK_RANGE``, ``_SPEED``, ``_RATE`` [m, m/s, rad/s] and ``_CLOCK_SKEW`` [s]
CHECK_RANGE, CHECK_SPEED, CHECK_RATE, CLOCK_SKEW = 1e4, 50.0, 50.0, 0.05
#: The plausible bound of each component of the own state x y z phi theta psi v w
STATE_RANGE = np.array([CHECK_RANGE] * 3 + [np.pi / 2, np.pi / 2, np.pi] + [CHECK_SPEED] * 3
                       + [CHECK_RATE] * 3)  # fmt: skip
#: Message flags (``UAVMPC_MSG_*``)
MSG_MEMBER, MSG_LEAVING, MSG_JOINING, MSG_LEFT = 1, 2, 4, 8
#: The flags an agent sends in one of its modes (any other is rejected)
VALID_FLAGS = (0, MSG_MEMBER, MSG_MEMBER | MSG_LEAVING, MSG_JOINING, MSG_LEFT)


def state_plausible(x: np.ndarray) -> bool:
    """Whether the own measured state ``x`` (12, absolute) is finite and within the ranges
    (``uavmpc_check_state``)."""
    return bool(np.all(np.abs(x) <= STATE_RANGE))


def _within(a: np.ndarray, bound: float) -> np.ndarray:
    return np.all(np.abs(a) <= bound, axis=-1)


def message_checks(msgs: np.ndarray, receivers: np.ndarray, t: float, timeout: float,
                   max_agents: int) -> np.ndarray:  # fmt: skip
    """The kind of rejection (index into :data:`CHECKS`) of each message ``msgs`` arriving at
    ``receivers`` at time ``t``, -1 where it passes all but the duplicate check (which needs
    the table)."""
    ids = msgs["id"]
    fields_ok = (
        np.isin(msgs["flags"], VALID_FLAGS)
        & _within(msgs["position"], CHECK_RANGE)
        & _within(msgs["site"], CHECK_RANGE)
        & _within(msgs["exit_target"], CHECK_RANGE)
        & _within(msgs["velocity"], CHECK_SPEED)
        & ~np.isnan(msgs["stamp"])
        & np.isfinite(msgs["fault_time"])
    )
    failed = (  # in the order neighbours.c checks them
        ("msg_id", (ids < 0) | (ids >= max_agents)),
        ("msg_own", ids == receivers),
        ("msg_field", ~fields_ok),
        ("msg_future", msgs["stamp"] > t + CLOCK_SKEW),
        ("msg_old", ~(t - msgs["stamp"] <= timeout)),
    )
    kinds = np.full(len(msgs), -1)
    for name, bad in reversed(failed):  # the first failed check wins
        kinds[bad] = CHECKS.index(name)
    return kinds
