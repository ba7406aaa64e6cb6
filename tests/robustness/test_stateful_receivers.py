"""Stateful property test of the dbc receivers: alive counter, timeout, resync, corruption.

Oracle: a model of the receiver rules written from the dbc/receivers.py docstring (accept a
forward counter step 1..MAX_COUNTER_DELTA; reject a repeat or a jump and keep the
reference; stale after TIMEOUT_CYCLES x cycle time; when the counter reference is
older than the timeout, or at start, a frame only sets the reference: resync), run
alongside a real SensorReceiver over any sequence of frames, losses, repeats, jumps,
corruptions, invalid counters and silences.
"""

from __future__ import annotations

from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

import dbc
from dbc.codec import frame_from_raw, spec_by_name

SPEC = spec_by_name("IMU_Accel")
DT = st.sampled_from([0.0, 0.001, 0.005, 0.01, 0.02, 0.029, 0.03, 0.031, 0.05])


class Model:
    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.ref: int | None = None
        self.t_ref: float | None = None
        self.t_last: float | None = None
        self.value: int | None = None

    def feed(self, t: float, counter: int, ax: int) -> bool:
        if self.t_ref is None or t - self.t_ref > self.timeout_s:
            self.ref, self.t_ref = counter, t  # resync: reference only
            return False
        d = (counter - self.ref) % 15
        if d == 0 or d > dbc.MAX_COUNTER_DELTA:
            return False
        self.ref, self.t_ref = counter, t
        self.t_last, self.value = t, ax
        return True

    def stale(self, t: float) -> bool:
        return self.t_last is None or t - self.t_last > self.timeout_s


class ReceiverTest(RuleBasedStateMachine):
    @initialize()
    def setup(self) -> None:
        self.t = 0.0
        self.rx = dbc.SensorReceiver(clock=lambda: self.t)
        self.model = Model(SPEC.timeout_s)
        self.counter = 0
        self.ax = 0

    def _send(self, counter: int, dt: float) -> None:
        self.t += dt
        self.ax = (self.ax + 7) % 1000
        msg = frame_from_raw("IMU_Accel", {"Ax": self.ax, "Ay": 0, "Az": 0}, counter)
        res = self.rx.feed(msg)
        assert res.accepted == self.model.feed(self.t, counter, self.ax), (res, counter)
        self.counter = counter

    @rule(dt=DT)
    def next_frame(self, dt: float) -> None:
        self._send((self.counter + 1) % 15, dt)

    @rule(lost=st.integers(1, 16), dt=DT)
    def after_loss(self, lost: int, dt: float) -> None:
        self._send((self.counter + 1 + lost) % 15, dt)

    @rule(dt=DT)
    def repeat(self, dt: float) -> None:
        self._send(self.counter, dt)

    @rule(dt=DT, bit=st.integers(0, 8 * SPEC.length - 1))
    def corrupted(self, dt: float, bit: int) -> None:
        self.t += dt
        msg = frame_from_raw("IMU_Accel", {"Ax": 1, "Ay": 2, "Az": 3}, (self.counter + 1) % 15)
        msg.data[bit // 8] ^= 1 << (bit % 8)
        assert self.rx.feed(msg) == (False, "crc")

    @rule(dt=DT)
    def invalid_counter(self, dt: float) -> None:
        self.t += dt
        msg = frame_from_raw("IMU_Accel", {"Ax": 1, "Ay": 2, "Az": 3}, 0)
        msg.data[1] = (msg.data[1] & 0xF0) | 0x0F
        msg.data[0] = dbc.codec.crc8_from_register(SPEC.crc_register, memoryview(msg.data)[1:])
        assert self.rx.feed(msg) == (False, "counter")

    @rule(dt=st.floats(0.0, 0.2))
    def silence(self, dt: float) -> None:
        self.t += dt

    @invariant()
    def stale_and_value_agree(self) -> None:
        if not hasattr(self, "rx"):
            return
        assert ("IMU_Accel" in self.rx.stale(self.t)) == self.model.stale(self.t)
        vals = self.rx.raw_values("IMU_Accel")
        if self.model.value is None:
            assert vals is None
        else:
            sig = SPEC.signals[0]
            assert vals is not None
            assert abs(vals[0] - (self.model.value * sig.scale + sig.offset)) < 1e-9


ReceiverTest.TestCase.settings = settings(max_examples=150, stateful_step_count=40,
                                          deadline=None)
test_receiver_counters_timeouts_resync = ReceiverTest.TestCase
