"""The frame-fault bus wrapper (faults/__init__.py): each fault does exactly what its spec says,
deterministically, at its exact time boundaries, and the dbc receivers react as documented.

Oracles: the spec definitions in faults/__init__.py's docstring (counted by hand on a fixed frame
sequence), the binomial distribution for random rates (4-sigma bounds), and the receiver
rules of dbc/receivers.py (counter delta, CRC) for the reactions.
"""

from __future__ import annotations

import math

import can
import pytest
from robust_helpers import FakeClock, bus_pair, drain

import dbc
import faults
from dbc.codec import frame_from_raw, spec_by_name

IMU = spec_by_name("IMU_Accel").frame_id
RATE = spec_by_name("IMU_Rate").frame_id


def imu(counter: int, ax: int = 100) -> can.Message:
    return frame_from_raw("IMU_Accel", {"Ax": ax, "Ay": 0, "Az": 0}, counter)


def rate_frame(counter: int) -> can.Message:
    return frame_from_raw("IMU_Rate", {"YawRate": 1, "RollRate": 0, "PitchRate": 0}, counter)


def frames(specs: list[str], role: str) -> tuple[faults.FrameFault, ...]:
    """The frame faults one process applies, from the run's fault plan."""
    return faults.FaultPlan.parse(specs).frames_for(role)


def overruns(specs: list[str]) -> tuple[faults.OverrunFault, ...]:
    return faults.FaultPlan.parse(specs).overruns


def wrapped(specs: list[str], role: str = "ecu", seed: int = 0):
    """(clock, sender bus, wrapped receiver bus)."""
    clock = FakeClock()
    tx, rx = bus_pair()
    return clock, tx, faults.wrap_bus(rx, frames(specs, role), clock=clock, seed=seed, t0_s=0.0)


def stream(specs: list[str], n: int, seed: int = 0, period_s: float = 0.01,
           make=imu) -> list[list[can.Message]]:
    """Send n frames one per period; what arrives in each period."""
    clock, tx, rx = wrapped(specs, seed=seed)
    got = []
    for k in range(n):
        clock.t = k * period_s
        tx.send(make(k % 15))
        got.append(drain(rx))
    tx.shutdown()
    rx.shutdown()
    return got


def test_no_fault_for_role_returns_bus_unwrapped() -> None:
    tx, rx = bus_pair()
    assert faults.wrap_bus(rx, frames(["cmd-drop:0.5", "kill-ecu:1"], "ecu")) is rx
    assert isinstance(faults.wrap_bus(rx, frames(["cmd-drop:0.5"], "plant")), faults.FaultyBus)
    tx.shutdown()
    rx.shutdown()


@pytest.mark.parametrize("rate", [0.0, 0.1, 0.5, 1.0])
def test_drop_rate_is_binomial_and_deterministic(rate: float) -> None:
    n = 2000
    a = [len(x) for x in stream([f"sensor-drop:{rate}"], n, seed=3)]
    b = [len(x) for x in stream([f"sensor-drop:{rate}"], n, seed=3)]
    assert a == b  # same seed, same pattern
    lost = a.count(0)
    sigma = math.sqrt(n * rate * (1 - rate))
    assert abs(lost - n * rate) <= 4 * sigma + 1e-9
    if 0 < rate < 1:
        c = [len(x) for x in stream([f"sensor-drop:{rate}"], n, seed=4)]
        assert c != a  # another seed, another pattern


def test_burst_loses_exactly_the_window() -> None:
    """burst:0.05:30 with frames every 10 ms: frames at 50, 60, 70 ms lost; 40 and 80 kept."""
    got = stream(["sensor-burst:0.05:30"], 12)
    lost = [k for k, g in enumerate(got) if not g]
    assert lost == [5, 6, 7]


def test_burst_reaction_stale_then_resync() -> None:
    """A burst longer than the timeout makes the message stale (counted once); after it the
    first frame only sets the counter reference, the next in sequence is accepted."""
    clock, tx, rx = wrapped(["sensor-burst:0.02:60"])
    recv = dbc.SensorReceiver(clock=clock)
    results = []
    for k in range(12):
        clock.t = k * 0.01
        tx.send(imu(k % 15))
        for m in drain(rx):
            results.append((k, recv.feed(m)))
    assert [k for k, _ in results] == [0, 1, 8, 9, 10, 11]
    # start-up and the counter jump 1 -> 8 after the silence: each only a reference
    assert [r.reason for _, r in results] == ["resync", None, "resync", None, None, None]
    assert recv.rejects == {"resync": 2, "stale": 1}


def test_delay_releases_at_exact_time() -> None:
    """Delay counts from when the wrapper first sees the frame (here: a recv at t = 0)."""
    clock, tx, rx = wrapped(["sensor-delay:5"])
    tx.send(imu(0))
    assert rx.recv(timeout=0.0) is None
    clock.t = 0.004
    assert rx.recv(timeout=0.0) is None
    clock.t = 0.005
    m = rx.recv(timeout=0.0)
    assert m is not None and bytes(m.data) == bytes(imu(0).data)
    assert rx.recv(timeout=0.0) is None


def test_delay_blocking_recv_wakes_for_a_delayed_frame() -> None:
    """With the real clock a blocking recv returns the delayed frame after the delay."""
    import time

    tx, rx0 = bus_pair()
    rx = faults.wrap_bus(rx0, frames(["sensor-delay:20"], "ecu"))
    t0 = time.monotonic()
    tx.send(imu(0))
    m = rx.recv(timeout=1.0)
    dt = time.monotonic() - t0
    assert m is not None and 0.019 <= dt < 0.5
    tx.shutdown()
    rx.shutdown()


def test_dup_delivers_twice_and_receiver_rejects_repeat() -> None:
    clock, tx, rx = wrapped(["sensor-dup:1.0"])
    recv = dbc.SensorReceiver(clock=clock)
    tx.send(imu(0))
    tx.send(imu(1))
    got = drain(rx)
    assert len(got) == 4 and bytes(got[2].data) == bytes(got[3].data)
    assert [recv.feed(m) for m in got] == [(False, "resync"), (False, "counter"), (True, None),
                                           (False, "counter")]


def test_replay_adds_frame_at_least_age_old() -> None:
    """replay:1:50 at 10 ms: from the 6th frame on each frame k is followed by frame k-5."""
    got = stream(["sensor-replay:1.0:50"], 10)
    assert [len(g) for g in got] == [1] * 5 + [2] * 5
    for k in range(5, 10):
        assert bytes(got[k][1].data) == bytes(imu((k - 5) % 15).data)


def model_receiver(frames: list[tuple[float, int]], timeout_s: float) -> list[bool]:
    """Independent model of the documented counter rules (dbc/receivers.py docstring): accept
    a forward step 1..MAX_COUNTER_DELTA from the reference; reject a repeat or a jump
    (reference kept); when the reference is older than
    the timeout (or at start) the frame only sets it (resync)."""
    ref = t_ref = None
    out = []
    for t, c in frames:
        if t_ref is None or t - t_ref > timeout_s:
            ref, t_ref = c, t
            out.append(False)
            continue
        d = (c - ref) % 15
        if d == 0 or d > dbc.MAX_COUNTER_DELTA:
            out.append(False)
            continue
        ref, t_ref = c, t
        out.append(True)
    return out


def test_replay_reaction_matches_counter_rules() -> None:
    """A replayed frame is rejected and moves nothing, so every real frame after the
    start-up resync is accepted; the decisions match the rule model frame by frame."""
    clock, tx, rx = wrapped(["sensor-replay:0.3:50"], seed=2)
    recv = dbc.SensorReceiver(clock=clock)
    seen, decisions = [], []
    for k in range(300):
        clock.t = k * 0.01
        tx.send(imu(k % 15))
        for m in drain(rx):
            seen.append((clock.t, m.data[1] & 0x0F))
            decisions.append(recv.feed(m).accepted)
    replays = rx.stats["sensor-replay:0.3:50"]
    assert 50 < replays < 130 and len(seen) == 300 + replays
    assert decisions == model_receiver(seen, spec_by_name("IMU_Accel").timeout_s)
    assert recv.rejects["counter"] == replays
    assert recv.accepted == 300 - 1


def test_stuck_counter_has_valid_crc_and_is_rejected_as_counter() -> None:
    """stuck:2/64:40 with a frame every 1/64 s (exact binary times): frames 2, 3, 4 carry
    counter 2. Frame 3 is a repeat; frame 4 comes 31.25 ms after the reference (> 30 ms
    timeout), so it only sets the reference again; frame 5 is then a jump (rejected, the
    reference stays), frame 6 comes one timeout after the reference and resyncs, frame 7
    is in sequence. A stuck counter is never accepted."""
    clock, tx, rx = wrapped(["sensor-stuck:0.03125:40"])
    recv = dbc.SensorReceiver(clock=clock)
    res = []
    for k in range(8):
        clock.t = k / 64
        tx.send(imu(k))
        for m in drain(rx):
            res.append((m.data[1] & 0x0F, recv.feed(m)))
    assert [c for c, _ in res] == [0, 1, 2, 2, 2, 5, 6, 7]
    assert [r.reason for _, r in res] == ["resync", None, None, "counter", "resync", "counter",
                                          "resync", None]


@pytest.mark.parametrize("kind", ["corrupt", "crc"])
def test_corruption_always_caught_by_crc(kind: str) -> None:
    """CRC-8 detects every single-bit error and every changed CRC byte."""
    clock, tx, rx = wrapped([f"sensor-{kind}:1.0"], seed=11)
    recv = dbc.SensorReceiver(clock=clock)
    for k in range(300):
        clock.t = k * 0.01
        tx.send(imu(k % 15, ax=k))
        for m in drain(rx):
            assert bytes(m.data) != bytes(imu(k % 15, ax=k).data)
            assert recv.feed(m) == (False, "crc")
    assert recv.accepted == 0


def test_selector_limits_fault_to_named_ids() -> None:
    _clock, tx, rx = wrapped(["sensor-drop:1.0@IMU_Rate"])
    tx.send(imu(0))
    tx.send(rate_frame(0))
    got = drain(rx)
    assert [m.arbitration_id for m in got] == [IMU]


def test_tx_side_fault_applies_on_send() -> None:
    """cmd-*@tx is the ECU's: applied on its send, the wire never sees the frame."""
    clock = FakeClock()
    a, b = bus_pair()
    ecu_bus = faults.wrap_bus(a, frames(["cmd-drop:1.0@tx"], "ecu"), clock=clock)
    cmd = dbc.CommandEncoder().encode(dbc.Commands())
    for m in cmd:
        ecu_bus.send(m)
    ecu_bus.send(imu(0))  # not a command: passes
    assert [m.arbitration_id for m in drain(b)] == [IMU]
    assert ecu_bus.stats == {"cmd-drop:1.0@tx": 4}
    a.shutdown()
    b.shutdown()


def test_tx_delay_flushed_on_later_call() -> None:
    clock = FakeClock()
    a, b = bus_pair()
    plant_bus = faults.wrap_bus(a, frames(["sensor-delay:3@tx"], "plant"), clock=clock)
    plant_bus.send(imu(0))
    assert drain(b) == []
    clock.t = 0.003
    assert plant_bus.recv(timeout=0.0) is None  # the call flushes the due frame
    assert len(drain(b)) == 1
    plant_bus.shutdown()
    b.shutdown()


HOSTILE = [
    can.Message(arbitration_id=IMU, data=b"", is_extended_id=False),
    can.Message(arbitration_id=IMU, data=b"\x01", is_extended_id=False),
    can.Message(arbitration_id=IMU, is_extended_id=False, is_remote_frame=True),
    can.Message(arbitration_id=IMU, is_extended_id=True, data=b"12345678"),
    can.Message(is_error_frame=True),
    can.Message(arbitration_id=0x7FF, data=b"\xff" * 8, is_extended_id=False),
]


@pytest.mark.parametrize("spec", ["sensor-drop:0.5", "sensor-burst:0:1000", "sensor-delay:1:5",
                                  "sensor-dup:1", "sensor-replay:1:0", "sensor-stuck:0:1000",
                                  "sensor-corrupt:1", "sensor-crc:1"])
def test_hostile_frames_never_raise(spec: str) -> None:
    clock, tx, rx = wrapped([spec])
    for k in range(20):
        clock.t = k * 0.001
        for m in HOSTILE:
            tx.send(m)
        drain(rx)
    assert "error" not in rx.stats


def test_internal_error_passes_frame_through() -> None:
    _clock, tx, rx = wrapped(["sensor-drop:1.0"])

    def boom(*_a):
        raise RuntimeError("bug")

    rx._rx.apply = boom  # type: ignore[method-assign]
    tx.send(imu(0))
    got = drain(rx)
    assert len(got) == 1 and rx.stats["error"] == 1


def test_shutdown_closes_inner_bus() -> None:
    _clock, tx, rx = wrapped(["sensor-drop:0.1"])
    rx.shutdown()
    assert rx.inner._is_shutdown
    rx.shutdown()  # idempotent
    tx.shutdown()


@pytest.mark.parametrize("spec", ["sensor-drop", "sensor-drop:2", "sensor-drop:-1", "sensor-x:1",
                                  "bogus-drop:1", "sensor-burst:1", "sensor-drop:0.1@Nope",
                                  "sensor-drop:0.1@TorqueCmd_F", "sensor-drop:nan",
                                  "kill-ecu", "kill-plant:x", "overrun:1", "overrun-random:2:5",
                                  "foreign-crc:0", "foreign-bogus:10", "sensor-delay:1:2:3",
                                  "overrun:1:nan", "overrun:nan:5", "overrun:1:5:inf",
                                  "overrun:1:5:2.5", "overrun-random:nan:5", "kill-ecu:inf",
                                  "kill-ecu:-1", "kill-ecu:nan", "kill-bogus:1",
                                  "foreign-crc:nan", "foreign-crc:x"])
def test_malformed_specs_raise_value_error(spec: str) -> None:
    with pytest.raises(ValueError):
        faults.FaultPlan.parse([spec])


def test_one_kill_per_process() -> None:
    with pytest.raises(ValueError, match="one kill"):
        faults.FaultPlan.parse(["kill-ecu:1", "kill-ecu:2"])
    plan = faults.FaultPlan.parse(["kill-ecu:1", "kill-plant:2"])
    assert (plan.kill_time("ecu"), plan.kill_time("plant")) == (1.0, 2.0)
    assert faults.FaultPlan.parse([]).kill_time("ecu") == math.inf


def test_plan_routes_each_class() -> None:
    specs = ["sensor-drop:0.1", "cmd-corrupt:0.2", "cmd-crc:0.1@tx", "sensor-dup:0.1@tx",
             "foreign-crc:100", "kill-ecu:2", "overrun:1:20:3", "overrun-random:0.1:15",
             "status-drop:1@tx"]
    plan = faults.FaultPlan.parse(specs, seed=7)
    assert [f.spec for f in plan.ecu_frames] == ["sensor-drop:0.1", "cmd-crc:0.1@tx",
                                                "status-drop:1@tx"]
    assert [f.spec for f in plan.plant_frames] == ["cmd-corrupt:0.2", "sensor-dup:0.1@tx"]
    assert [f.spec for f in plan.foreign] == ["foreign-crc:100"]
    assert [(k.process, k.t_s) for k in plan.kills] == [("ecu", 2.0)]
    assert [o.spec for o in plan.overruns] == ["overrun:1:20:3", "overrun-random:0.1:15"]
    assert plan.seed == 7
    # each process is handed its own frame faults; the ECU also its overruns
    assert plan.process_specs("ecu") == ["sensor-drop:0.1", "cmd-crc:0.1@tx",
                                         "status-drop:1@tx", "overrun:1:20:3",
                                         "overrun-random:0.1:15"]
    assert plan.process_specs("plant") == ["cmd-corrupt:0.2", "sensor-dup:0.1@tx"]
    with pytest.raises(ValueError):
        plan.frames_for("sil")


def test_overrun_hook_window_boundaries() -> None:
    """overrun:1.0:20:3 delays exactly the releases at 1.00, 1.01, 1.02 s by 20 ms."""
    hook = faults.overrun_hook(overruns(["overrun:1.0:20:3", "sensor-drop:0.1"]))
    assert hook is not None
    times = [round(0.97 + 0.01 * i, 2) for i in range(8)]
    assert [hook(i, t) for i, t in enumerate(times)] == [0, 0, 0, 0.02, 0.02, 0.02, 0, 0]
    assert faults.overrun_hook(overruns(["sensor-drop:0.1"])) is None


def test_overrun_random_is_deterministic_and_at_rate() -> None:
    h1 = faults.overrun_hook(overruns(["overrun-random:0.2:15"]), seed=5)
    h2 = faults.overrun_hook(overruns(["overrun-random:0.2:15"]), seed=5)
    assert h1 is not None and h2 is not None
    a = [h1(i, i * 0.01) for i in range(2000)]
    assert a == [h2(i, i * 0.01) for i in range(2000)]
    assert set(a) == {0.0, 0.015}
    hits = sum(1 for v in a if v)
    assert abs(hits - 400) <= 4 * math.sqrt(2000 * 0.2 * 0.8)
