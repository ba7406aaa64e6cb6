"""The real-time loop and Python's cyclic garbage collector, on an injected clock.

The condition is injected: a core whose every cycle leaves reference cycles behind (the
garbage only the collector frees) and a collector threshold of a few allocations, so that
an automatic pass would fall inside a cycle. Oracles: the collector's own callbacks (which
pass ran, whether a deadline window was open), weak references to the injected garbage (it
is freed), and the overrun record against the injected clocks (a stall that spends wall
time but no CPU time is recorded as such). No test here measures real time.
"""

from __future__ import annotations

import gc
import weakref
from types import SimpleNamespace

import can
import numpy as np
import pytest

import dbc
from ecu import rt
from ecu.runner import EcuRunner, Series

PERIOD_S = 0.010
COMMANDS = sorted(dbc.COMMAND_FRAME_IDS)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(dt, 0.0)


class Bus:
    """A sensor burst at every period; recv advances the clock to it (or by the timeout)."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.next_t = 0.0
        self.queue: list[can.Message] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        horizon = self.clock.t + (timeout or 0.0)
        while self.next_t <= horizon:
            for fid in dbc.SENSOR_FRAME_IDS:
                self.queue.append(can.Message(arbitration_id=fid, timestamp=self.next_t))
            self.next_t += PERIOD_S
        if self.queue and self.queue[0].timestamp <= horizon:
            msg = self.queue.pop(0)
            self.clock.t = max(self.clock.t, msg.timestamp)
            return msg
        self.clock.t = horizon
        return None

    def send(self, msg: can.Message) -> None:
        pass


class LitteringCore:
    """Each cycle leaves ``cycles_per_step`` reference cycles (two dicts pointing at each
    other) and keeps a weak reference to one of them."""

    def __init__(self, gc_monitor: rt.GcPauses, cycles_per_step: int = 50) -> None:
        self.monitor = SimpleNamespace(min_interval_s=0.005)
        self.n = cycles_per_step
        self.refs: list[weakref.ref] = []
        self.gc = gc_monitor
        self.window_seen: list[bool] = []

    class Node:
        pass

    def feed(self, msg: can.Message, now: float | None = None) -> None:
        pass

    def cycle(self, now: float, overrun_last_cycle: bool) -> SimpleNamespace:
        self.window_seen.append(self.gc.in_window)
        for _ in range(self.n):
            a, b = self.Node(), self.Node()
            a.other, b.other = b, a
        self.refs.append(weakref.ref(a))
        return SimpleNamespace(step_us=100.0, command_frames=COMMANDS)

    def release(self, result: SimpleNamespace, now: float) -> list[can.Message]:
        return [can.Message(arbitration_id=fid) for fid in result.command_frames]

    def discard(self, result: SimpleNamespace) -> list[can.Message]:
        return []

    def summary(self) -> dict:
        return {}


@pytest.fixture
def collector():
    """Restore the collector's state (enabled, thresholds, frozen set) after a test."""
    enabled, threshold = gc.isenabled(), gc.get_threshold()
    yield
    gc.unfreeze()
    gc.set_threshold(*threshold)
    (gc.enable if enabled else gc.disable)()
    gc.collect()


def make_runner(**kw) -> tuple[EcuRunner, LitteringCore, Clock]:
    clock = Clock()
    runner = EcuRunner(None, Bus(clock), period_s=PERIOD_S, clock=clock,  # type: ignore[arg-type]
                       sleep=clock.sleep, **kw)
    core = LitteringCore(runner.gc)
    runner.core = core  # type: ignore[assignment]
    return runner, core, clock


def test_frozen_manual_collector_never_runs_inside_a_deadline_window(collector) -> None:
    """As python -m ecu sets it up: the garbage of every cycle is collected in the slack
    after the send, no pass falls between a release and its send, and nothing leaks."""
    gc.set_threshold(5, 1, 1)  # an automatic pass would come every few allocations
    rt.configure_realtime(priority=None, fallback_nice=None)
    runner, core, _ = make_runner()
    runner.run(duration_s=0.53, align_timeout_s=0.1)  # releases 0.04-0.53 s
    g = runner.summary()["gc"]
    assert runner.stats.cycles == 50
    assert all(core.window_seen)  # the monitor's window is open while the core computes
    assert g["passes_in_deadline_window"] == 0
    assert g["passes_by_generation"][0] >= 50 and g["passes_by_generation"][2] == 0
    assert g["max_pause_in_deadline_window_ms"] == 0.0
    gc.collect(0)  # the slack collection of the last cycle, which the loop left by then
    assert [r for r in core.refs if r() is not None] == []


def test_an_enabled_collector_is_caught_inside_the_window(collector) -> None:
    """The counter-case (Python's default collector, a tiny threshold): passes happen
    while cycles compute, and the summary says so."""
    gc.enable()
    gc.set_threshold(5, 1, 1)
    runner, _, _ = make_runner()
    runner.run(duration_s=0.2, align_timeout_s=0.1)
    g = runner.summary()["gc"]
    assert g["passes_in_deadline_window"] > 0
    assert g["passes"] >= g["passes_in_deadline_window"]
    assert g["max_pause_in_deadline_window_ms"] > 0.0


def test_no_collection_without_slack(collector) -> None:
    """collect_if_idle: the young generation only with at least min_slack left, and never
    while the automatic collector is on (it would collect on its own)."""
    gc.disable()
    mon = rt.GcPauses()
    mon.install()
    try:
        assert not rt.collect_if_idle(0.0039, min_slack_s=0.004)
        assert rt.collect_if_idle(0.004, min_slack_s=0.004)
        gc.enable()
        assert not rt.collect_if_idle(1.0)
    finally:
        mon.remove()
    assert mon.passes == [1, 0, 0]


def test_an_overrun_records_where_its_time_went(collector) -> None:
    """A 15 ms stall injected before the computation (the fake sleep spends wall time and
    no CPU time): the overrun's record has the stall in its release-to-send time, and a
    compute CPU time from the injected CPU clock."""
    cpu = {"t": 0.0}

    def cpu_clock() -> float:
        cpu["t"] += 0.0001  # 0.1 ms of CPU between two readings
        return cpu["t"]

    runner, _, _ = make_runner(cpu_clock=cpu_clock,
                               delay_hook=lambda k, t: 0.015 if k == 3 else 0.0)
    runner.run(duration_s=0.1, align_timeout_s=0.1)
    s = runner.summary()
    assert s["overruns"] == 1
    (rec,) = s["overrun_cycles"]
    assert rec["injected_delay_ms"] == pytest.approx(15.0)
    assert rec["release_to_send_ms"] >= 15.0
    assert rec["compute_cpu_ms"] == pytest.approx(0.1)
    assert rec["compute_ms"] == pytest.approx(0.1)  # the core's own step_us


def test_series_grows_past_its_capacity_and_keeps_every_value() -> None:
    s = Series(capacity=16)
    values = np.arange(100) * 0.5
    for v in values:
        s.append(float(v))
    np.testing.assert_array_equal(s.values(), values)
    assert len(s) == 100
    s.reserve(1000)
    np.testing.assert_array_equal(s.values(), values)
