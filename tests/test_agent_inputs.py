"""The onboard agent's input contract (agent.h, checks.h, neighbours.h), one C agent called
as a flight computer calls it: every bad input is rejected with its own flag bit and
counter and never reaches the cell, the estimator or the QP; what stands in for it; the
neighbour table (an empty inbox, a silent neighbour, a stale one, nobody heard); the
config's zero fields. The message checks are also the Python agent's
(uavmpc.agent.checks, uavmpc.agent.neighbours), the independent reference here."""

from __future__ import annotations

import numpy as np
import pytest

from uavmpc.agent.checks import CHECK_BITS, CHECKS, MSG_JOINING, MSG_LEAVING, MSG_LEFT, MSG_MEMBER
from uavmpc.agent.measurement import HELD, NO_MEASUREMENT
from uavmpc.agent.neighbours import ALONE, NEIGHBOUR_LOST, NeighbourTables
from uavmpc.agent.onboard import layouts
from uavmpc.agent.settings import ControllerSettings, Fallback, Mode
from uavmpc.geometry import Workspace
from uavmpc.model import hover_state, rotor_effectiveness
from uavmpc.native import Address, call, load_library
from uavmpc.solvers import QpStatus

SQUARE = Workspace.square(20.0)
SKIPPED = QpStatus.SKIPPED


class Agent:
    """One onboard C agent: its workspace, config and one sample's input, message, output."""

    def __init__(self, design: str = "paper", **config) -> None:
        self.lib = lib = load_library(design=design)
        d = lib.dims
        self.t = layouts(d["max_faces"], d["nz"] - 4 * d["horizon"])
        size = lib.lib.uavmpc_agent_work_size()
        self._buf = np.zeros(size + 64, np.uint8)
        self.work = Address(self._buf.ctypes.data + (-self._buf.ctypes.data) % 64)
        self.config = np.zeros(1, self.t["config"])
        for name, value in config.items():
            self.config[name] = value
        self.status = call(lib, "agent_init", self.work, self.config)
        self.params = lib.design.params

    def sample(self, t, position=(0.0, 0.0), inbox=(), x=None, W=SQUARE, altitude=np.nan,
               fault=0, effectiveness=(1, 1, 1, 1), exit_target=(0, 0), m_W=None):  # fmt: skip
        """One sample: broadcast then step; returns (sent, message, output)."""
        if x is None:
            x = hover_state(np.asarray(position, float), self.params)
        self.x = np.ascontiguousarray(x, dtype=float)
        self.W = [np.ascontiguousarray(a, dtype=float) for a in (W.vertices, W.H, W.theta)]
        self.box = np.zeros(max(len(inbox), 1), self.t["message"])
        for k, m in enumerate(inbox):
            self.box[k] = m
        inp = np.zeros(1, self.t["input"])
        inp["t"], inp["x"], inp["m_W"] = t, self.x.ctypes.data, len(W.theta) if m_W is None else m_W
        inp["W_v"], inp["W_H"], inp["W_theta"] = (a.ctypes.data for a in self.W)
        inp["altitude"], inp["fault"] = altitude, fault
        inp["effectiveness"], inp["exit_target"] = effectiveness, exit_target
        inp["inbox"], inp["n"] = self.box.ctypes.data, len(inbox)
        msg, out = np.zeros(1, self.t["message"]), np.zeros(1, self.t["output"])
        sent = call(self.lib, "agent_broadcast", self.work, inp, msg)
        call(self.lib, "agent_step", self.work, inp, out)
        return sent, msg[0], out[0]


def message(sender: int, t: float, position, velocity=(0.0, 0.0), flags=MSG_MEMBER):
    m = np.zeros(1, layouts(16, 4)["message"])[0]
    m["id"], m["flags"], m["stamp"], m["position"], m["velocity"] = (
        sender,
        flags,
        t,
        position,
        velocity,
    )
    p = np.asarray(position, float)
    m["site"] = SQUARE.closest_point(p) if np.all(np.isfinite(p)) else p
    return m


def bounded(out, eta=(1, 1, 1, 1)) -> bool:
    bound = load_library().design.input_bound / np.asarray(eta)
    return bool(np.all(np.isfinite(out["u"])) and np.all(np.abs(out["u_tilde"]) <= bound + 1e-12))


# --- the config -------------------------------------------------------------------------------
def test_a_zero_config_is_valid_and_takes_the_documented_defaults() -> None:
    """``uavmpc_agent_config c = {0}``: agent 0 deploying, with the defaults of every field
    whose zero is not a value (agent.h): the neighbour timeout among them (2 s)."""
    agent = Agent()
    assert agent.status == 0
    agent.sample(0.0, (5, 5), [message(1, 0.0, (-5, -5))])
    _, _, out = agent.sample(2.0, (5, 5))
    assert out["neighbours"] == 1  # 2 s old: kept
    _, _, out = agent.sample(2.2, (5, 5))
    assert out["neighbours"] == 0 and out["flags"] & NEIGHBOUR_LOST


@pytest.mark.parametrize(
    "field, value",
    [("id", -1), ("id", 64), ("lam", np.nan), ("lam", 1.0), ("w", -1.0), ("kappa", np.inf),
     ("neighbour_timeout", -2.0), ("neighbour_timeout", np.nan), ("prediction_limit", np.inf),
     ("hold_time", -1.0), ("gate", -5.0), ("initial_mode", 2), ("max_iter", -3),
     ("time_budget_s", np.inf), ("avoidance", 7)],
)  # fmt: skip
def test_a_config_out_of_range_is_refused(field: str, value: float) -> None:
    assert Agent(**{field: value}).status == -1


# --- the messages -----------------------------------------------------------------------------
def _defects(t: float) -> dict[str, np.ndarray]:
    good = message(3, t, (5.0, 5.0))
    bad = {}
    for name, change in {
        "msg_id": {"id": 64},
        "msg_own": {"id": 0},
        "msg_field": {"position": (np.nan, 0.0)},
        "msg_future": {"stamp": t + 1.0},
        "msg_old": {"stamp": t - 5.0},
    }.items():
        m = good.copy()
        for k, v in change.items():
            m[k] = v
        bad[name] = m
    for k, (field, value) in enumerate(
        [("velocity", (np.inf, 0)), ("site", (1e30, 0)), ("flags", 16), ("flags", MSG_LEAVING),
         ("fault_time", np.nan), ("exit_target", (0, -np.inf)), ("stamp", np.nan)]
    ):  # fmt: skip
        m = good.copy()
        m[field] = value
        bad[f"msg_field {k}"] = m
    return {"good": good, **bad}


def test_every_kind_of_bad_message_is_rejected_with_its_bit_and_counter() -> None:
    """Sender 3's good message is kept; a bad id, the own id, a non-finite or huge field,
    flags no agent sends, a future or too old stamp, and a repeat are each rejected, flagged
    and counted, as the Python agent's checks reject them (the independent reference)."""
    agent = Agent()
    msgs = _defects(1.0)
    _, _, out = agent.sample(1.0, (-5, -5), list(msgs.values()) + [msgs["good"]])
    expected = {name.split()[0] for name in msgs if name != "good"} | {"msg_duplicate"}
    flagged = {name for name, bit in CHECK_BITS.items() if out["flags"] & bit}
    assert flagged == expected
    counts = dict(zip(CHECKS, out["rejections"].tolist(), strict=True))
    assert counts["msg_field"] == 8 and counts["msg_duplicate"] == 1
    assert all(counts[k] == 1 for k in ("msg_id", "msg_own", "msg_future", "msg_old"))
    assert out["neighbours"] == 1 and out["has_cell"]
    tables = NeighbourTables(1, ControllerSettings(), 64)
    arrived = np.concatenate([np.array(list(msgs.values())), msgs["good"][None]])
    kinds = tables.merge(1.0, np.zeros(len(arrived), int), arrived)
    py = dict.fromkeys(CHECKS, 0)
    for kind in kinds[kinds >= 0]:
        py[CHECKS[kind]] += 1
    assert py == counts


def test_a_repeated_sender_keeps_its_newest_message() -> None:
    """Two of sender 1's broadcasts arrive at once (a late one and this sample's): the newer
    one is kept; the older one arriving after it is not newer than what is kept."""
    agent = Agent()
    _, _, out = agent.sample(0.4, (5, 5), [message(1, 0.2, (-5, -5)), message(1, 0.4, (-4, -5))])
    assert out["flags"] == 0 and out["neighbours"] == 1
    _, _, out = agent.sample(0.6, (5, 5), [message(1, 0.2, (-9, 9))])
    assert out["flags"] & CHECK_BITS["msg_duplicate"]
    owners = out["cell_owner"][: out["nfaces"]]
    assert 1 in owners.tolist()  # the bisector with (-4, -5): sender 1 at its newest


# --- the neighbour table ----------------------------------------------------------------------
def _cell(out) -> set:
    return {tuple(np.round(v, 9)) for v in out["cell_vertices"][: out["nfaces"]]}


def test_an_empty_inbox_keeps_the_neighbours_and_their_cell() -> None:
    """A frame in which nothing arrived is no longer "alone in W": the agent keeps its
    neighbours (their last messages) and the same cell, not all of W."""
    agent = Agent()
    neighbours = [message(j, 0.0, p) for j, p in ((1, (-5, 5)), (2, (5, -5)), (3, (-5, -5)))]
    _, _, first = agent.sample(0.0, (5, 5), neighbours)
    _, _, empty = agent.sample(0.2, (5, 5), [])
    assert empty["neighbours"] == 3 and _cell(empty) == _cell(first)
    assert empty["nfaces"] == 4 and not empty["flags"]
    np.testing.assert_allclose(empty["center"], [5.0, 5.0], atol=1e-9)  # its quarter, not W's


def test_a_silent_neighbour_is_dropped_after_the_timeout_and_its_part_taken() -> None:
    agent = Agent(neighbour_timeout=1.0)
    agent.sample(0.0, (5, 0), [message(1, 0.0, (-5, 0))])
    _, _, kept = agent.sample(1.0, (5, 0), [])
    assert kept["neighbours"] == 1 and not kept["flags"] & NEIGHBOUR_LOST
    np.testing.assert_allclose(kept["center"], [5.0, 0.0], atol=1e-9)
    _, _, dropped = agent.sample(1.2, (5, 0), [])
    assert dropped["neighbours"] == 0 and dropped["flags"] & NEIGHBOUR_LOST
    assert dropped["flags"] & ALONE  # it heard someone, and nobody for the timeout


def test_an_agent_that_hears_nobody_for_the_timeout_holds_its_position() -> None:
    """Alone after hearing others: the target is where it was when it became alone, sample
    after sample (not W's center); one that never heard anybody takes all of W."""
    agent = Agent()
    agent.sample(0.0, (6, 4), [message(1, 0.0, (-5, 0))])
    targets = []
    for k, p in enumerate([(6, 4), (6.1, 4.1), (6.2, 4.3)]):
        _, _, out = agent.sample(2.2 + 0.2 * k, p, [])
        assert out["flags"] & ALONE
        targets.append(out["target"].copy())
    np.testing.assert_allclose(targets, [[6, 4]] * 3, atol=1e-12)
    _, _, lone = Agent().sample(0.0, (6, 4))
    assert not lone["flags"] & ALONE
    np.testing.assert_allclose(lone["target"], [0, 0], atol=1e-9)  # the center of W


def test_a_neighbour_heard_again_is_back_in_the_cell() -> None:
    agent = Agent(neighbour_timeout=0.4)
    agent.sample(0.0, (5, 0), [message(1, 0.0, (-5, 0))])
    _, _, gone = agent.sample(0.6, (5, 0), [])
    _, _, back = agent.sample(0.8, (5, 0), [message(1, 0.8, (-5, 0))])
    assert gone["neighbours"] == 0 and back["neighbours"] == 1
    assert not back["flags"] & ALONE and back["nfaces"] == 4


def _seen(agent: Agent, msg) -> np.ndarray:
    seen = np.full((64, 64, 2), np.nan)
    slot = np.zeros(1, np.intc)
    m = np.ascontiguousarray(msg[None])
    call(agent.lib, "agent_seen_batch", 1, agent.work, slot, m, 64, seen)
    return seen[0]


def test_the_flight_design_predicts_a_stale_neighbour_at_most_the_prediction_limit() -> None:
    agent = Agent("flight", prediction_limit=0.5)
    agent.sample(0.0, (5, 5), [message(1, 0.0, (-5, 0), velocity=(1.0, 0.0))])
    for t, x in ((0.2, -4.8), (0.4, -4.6), (0.6, -4.5), (1.0, -4.5)):
        _, msg, _ = agent.sample(t, (5, 5), [])
        np.testing.assert_allclose(_seen(agent, msg)[1], [x, 0.0], atol=1e-12, err_msg=str(t))
    paper = Agent()
    paper.sample(0.0, (5, 5), [message(1, 0.0, (-5, 0), velocity=(1.0, 0.0))])
    _, msg, _ = paper.sample(0.6, (5, 5), [])
    np.testing.assert_allclose(_seen(paper, msg)[1], [-5.0, 0.0], atol=1e-12)


# --- the own measurement ----------------------------------------------------------------------
def _deploying(design: str) -> tuple[Agent, list]:
    """An agent for five samples: the paper design moving 0.1 m a sample (it has no estimate
    to find that its speed says otherwise), the flight design hovering on its target (the
    center of W, alone in it: a measurement its estimate agrees with, without a plant)."""
    agent = Agent(design)
    step = 0.1 if design == "paper" else 0.0
    outs = [agent.sample(0.2 * k, (3.0 + step * k, 2.0) if step else (0, 0))[2] for k in range(5)]
    return agent, outs


def test_a_nan_in_the_paper_design_goes_on_with_its_plan_then_recovers() -> None:
    agent, outs = _deploying("paper")
    x = hover_state(np.array([3.5, 2.0]), agent.params)
    x[7] = np.nan
    sent, msg, held = agent.sample(1.0, x=x)
    assert held["flags"] & CHECK_BITS["state"] and held["flags"] & HELD
    assert held["qp_status"] == SKIPPED and held["fallback"] == Fallback.SHIFTED_PLAN
    assert sent and msg["stamp"] == pytest.approx(0.8)  # its last measurement, as it was
    np.testing.assert_allclose(msg["position"], [3.4, 2.0])
    assert bounded(held) and held["rejections"][CHECKS.index("state")] == 1
    _, _, back = agent.sample(1.2, (3.6, 2.0))
    assert back["qp_status"] == QpStatus.OPTIMAL and not back["flags"]


def test_a_nan_in_the_flight_design_is_predicted_through() -> None:
    agent, outs = _deploying("flight")
    assert not any(o["flags"] for o in outs)
    x = hover_state(np.zeros(2), agent.params)
    x[0] = np.nan
    _, msg, held = agent.sample(1.0, x=x)
    assert held["flags"] & HELD and held["qp_status"] == QpStatus.OPTIMAL
    assert msg["stamp"] == 1.0 and np.all(np.isfinite(msg["position"]))
    np.testing.assert_allclose(msg["position"], [0, 0], atol=1e-6)  # its estimate, now
    _, _, back = agent.sample(1.2, (0, 0))
    assert back["qp_status"] == QpStatus.OPTIMAL and not back["flags"]


@pytest.mark.parametrize("design", ["paper", "flight"])
def test_without_a_measurement_for_the_hold_time_it_hovers_then_takes_the_next(design) -> None:
    agent, _ = _deploying(design)
    x = hover_state(np.zeros(2), agent.params)
    x[3] = np.inf
    flags = [agent.sample(1.0 + 0.2 * k, x=x)[2] for k in range(4)]
    assert [bool(o["flags"] & HELD) for o in flags] == [True, True, True, False]
    last = flags[-1]
    assert last["flags"] & NO_MEASUREMENT and last["qp_status"] == SKIPPED
    assert last["fallback"] == Fallback.HOVER and not last["u_tilde"].any() and bounded(last)
    _, msg, back = agent.sample(1.8, (0.1, 0.0))
    assert back["qp_status"] == QpStatus.OPTIMAL and not back["flags"] & (HELD | NO_MEASUREMENT)
    np.testing.assert_allclose(msg["position"], [0.1, 0.0])  # (flight: the estimate restarted)


def test_the_flight_design_gates_an_outlier_but_not_for_longer_than_the_hold_time() -> None:
    """A 1 m jump of the measured x: rejected by the chi-square gate (predicted through);
    a jump that stays is believed once hold_time has passed (the estimate restarts)."""
    agent, _ = _deploying("flight")
    _, _, out = agent.sample(1.0, (1.0, 0.0))
    assert out["flags"] & CHECK_BITS["outlier"] and out["flags"] & HELD
    for k in range(1, 3):
        assert agent.sample(1.0 + 0.2 * k, (1.0, 0.0))[2]["flags"] & CHECK_BITS["outlier"]
    _, msg, out = agent.sample(1.8, (1.0, 0.0))
    assert not out["flags"] & (CHECK_BITS["outlier"] | HELD)
    np.testing.assert_allclose(msg["position"], [1.0, 0.0])
    assert out["rejections"][CHECKS.index("outlier")] == 3


def test_the_paper_design_has_no_gate() -> None:
    agent, _ = _deploying("paper")
    _, _, out = agent.sample(1.0, (4.5, 2.0))
    assert not out["flags"] and out["qp_status"] == QpStatus.OPTIMAL


# --- W, altitude, fault, time -----------------------------------------------------------------
class RawW:
    """A workspace's arrays as a flight computer might pass them, right or wrong."""

    def __init__(self, vertices, H, theta) -> None:
        self.vertices, self.H, self.theta = (
            np.asarray(a, dtype=float) for a in (vertices, H, theta)
        )


def test_a_bad_workspace_is_replaced_by_the_last_one_accepted() -> None:
    """Too few or too many edges, a NaN vertex, an edge off its row, rows that are not unit
    normals, a clockwise W: each rejected, the cell still the one of the last W accepted;
    without any W accepted yet, no cell and the position held."""
    agent = Agent()
    _, _, first = agent.sample(0.0, (5, 5))
    v, H, th = SQUARE.vertices, SQUARE.H, SQUARE.theta
    nan_v = v.copy()
    nan_v[2, 0] = np.nan
    off = th.copy()
    off[1] += 0.5
    bad = [
        (SQUARE, 2), (SQUARE, 9), (RawW(nan_v, H, th), None), (RawW(v, H, off), None),
        (RawW(v, 2 * H, 2 * th), None), (RawW(v[::-1], -H[::-1], th[::-1]), None),
    ]  # fmt: skip
    for k, (W, m) in enumerate(bad):
        _, _, out = agent.sample(0.2 * (k + 1), (5, 5), W=W, m_W=m)
        assert out["flags"] & CHECK_BITS["workspace"], k
        assert _cell(out) == _cell(first), k
    assert out["rejections"][CHECKS.index("workspace")] == len(bad)
    fresh = Agent()
    _, _, out = fresh.sample(0.0, (5, 5), W=RawW(nan_v, H, th))
    assert out["flags"] & CHECK_BITS["workspace"] and not out["has_cell"]
    np.testing.assert_allclose(out["target"], [5, 5])  # no W yet: it holds its position
    assert bounded(out)


def test_an_altitude_a_fault_or_a_clock_gone_wrong_is_rejected() -> None:
    agent = Agent()
    agent.sample(0.0, (5, 5), altitude=1.5)
    _, _, out = agent.sample(0.2, (5, 5), altitude=np.inf)
    assert out["flags"] & CHECK_BITS["altitude"] and bounded(out)
    _, _, out = agent.sample(0.4, (5, 5), fault=1, effectiveness=(0.5, 1, 1, 1.5))
    assert out["flags"] & CHECK_BITS["fault"] and out["mode"] == Mode.DEPLOY
    _, _, out = agent.sample(0.6, (5, 5), fault=7)
    assert out["flags"] & CHECK_BITS["fault"] and out["mode"] == Mode.DEPLOY
    for eta in (5e-324, 1e-41, 0.0099):  # subnormal or below MIN_EFFECTIVENESS: hover overflows
        _, _, out = agent.sample(0.6, (5, 5), fault=1, effectiveness=(1, eta, 1, 1))
        assert out["flags"] & CHECK_BITS["fault"] and out["mode"] == Mode.DEPLOY, eta
    with pytest.raises(ValueError, match=r"\[0.01, 1\]"):
        rotor_effectiveness((1, 0.0099, 1, 1))
    _, msg, out = agent.sample(0.1, (5, 5))  # the clock went back: taken as 0.6 + Ts
    assert out["flags"] & CHECK_BITS["time"] and msg["stamp"] == pytest.approx(0.8)
    _, msg, out = agent.sample(np.nan, (5, 5))
    assert out["flags"] & CHECK_BITS["time"] and msg["stamp"] == pytest.approx(1.0)
    _, msg, out = agent.sample(3.4e106, (5, 5))  # finite, but t + Ts would equal t
    assert out["flags"] & CHECK_BITS["time"] and msg["stamp"] == pytest.approx(1.2)


def test_before_any_measurement_there_is_nothing_to_send() -> None:
    agent = Agent()
    x = np.full(12, np.nan)
    sent, msg, out = agent.sample(0.0, x=x)
    assert sent == 0 and msg["stamp"] == -np.inf
    assert out["qp_status"] == SKIPPED and out["fallback"] == Fallback.HOVER and bounded(out)
    receiver = Agent(id=1)
    _, _, got = receiver.sample(0.0, (5, 5), [msg])
    assert got["flags"] & CHECK_BITS["msg_old"] and got["neighbours"] == 0


GARBAGE = {
    "x nan": {"x": np.full(12, np.nan)},
    "x huge": {"x": np.full(12, 1e30)},
    "W nan": {"m_W": 0},
    "altitude": {"altitude": -np.inf},
    "fault": {"fault": 1, "effectiveness": (np.nan, 1, 1, 1)},
    "time": {"t": np.inf},
    "inbox": {"inbox": [message(5, 1e9, (np.nan, 1e300), flags=MSG_JOINING | MSG_LEFT)] * 3},
}


@pytest.mark.parametrize("kind", GARBAGE)
@pytest.mark.parametrize("design", ["paper", "flight"])
def test_no_single_bad_sample_makes_a_command_non_finite_or_leave_its_bounds(kind, design):
    """A deploying agent with two neighbours gets one sample of garbage: every command of
    that sample and the ten after is finite and within its bounds, and it is back on its
    target (within 2 cm of where the undisturbed agent is) by then."""
    runs = []
    for bad in (False, True):
        agent = Agent(design)
        for k in range(16):
            t, p = 0.2 * k, (2.0 + 0.05 * k, -1.0)
            neighbours = [message(1, t, (-6, 5)), message(2, t, (6, 6), flags=MSG_MEMBER)]
            args = {"position": p, "inbox": neighbours}
            if bad and k == 5:
                args |= GARBAGE[kind]
                args["t"] = args.get("t", t)
            _, _, out = agent.sample(args.pop("t", t), **args)
            assert bounded(out), (kind, k)
        runs.append(out["target"].copy())
    np.testing.assert_allclose(runs[1], runs[0], atol=0.02)
