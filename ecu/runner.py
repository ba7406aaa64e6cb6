"""The real-time ECU loop: absolute 10 ms schedule, deadline enforcement, no catch-up.

At each release it drains the receive queue, runs one :class:`EcuCore` cycle and puts
the frames on the bus only if they are still inside the cycle's deadline. A late
cycle sends no commands (its status frame still goes out, flagged by the overrun
count), and the next release is the next future slot.

Each frame is judged (freshness, counter resync, sensor timeout) at its arrival, the
bus's receive stamp (:class:`dbc.bus.ArrivalStamps`, the rule the plant uses too), not
when this process read it: an ECU held up while its sensor frames queued takes them as
they arrived.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

import dbc
from dbc.bus import ArrivalStamps
from dbc.codec import sensor_specs
from ecu.cycle_record import CycleStream
from ecu.node import EcuCore
from ecu.rt import GcPauses, collect_if_idle
from ecu.schedule import PeriodicSchedule


def burst_phase(starts_s: list[float], period_s: float) -> float:
    """The schedule's phase from the arrival times of a few sensor bursts' first frames.

    Scheduling noise only ever delays a burst, so the earliest of the bursts that agree
    (within a quarter period, modulo the period) is the least delayed one. A burst more
    than half a period late (a plant catching up after a stall, typically its first
    publications) wraps to look early, and taking the plain earliest would put every
    release most of a period after its burst for the whole run; it does not agree with
    the others and is left out. Among equally large groups the earliest wins.
    """
    best_size, best_phase = 0, starts_s[0]
    for ref in starts_s:
        offsets = [t - ref - round((t - ref) / period_s) * period_s for t in starts_s]
        group = [o for o in offsets if abs(o) <= 0.25 * period_s]
        phase = ref + min(group)
        phase -= round((phase - starts_s[0]) / period_s) * period_s
        if len(group) > best_size or (len(group) == best_size and phase < best_phase):
            best_size, best_phase = len(group), phase
    return best_phase


class SensorBurst:
    """Says when this period's sensor burst is complete, so a cycle need not wait for the
    bus to fall idle after the burst's last frame.

    A message with cycle time T is expected in a burst when it was last received at least
    T - period/2 before the burst began (a 20 ms message in every other burst); one never
    received is not expected. The burst is complete once every expected message has been
    received since it began. A frame that is missing (dropped, delayed) leaves the burst
    incomplete, and the drain ends on the idle rule instead; with nothing expected (no
    history yet) completeness is unknown, likewise.
    """

    def __init__(self, cycle_times_s: Mapping[int, float], period_s: float) -> None:
        self._cycle_s = dict(cycle_times_s)
        self._margin_s = 0.5 * period_s
        self._last_rx: dict[int, float] = {}
        self._waiting: set[int] = set()
        self._known = False

    def begin(self, now: float) -> None:
        """A new burst starts at ``now``: note which messages it should bring."""
        self._waiting = {fid for fid, t in self._last_rx.items()
                         if now - t >= self._cycle_s[fid] - self._margin_s}
        self._known = bool(self._waiting)

    def received(self, frame_id: int, now: float) -> bool:
        """Note a frame received at ``now``; True when the burst is complete."""
        if frame_id in self._cycle_s:
            self._last_rx[frame_id] = now
            self._waiting.discard(frame_id)
        return self._known and not self._waiting


DelayHook = Callable[[int, float], float]
"""Test-only fault hook: (cycle index, seconds since start) -> extra compute delay [s]."""


class Series:
    """A per-cycle record of floats in a preallocated numpy buffer: no float object and
    no list growth per cycle (capacity doubles, in the rare case that it runs out)."""

    def __init__(self, capacity: int = 4096) -> None:
        self._buf = np.empty(max(int(capacity), 16))
        self._n = 0

    def reserve(self, capacity: int) -> None:
        """Make room for ``capacity`` values now (before the schedule starts)."""
        if capacity > len(self._buf):
            buf = np.empty(int(capacity))
            buf[: self._n] = self._buf[: self._n]
            self._buf = buf

    def append(self, value: float) -> None:
        if self._n == len(self._buf):
            self.reserve(2 * len(self._buf))
        self._buf[self._n] = value
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def values(self) -> np.ndarray:
        """The recorded values (a view, oldest first)."""
        return self._buf[: self._n]


def _percentiles(values: Series | list[float]) -> dict[str, float]:
    arr = values.values() if isinstance(values, Series) else np.asarray(values, dtype=float)
    if len(arr) == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "p50": float(np.percentile(arr, 50)),
        "p99": float(np.percentile(arr, 99)),
        "max": float(arr.max()),
    }


@dataclass
class RunnerStats:
    """Timing and health record of a real-time ECU run (written as JSON at exit)."""

    cycles: int = 0
    overruns: int = 0
    missed_command_periods: int = 0
    late_wakeups: int = 0
    paced_cycles: int = 0
    complete_bursts: int = 0  # cycles whose drain ended on a complete sensor burst
    step_ms: Series = field(default_factory=Series)
    sensor_to_command_ms: Series = field(default_factory=Series)
    wake_lateness_ms: Series = field(default_factory=Series)
    # the sensor-to-command path in parts: the newest sensor frame's kernel receive stamp
    # to the start of the cycle's computation (delivery, waiting for the burst, intake),
    # and the end of the computation to the last frame sent (encode, monitor, send)
    rx_to_compute_ms: Series = field(default_factory=Series)
    compute_to_sent_ms: Series = field(default_factory=Series)
    # the first overruns, each with what its cycle spent where (see EcuRunner.run)
    overrun_cycles: list[dict] = field(default_factory=list)

    def reserve(self, cycles: int) -> None:
        for series in (self.step_ms, self.sensor_to_command_ms, self.wake_lateness_ms,
                       self.rx_to_compute_ms, self.compute_to_sent_ms):
            series.reserve(cycles)


OVERRUN_RECORDS = 100
"""Overruns recorded one by one in the summary (the count covers all of them)."""

#: EcuCore.summary() keys that are a time on the core's clock
EVENT_TIME_KEYS = ("feedback_first_mismatch_s", "foreign_first_seen_s")


class EcuRunner:
    """Drives an :class:`EcuCore` on a bus with a fixed-period, deadline-checked schedule."""

    def __init__(
        self,
        core: EcuCore,
        bus: can.BusABC,
        period_s: float = 0.010,
        budget_s: float | None = None,
        align_offset_s: float = 0.0,
        burst_wait_s: float = 0.0015,
        burst_idle_s: float = 0.0001,
        delay_hook: DelayHook | None = None,
        rows_path: Path | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        cpu_clock: Callable[[], float] = time.thread_time,
        stamp_clock: Callable[[], float] | None = time.time,
    ) -> None:
        self.core = core
        self.bus = bus
        self.period_s = period_s
        self.budget_s = period_s if budget_s is None else budget_s
        self.align_offset_s = align_offset_s
        self.burst_wait_s = burst_wait_s
        self.burst_idle_s = burst_idle_s
        self.delay_hook = delay_hook
        # Rows are streamed (written each 50 cycles, after the cycle's frames are sent) so a
        # killed process still leaves its record: ``ecu.cycle_record.CycleStream``.
        self._rows = CycleStream(rows_path) if rows_path is not None else None
        self.clock = clock
        self.sleep = sleep
        self.cpu_clock = cpu_clock
        # frames' arrivals from the bus's receive stamps (stamp_clock: their clock)
        self.arrivals = ArrivalStamps(clock, stamp_clock)
        self.stats = RunnerStats()
        self.gc = GcPauses()
        self._stop = False
        self._t0_s: float | None = None  # the first release, once run() has aligned
        self._first_burst_s: float | None = None  # the first sensor burst seen (aligning)
        self._last_sensor_rx = float("nan")
        self._last_command_sent = -math.inf
        self._sensor_ids = dbc.SENSOR_FRAME_IDS
        self._burst = SensorBurst({spec.frame_id: spec.cycle_time_s for spec in sensor_specs()},
                                  period_s)
        self._burst_complete = False
        # kernel receive time (bus clock) of the newest sensor frame, when the bus gives one
        self._last_sensor_stamp = math.nan

    def stop(self, *_args: object) -> None:
        self._stop = True

    def _pace(self, result, deadline_s: float) -> float:
        """Hold commands until the monitor's minimum interval after the previous ones.

        A cycle may send anywhere up to its deadline, so after a late-but-in-time cycle the
        next, prompt one could follow within a few ms: two frames of one actuator closer
        than the monitor allows (it would block them: in effect a doubled rate). Such a
        send waits; if the wait would pass the deadline, the cycle is an overrun.
        """
        now = self.clock()
        if result.command_frames:
            earliest = self._last_command_sent + self.core.monitor.min_interval_s
            if now < earliest <= deadline_s:
                self.stats.paced_cycles += 1
                self.sleep(earliest - now)
                now = self.clock()
            elif earliest > deadline_s:
                return max(now, earliest)
        return now

    def _feed(self, msg: can.Message) -> bool:
        """Hand a frame to the core, judged at its arrival; True for a sensor frame."""
        self.core.feed(msg, self.arrivals.arrival(msg))
        if msg.arbitration_id in self._sensor_ids:
            self._last_sensor_rx = now = self.clock()
            self._last_sensor_stamp = msg.timestamp
            self._burst_complete = self._burst.received(msg.arbitration_id, now)
            return True
        return False

    def _take_queued(self) -> None:
        """Feed every frame already queued, in the slack after a cycle's send: on a bus
        that hands a sender its own frames back (udp_multicast does), the echoes of the
        frames just sent, which the next release would otherwise take in front of its
        sensor burst (five frames, about 0.1 ms)."""
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            self._feed(msg)

    def _drain(self, t_release: float) -> bool:
        """Take every queued frame, then the rest of this period's sensor burst.

        The release is phased at the burst's start; frames of the burst come some
        microseconds apart: the burst is complete when every message it should bring has
        come (:class:`SensorBurst`), or else when the bus has been idle for
        ``burst_idle_s`` after a sensor frame. The wait is bounded by ``burst_wait_s``
        after the release: with the plant silent the cycle runs on what it has.
        Returns whether a sensor frame came.
        """
        self._burst.begin(self.clock())
        self._burst_complete = False
        got = False
        while (msg := self.bus.recv(timeout=0.0)) is not None:
            got |= self._feed(msg)
        t_limit = t_release + self.burst_wait_s
        while not self._burst_complete:
            left = t_limit - self.clock()
            timeout = min(self.burst_idle_s, left) if got else left
            if timeout <= 0.0:
                return got
            msg = self.bus.recv(timeout=timeout)
            if msg is None:
                return got
            got |= self._feed(msg)
        return got

    def _align(self, timeout_s: float, bursts: int = 5) -> float:
        """Phase the schedule on the plant's sensor bursts.

        Watches ``bursts`` sensor bursts and takes the earliest phase seen (the burst
        least delayed by scheduling noise), so one late first burst does not shift the
        schedule for the whole run; the release is ``align_offset_s`` after it. With the
        default 0 the ECU is awake when a burst arrives and takes its frames as they
        come (a later release only lets them queue: 0.15 ms later cost as much in
        sensor-to-command latency). Returns the first release time.
        """
        deadline = self.clock() + timeout_s
        phases: list[float] = []
        last_rx = -1.0
        while not self._stop and self.clock() < deadline and len(phases) < bursts:
            msg = self.bus.recv(timeout=0.05)
            if msg is None:
                continue
            now = self.clock()
            if self._feed(msg):  # (the burst tracker learns the messages' rates here)
                if now - last_rx > 0.5 * self.period_s:  # first frame of a new burst
                    phases.append(now)
                last_rx = now
        if not phases:
            return self.clock()
        self._first_burst_s = phases[0]
        t0 = burst_phase(phases, self.period_s) + self.align_offset_s
        while t0 < self.clock():
            t0 += self.period_s
        return t0

    def run(self, duration_s: float | None = None, align_timeout_s: float = 10.0) -> RunnerStats:
        """Run until ``duration_s`` has passed since the first sensor burst, or stop().

        The plant's run starts with its first burst and lasts ``duration_s``; counted from
        the first release instead, the ECU would outlive the plant by its alignment (five
        bursts) and end every run with that many cycles without sensor data (degraded,
        one more and safe). Its last release is the plant's last burst.
        """
        t0 = self._align(align_timeout_s)
        self._t0_s = t0
        origin = t0 if self._first_burst_s is None else self._first_burst_s
        sched = PeriodicSchedule(self.period_s, self.budget_s, t0_s=t0, clock=self.clock,
                                 sleep=self.sleep)
        stats = self.stats
        if duration_s is not None:
            stats.reserve(int(duration_s / self.period_s) + 16)
        gc_pauses = self.gc
        gc_pauses.install()
        try:
            self._loop(sched, t0, origin, duration_s, stats, gc_pauses)
        finally:
            gc_pauses.in_window = False
            gc_pauses.remove()
        stats.missed_command_periods += sched.missed_slots
        return stats

    def _loop(self, sched: PeriodicSchedule, t0: float, origin: float,
              duration_s: float | None, stats: RunnerStats, gc_pauses: GcPauses) -> None:
        """The cycles of ``run``; ``gc_pauses.in_window`` marks each release-to-send span."""
        overran = False
        cpu_clock = self.cpu_clock
        while not self._stop:
            release = sched.wait_next()
            if duration_s is not None and release.t_release_s - origin > duration_s + 1e-9:
                break
            gc_pauses.in_window = True
            stats.wake_lateness_ms.append(release.lateness_s * 1e3)
            if release.lateness_s > self.budget_s:
                stats.late_wakeups += 1
            fresh = self._drain(release.t_release_s)
            t_compute = self.clock()
            burst_complete = self._burst_complete
            stats.complete_bursts += burst_complete
            rx_to_compute_s = time.time() - self._last_sensor_stamp
            injected_s = 0.0
            if self.delay_hook is not None:
                injected_s = self.delay_hook(release.index, release.t_release_s - t0)
                if injected_s > 0.0:
                    self.sleep(injected_s)
            cpu0 = cpu_clock()
            result = self.core.cycle(now=t_compute, overrun_last_cycle=overran)
            cpu_s = cpu_clock() - cpu0
            t_computed = self.clock()
            stats.cycles += 1
            stats.step_ms.append(result.step_us * 1e-3)
            now = self._pace(result, release.deadline_s)
            overran = now > release.deadline_s
            if overran:
                stats.overruns += 1
                stats.missed_command_periods += 1
                frames = self.core.discard(result)
            else:
                frames = self.core.release(result, now)
            for frame in frames:
                self.bus.send(frame)
            t_sent = self.clock()
            gc_pauses.in_window = False
            if overran and len(stats.overrun_cycles) < OVERRUN_RECORDS:
                # where the cycle's time went: a compute much longer than its CPU time is
                # the process waiting for a core (the machine stalled it), not its own work
                stats.overrun_cycles.append({
                    "cycle": release.index,
                    "t_s": release.t_release_s - t0,
                    "wake_late_ms": release.lateness_s * 1e3,
                    "release_to_compute_ms": (t_compute - release.t_release_s) * 1e3,
                    "compute_ms": result.step_us * 1e-3,
                    "compute_cpu_ms": cpu_s * 1e3,
                    "release_to_send_ms": (t_sent - release.t_release_s) * 1e3,
                    "injected_delay_ms": injected_s * 1e3,
                })
            if not overran and result.command_frames:
                self._last_command_sent = t_sent
                stats.sensor_to_command_ms.append((t_sent - self._last_sensor_rx) * 1e3)
                stats.compute_to_sent_ms.append((t_sent - t_computed) * 1e3)
                # only cycles that got sensor frames (else it is their age, no latency);
                # bus stamps in Unix time (SocketCAN, udp_multicast, virtual): a bus
                # with another clock gives no plausible figure and is left out
                if fresh and 0.0 <= rx_to_compute_s < 1.0:
                    stats.rx_to_compute_ms.append(rx_to_compute_s * 1e3)
            if self._rows is not None:
                # a test's injected delay marks its cycle (at the hook's own time)
                injected = injected_s > 0.0
                self._rows.append(result, release.t_release_s, t_sent, overran,
                                  rx_to_compute_s * 1e3, burst_complete,
                                  injected_s * 1e3 if injected else math.nan,
                                  release.t_release_s - t0 if injected else math.nan)
                self._rows.flush_due()
            self._take_queued()
            collect_if_idle(release.deadline_s - self.clock())

    def summary(self) -> dict:
        """Everything the SIL summary needs from the ECU side."""
        s = self.stats
        core = self.core.summary()
        # the core stamps events on the runner's clock (monotonic); the summary gives them
        # in seconds since the first release, the run time lockstep reports them in
        for key in EVENT_TIME_KEYS:
            if core.get(key) is not None and self._t0_s is not None:
                core[key] = core[key] - self._t0_s
        return core | {
            "cycles": s.cycles,
            "overruns": s.overruns,
            "missed_command_periods": s.missed_command_periods,
            "late_wakeups": s.late_wakeups,
            "paced_cycles": s.paced_cycles,
            "complete_bursts": s.complete_bursts,
            "ecu_step_ms": _percentiles(s.step_ms),
            "sensor_to_command_ms": _percentiles(s.sensor_to_command_ms),
            "wake_lateness_ms": _percentiles(s.wake_lateness_ms),
            "latency_breakdown_ms": {
                "sensor_rx_to_compute": _percentiles(s.rx_to_compute_ms),
                "compute": _percentiles(s.step_ms),
                "compute_to_sent": _percentiles(s.compute_to_sent_ms),
            },
            "deadline_budget_ms": self.budget_s * 1e3,
            "arrival_stamp_fallbacks": self.arrivals.fallbacks,
            "gc": self.gc.summary(),
            "overrun_cycles": list(s.overrun_cycles),
        }

    def close(self) -> None:
        if self._rows is not None:
            self._rows.close()


def install_signal_handlers(runner: EcuRunner) -> None:
    signal.signal(signal.SIGTERM, runner.stop)
    signal.signal(signal.SIGINT, runner.stop)
