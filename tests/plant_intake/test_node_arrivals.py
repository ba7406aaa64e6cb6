"""A held-up plant process judges the command timeout on the frames' arrivals, not its wake-up.

The plant process runs on an injected clock against a scripted bus: command frames arrive
at scripted times (stamped with them, as SocketCAN and udp_multicast stamp the kernel's
receive time), and the process can be held up (descheduled): a receive that would return
inside a hold-up returns at its end, with the frames that arrived meanwhile queued.

Oracles: the same process never held up (its published sensor frames, truth rows and
fail-safe record must be bit-identical: the car and the intake cannot tell a hold-up
happened); the intake's timeout rule, fail-safe iff ``t - last valid arrival > timeout``
at an integration target (a frame's arrival, a publication), at its exact float boundary;
the zero-order hold of a command from the first internal step at or after its arrival;
and the Table I torque rate (500 Nm per 10 ms) for the fail-safe ramp.
"""

from __future__ import annotations

import math

import can
import numpy as np
import pytest

import dbc
from dbc import limits
from dbc.bus import ArrivalStamps
from dbc.types import Commands
from plant import Plant, VehicleParams
from plant.core import RowTable, truth_row_layout
from plant.node import PlantNode

PARAMS = VehicleParams.load("default")
PERIOD_S = 0.010
TIMEOUT_S = 0.05
T0 = 100.0  # the process clock at start (a monotonic clock is far from 0)
HOLD_UP_S = 0.120


class FakeClock:
    def __init__(self, t: float = T0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class HeldUpBus:
    """Command frames that arrive at scripted times (``timestamp`` = arrival on the stamp
    clock, the process clock plus ``stamp_offset_s``); ``recv`` advances the fake clock.
    Inside a hold-up ``[start, end)`` the process does not run: a receive that would
    return in it returns at its end. Sent frames are recorded with the send time."""

    def __init__(self, clock: FakeClock, hold_ups: list[tuple[float, float]] = (),
                 stamp_offset_s: float = 0.0) -> None:
        self.clock = clock
        self.hold_ups = list(hold_ups)
        self.stamp_offset_s = stamp_offset_s
        self.pending: list[tuple[float, can.Message]] = []
        self.sent: list[tuple[float, can.Message]] = []

    def arrive(self, t: float, msg: can.Message) -> None:
        msg.timestamp = t + self.stamp_offset_s
        self.pending.append((t, msg))
        self.pending.sort(key=lambda p: p[0])

    def _runs_at(self, t: float) -> float:
        for start, end in self.hold_ups:
            if start <= t < end:
                return end
        return t

    def recv(self, timeout: float | None = None) -> can.Message | None:
        now = self.clock.t
        if self.pending and self.pending[0][0] <= now:
            return self.pending.pop(0)[1]
        wake = now + (timeout or 0.0)
        frame = self.pending and self.pending[0][0] <= wake
        if frame:
            wake = self.pending[0][0]
        if wake > now:
            self.clock.t = self._runs_at(wake)
        return self.pending.pop(0)[1] if frame else None

    def send(self, msg: can.Message) -> None:
        self.sent.append((self.clock.t, msg))


def command_bursts(torques_nm: list[float], first_s: float = 0.002
                   ) -> list[tuple[float, list[can.Message]]]:
    """The ECU's command frames, one burst per 10 ms from ``first_s`` after start: the same
    torque on all four wheels, ``torques_nm[j]`` in burst j (within the rate limit)."""
    enc = dbc.CommandEncoder()
    out = []
    for j, torque in enumerate(torques_nm):
        frames = enc.encode(Commands(torque_nm=np.full(4, torque), steer_rad=np.zeros(4)))
        out.append((T0 + first_s + j * PERIOD_S, frames))
    return out


def script(bus: HeldUpBus, bursts: list[tuple[float, list[can.Message]]],
           frame_gap_s: float = 5e-6) -> None:
    for t, frames in bursts:
        for i, frame in enumerate(frames):
            bus.arrive(t + i * frame_gap_s, frame)


class Run:
    """One plant process run on the scripted bus: published frames, truth rows, summary."""

    def __init__(self, bursts, duration_s: float, hold_ups=(), stamp_offset_s: float = 0.0,
                 stamp_clock_offset_s: float | None = None, plant: Plant | None = None,
                 frame_gap_s: float = 5e-6) -> None:
        clock = FakeClock()
        bus = HeldUpBus(clock, list(hold_ups), stamp_offset_s)
        script(bus, bursts, frame_gap_s)
        plant = plant if plant is not None else Plant(PARAMS, vx0=15.0, sensors="realistic")
        offset = stamp_offset_s if stamp_clock_offset_s is None else stamp_clock_offset_s
        node = PlantNode(plant, bus, period_s=PERIOD_S, command_timeout_s=TIMEOUT_S,
                         clock=clock, stamp_clock=lambda: clock.t + offset)
        table = RowTable(truth_row_layout(), bools=("failsafe",))
        node.core.truth_table = table
        node.run(duration_s=duration_s)
        self.node, self.bus, self.plant, self.rows = node, bus, plant, table
        self.summary = node.summary()

    def published(self) -> list[tuple[int, bytes]]:
        return [(m.arbitration_id, bytes(m.data)) for _, m in self.bus.sent]

    def column(self, name: str) -> np.ndarray:
        return self.rows.column(name)


def assert_same_run(a: Run, b: Run) -> None:
    """Bit-identical sensor frames, truth rows and intake record."""
    assert a.published() == b.published()
    np.testing.assert_array_equal(a.rows.values()[:, 1:], b.rows.values()[:, 1:])
    for key in ("commands_applied", "failsafe_entries", "failsafe_at_end", "e2e_rejects",
                "limit_violations", "sim_time_s"):
        assert a.summary[key] == b.summary[key], key


RAMP = [min(400.0 * j, 1200.0) for j in range(40)]  # up at 400 Nm per 10 ms, then held


def test_frames_queued_during_a_hold_up_keep_the_actuators_out_of_fail_safe() -> None:
    """The process is held up 120 ms (2.4 command timeouts) while the ECU's frames keep
    arriving every 10 ms: no fail-safe, and the run is the never-held-up run exactly."""
    bursts = command_bursts(RAMP)
    held = Run(bursts, 0.35, hold_ups=[(T0 + 0.105, T0 + 0.105 + HOLD_UP_S)])
    free = Run(bursts, 0.35)
    assert held.summary["late_publications"] >= 10  # the hold-up really delayed it
    assert free.summary["late_publications"] == 0
    assert held.summary["failsafe_entries"] == 0
    assert not held.column("failsafe").any()
    assert_same_run(held, free)
    # the car got every command: all four wheels at 1200 Nm at the end
    np.testing.assert_array_equal(held.node.intake.torque_nm, np.full(4, 1200.0))
    assert held.summary["arrival_stamp_fallbacks"] == 0


def test_without_stamps_the_held_up_plant_fails_safe_as_a_reader_would() -> None:
    """The fallback for a bus with no usable stamps (the receive time): the same hold-up
    then looks like a 120 ms command gap, and the intake fails safe (documented limit)."""
    bursts = command_bursts(RAMP)
    clock = FakeClock()
    bus = HeldUpBus(clock, [(T0 + 0.105, T0 + 0.105 + HOLD_UP_S)])
    script(bus, bursts)
    node = PlantNode(Plant(PARAMS, vx0=15.0), bus, period_s=PERIOD_S,
                     command_timeout_s=TIMEOUT_S, clock=clock, stamp_clock=None)
    node.run(duration_s=0.35)
    assert node.summary()["failsafe_entries"] == 1


def exactly_before(t: float, gap_s: float) -> float:
    """The float ``a`` with ``t - a == gap_s`` exactly (the intake's rule at its boundary)."""
    a = t - gap_s
    for _ in range(64):
        d = t - a
        if d == gap_s:
            return a
        a = math.nextafter(a, -math.inf if d < gap_s else math.inf)
    raise AssertionError("no float with that exact difference")


@pytest.mark.parametrize(("extra_s", "fails_safe"), [(0.0, False), (1e-6, True)])
def test_timeout_boundary_on_arrival_times_read_after_a_hold_up(extra_s, fails_safe) -> None:
    """The ECU's last frame arrives exactly 50 ms (or 50 ms + 1 us) before a publication,
    all of it read only after a 120 ms hold-up: the publication is out of fail-safe at
    exactly the timeout and in it one microsecond later (``gap > timeout``)."""
    # On a clock far from 0 no two floats are exactly 50 ms apart (their differences are
    # multiples of the clock's ulp); a clock that starts at 0 has them.
    k = 15
    t_pub = 0.0 + k * PERIOD_S  # as the process computes it
    last = exactly_before(t_pub, TIMEOUT_S) - extra_s
    # bursts every 10 ms, the final frame of the last one arriving at ``last``
    frames = [f for _, f in command_bursts([0.0] * 9)]
    clock = FakeClock(0.0)
    bus = HeldUpBus(clock, [(last - 0.005, last - 0.005 + HOLD_UP_S)])
    for m, burst in enumerate(frames):
        t_end = last - (len(frames) - 1 - m) * PERIOD_S if m < len(frames) - 1 else last
        for i, frame in enumerate(burst):
            bus.arrive(t_end - (len(burst) - 1 - i) * 5e-6, frame)
    node = PlantNode(Plant(PARAMS, vx0=15.0), bus, period_s=PERIOD_S,
                     command_timeout_s=TIMEOUT_S, clock=clock,
                     stamp_clock=lambda: clock.t)
    node.core.truth_table = rows = RowTable(truth_row_layout(), bools=("failsafe",))
    node.run(duration_s=(k + 2) * PERIOD_S)
    assert node.intake.last_valid_s == last
    assert node.summary()["late_publications"] > 0
    failsafe = rows.column("failsafe")
    assert not failsafe[:k].any()
    assert bool(failsafe[k]) is fails_safe
    assert failsafe[k + 1]  # 60 ms: beyond the timeout either way
    assert node.intake.failsafe_entries == 1


def test_a_frame_read_late_acts_from_the_step_after_its_arrival() -> None:
    """A held-up process reads a frame 100 ms after it arrived at 123.4 ms (and one that
    arrived on a step boundary, at 150 ms): the car holds each new demand from the first
    internal step at or after the frame's arrival, as if read at once."""

    class SpyPlant(Plant):
        def command(self, torque_nm=None, steer_rad=None) -> None:
            self.commanded.append((round(self.t, 9), float(np.asarray(torque_nm)[0])))
            super().command(torque_nm=torque_nm, steer_rad=steer_rad)

    def run(hold_ups) -> list[tuple[float, float]]:
        plant = SpyPlant(PARAMS, vx0=15.0)
        plant.commanded = []
        bursts = [(T0 + 0.0034 + j * PERIOD_S, f) for j, (_, f) in
                  enumerate(command_bursts([0.0] * 12))]
        enc_frames = command_bursts([0.0] * 12 + [300.0, 600.0])[12:]
        bursts += [(T0 + 0.1234, enc_frames[0][1]), (T0 + 0.150, enc_frames[1][1])]
        Run(bursts, 0.25, hold_ups=hold_ups, plant=plant, frame_gap_s=0.0)
        return plant.commanded

    held = run([(T0 + 0.095, T0 + 0.095 + HOLD_UP_S)])
    assert held == run([])
    changes = [(t, trq) for t, trq in held if trq in (300.0, 600.0)]
    assert changes[0] == (0.124, 300.0)  # arrived 123.4 ms: from the 124 ms step
    assert changes[1] == (0.150, 600.0)  # arrived on the 150 ms step boundary: from it


def test_failsafe_ramp_of_a_held_up_plant_is_the_rate_limit() -> None:
    """The ECU stops after ramping to 1200 Nm; the plant is held up over the timeout's
    expiry. The fail-safe starts at the first publication more than 50 ms after the last
    frame and removes 500 Nm per 10 ms (Table I) down to exactly 0: as never held up."""
    bursts = command_bursts([0.0, 400.0, 800.0, 1200.0, 1200.0])  # last at 42 ms
    held = Run(bursts, 0.2, hold_ups=[(T0 + 0.065, T0 + 0.065 + HOLD_UP_S)])
    free = Run(bursts, 0.2)
    assert held.summary["late_publications"] > 0
    assert_same_run(held, free)
    failsafe = held.column("failsafe")
    demand = held.column("demand_torque")[:, 0]
    first = int(np.argmax(failsafe))
    assert first == 10  # 100 ms: the first publication more than 50 ms after 42 ms
    assert failsafe[first:].all() and not failsafe[:first].any()
    step = limits.TORQUE_RATE_NM_PER_PERIOD
    np.testing.assert_allclose(demand[first:first + 4], [1200.0 - step, 1200.0 - 2 * step,
                                                         0.0, 0.0], atol=1e-9)
    assert held.summary["failsafe_entries"] == 1


def test_a_frame_read_before_its_publication_but_arrived_after_waits_for_the_next() -> None:
    """Read late, a frame that arrived after the publication being caught up must not act
    in it: with a hold-up, the frames of 5 ms after each publication are read while
    the process catches up on earlier publications; the run equals the never-held-up one."""
    bursts = command_bursts(RAMP[:30], first_s=0.005)
    held = Run(bursts, 0.3, hold_ups=[(T0 + 0.031, T0 + 0.031 + HOLD_UP_S)])
    free = Run(bursts, 0.3)
    assert_same_run(held, free)
    assert held.summary["failsafe_entries"] == 0


def test_stamps_on_the_unix_clock_are_moved_to_the_process_clock() -> None:
    """Stamps on a clock 1.7e9 s ahead of the process clock (Unix time against a
    monotonic clock): the same run as stamps on the process clock, to float precision
    of the offset (no fail-safe, same commands)."""
    bursts = command_bursts(RAMP)
    hold = [(T0 + 0.105, T0 + 0.105 + HOLD_UP_S)]
    unix = Run(bursts, 0.35, hold_ups=hold, stamp_offset_s=1.7e9)
    mono = Run(bursts, 0.35, hold_ups=hold)
    assert unix.summary["failsafe_entries"] == 0
    assert unix.summary["arrival_stamp_fallbacks"] == 0
    # the offset's rounding (0.24 us at 1.7e9 s) moves no arrival across a step boundary
    assert_same_run(unix, mono)


def test_a_bus_whose_stamps_are_on_another_clock_falls_back_to_the_receive_time() -> None:
    """Stamps that are not on the stamp clock (0.0: a bus that gives none) are not used:
    each frame arrives when it is read, and every such frame is counted."""
    bursts = command_bursts(RAMP[:10])
    run = Run(bursts, 0.12, stamp_offset_s=-T0, stamp_clock_offset_s=1.7e9)
    assert run.summary["arrival_stamp_fallbacks"] == sum(len(f) for _, f in bursts)
    assert run.summary["failsafe_entries"] == 0


class StampClock:
    def __init__(self, clock: FakeClock, offset_s: float) -> None:
        self.clock, self.offset_s = clock, offset_s

    def __call__(self) -> float:
        return self.clock.t + self.offset_s


def stamped(t: float) -> can.Message:
    return can.Message(arbitration_id=0x100, timestamp=t)


def test_arrival_is_clamped_into_the_window_it_could_have_arrived_in() -> None:
    """Plant and ECU apply one rule (``dbc.bus.ArrivalStamps``): a stamp moved by the
    clocks' offset; never after the read, never before the previous frame; a stamp a
    second or more outside that window (none, another clock) or not finite gives the
    receive time, counted."""
    clock = FakeClock(10.0)
    off = 1000.0
    arr = ArrivalStamps(clock, StampClock(clock, off))
    clock.t = 10.5
    assert arr.arrival(stamped(10.2 + off)) == pytest.approx(10.2, abs=1e-9)
    assert arr.arrival(stamped(10.1 + off)) == pytest.approx(10.2, abs=1e-9)  # FIFO
    assert arr.arrival(stamped(10.7 + off)) == 10.5  # not after the read
    assert arr.fallbacks == 0
    for bad in (0.0, 10.5, math.nan, math.inf, 12.0 + off):  # 12.0: over 1 s after the read
        clock.t += 0.01
        assert arr.arrival(stamped(bad)) == clock.t
    assert arr.fallbacks == 5
    clock.t = 20.0
    arr_none = ArrivalStamps(clock, None)
    assert arr_none.arrival(stamped(19.0 + off)) == 20.0


def test_a_queue_seen_empty_bounds_the_arrival_from_below() -> None:
    clock = FakeClock(10.0)
    arr = ArrivalStamps(clock, lambda: clock.t)
    arr.empty(10.3)
    clock.t = 10.4
    assert arr.arrival(stamped(10.25)) == 10.3
    assert arr.arrival(stamped(10.35)) == 10.35
