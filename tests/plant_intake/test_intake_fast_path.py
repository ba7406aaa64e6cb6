"""The actuator intake's one-pass ``feed`` equals ``feed_reference`` frame for frame.

Oracle: ``CommandIntake.feed_reference`` (the receiver's ``feed`` with the raw-unit limits
as its veto, the readable path). Two intakes on one clock get the same frames: random
walks near and beyond the limits, every E2E failure kind (CRC, counter 15, repeats,
jumps, wrong length or DLC, remote, error and extended frames, unknown and status IDs,
out-of-DBC-range values), odd data types, and time gaps across the receive timeout
(resync, stale counting) and the command timeout. After every frame the verdict and the
whole state (demands, rate references, counters, reject and violation counts, every
receive slot) must be equal.
"""

from __future__ import annotations

import can
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dbc import limits
from dbc.codec import command_specs, frame_from_raw
from plant.intake import CommandIntake

SPECS = command_specs()
KINDS = ("genuine", "genuine", "genuine", "over_magnitude", "over_rate", "dbc_range", "crc",
         "counter15", "length", "dlc", "remote", "error", "extended", "unknown", "status",
         "bytes", "list", "memoryview")


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _state(intake: CommandIntake) -> tuple:
    rx = intake.receiver
    slots = tuple((s.counter, s.t_ref, s.t_last, s.values, s.stale_counted)
                  for s in rx._slot_list)
    return (intake.torque_nm.tolist(), intake.steer_rad.tolist(), dict(intake._last_raw),
            dict(intake._last_t), dict(intake.limit_violations), intake.commands_applied,
            intake.last_valid_s, intake.failsafe, dict(rx.rejects), rx.accepted, rx.ignored,
            slots)


def _frame(draw, kind: str, last: dict[int, tuple[int, int]], counters: dict[int, int]):
    spec = draw(st.sampled_from(SPECS))
    names = [s.name for s in spec.signals]
    max_raw, rate_raw = limits.COMMAND_SIGNAL_LIMITS[names[0]]
    prev = last.get(spec.frame_id, (0, 0))
    step = st.integers(-2 * rate_raw - 2, 2 * rate_raw + 2)
    values = [int(np.clip(p + draw(step), -max_raw, max_raw)) for p in prev]
    if kind == "over_magnitude":
        values[draw(st.integers(0, 1))] = draw(st.sampled_from([max_raw + 1, -max_raw - 1]))
    elif kind == "over_rate":
        i = draw(st.integers(0, 1))
        values[i] = prev[i] + draw(st.sampled_from([1, -1])) * (rate_raw * draw(st.integers(1, 3))
                                                                 + draw(st.integers(0, 1)))
        # a frame can carry only what its signal's bits hold (over-rate steps from an
        # over-limit last value would otherwise leave the 16-bit range)
        bits = spec.signals[i].length
        values[i] = int(np.clip(values[i], -(1 << (bits - 1)), (1 << (bits - 1)) - 1))
    elif kind == "dbc_range":
        values[draw(st.integers(0, 1))] = draw(st.sampled_from(
            [spec.signals[0].raw_max + 1, spec.signals[0].raw_min - 1]))
    counter = (counters.get(spec.frame_id, 0) + draw(st.sampled_from([1, 1, 1, 2, 0, 3, 7])))
    counter %= 15
    msg = frame_from_raw(spec.name, dict(zip(names, values, strict=True)), counter)
    if kind in ("genuine", "over_rate", "over_magnitude"):
        counters[spec.frame_id] = counter
        last[spec.frame_id] = (values[0], values[1])
    if kind == "crc":
        msg.data[draw(st.integers(0, spec.length - 1))] ^= draw(st.integers(1, 255))
    elif kind == "counter15":
        msg.data[1] |= 0x0F
    elif kind == "length":
        msg.data = msg.data[:-1]
        msg.dlc -= 1
    elif kind == "dlc":
        msg.dlc = 8
    elif kind == "remote":
        msg.is_remote_frame = True
    elif kind == "error":
        msg.is_error_frame = True
    elif kind == "extended":
        msg.is_extended_id = True
    elif kind == "unknown":
        msg.arbitration_id = 0x1F0
    elif kind == "status":
        msg.arbitration_id = 0x200
    elif kind == "bytes":
        msg.data = bytes(msg.data)
    elif kind == "list":
        msg.data = list(msg.data)  # type: ignore[assignment]
    elif kind == "memoryview":
        msg.data = memoryview(bytes(msg.data))  # type: ignore[assignment]
    return msg


def _copy(msg: can.Message) -> can.Message:
    out = can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                      is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame,
                      dlc=msg.dlc, check=False)
    out.data = msg.data if not isinstance(msg.data, bytearray) else bytearray(msg.data)
    return out


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_feed_equals_feed_reference_frame_for_frame(data) -> None:
    clock = Clock()
    fast, ref = CommandIntake(clock=clock), CommandIntake(clock=clock)
    last: dict[int, tuple[int, int]] = {}
    counters: dict[int, int] = {}
    for _ in range(data.draw(st.integers(1, 80), label="frames")):
        clock.t += data.draw(st.sampled_from([0.0, 0.0001, 0.0025, 0.005, 0.01, 0.01, 0.01,
                                              0.02, 0.03, 0.0301, 0.045, 0.06, 0.2]))
        kind = data.draw(st.sampled_from(KINDS))
        msg = _frame(data.draw, kind, last, counters)
        assert fast.feed(_copy(msg)) == ref.feed_reference(_copy(msg)), kind
        assert _state(fast) == _state(ref), kind
        if data.draw(st.booleans()):
            np.testing.assert_array_equal(fast.demands(lambda: np.ones(4), 0.002)[0],
                                          ref.demands(lambda: np.ones(4), 0.002)[0])
    for spec in SPECS:
        assert fast.receiver.raw_values(spec.name) == ref.receiver.raw_values(spec.name)


def test_steady_genuine_stream_takes_the_one_pass_path() -> None:
    """A genuine 10 ms stream after the resync is accepted without the reference path."""
    clock = Clock()
    intake = CommandIntake(clock=clock)
    calls = []
    reference = intake.feed_reference

    def counted(msg, now=None):
        calls.append(msg)
        return reference(msg, now)

    intake.feed_reference = counted  # type: ignore[method-assign]
    for k in range(50):
        clock.t = k * limits.CONTROL_PERIOD_S
        intake.feed(frame_from_raw("TorqueCmd_F", {"TrqDem_FL": 10 * k, "TrqDem_FR": -k}, k))
    assert len(calls) == 1  # the start-up resync
    assert intake.commands_applied == 49
    assert intake.torque_nm[0] == 49.0 and intake.torque_nm[1] == -4.9


@settings(max_examples=120, deadline=None)
@given(data=st.data())
def test_feed_all_equals_feed_frame_by_frame(data) -> None:
    """Bursts of 0-7 frames of every kind, the clock moving between bursts: ``feed_all``
    leaves the state ``feed`` of each frame leaves, and counts the frames it applied."""
    clock = Clock()
    burst, one = CommandIntake(clock=clock), CommandIntake(clock=clock)
    last: dict[int, tuple[int, int]] = {}
    counters: dict[int, int] = {}
    for _ in range(data.draw(st.integers(1, 30), label="bursts")):
        clock.t += data.draw(st.sampled_from([0.0, 0.005, 0.01, 0.01, 0.02, 0.06]))
        msgs = []
        for _ in range(data.draw(st.integers(0, 7))):
            try:
                msgs.append(_frame(data.draw, data.draw(st.sampled_from(KINDS)), last,
                                   counters))
            except OverflowError:  # a walk beyond the signal's bits: no such frame
                continue
        changed = sum(one.feed(_copy(m)) for m in msgs)
        assert burst.feed_all([_copy(m) for m in msgs]) == changed
        assert _state(burst) == _state(one)
        assert burst._judged == one._judged
