"""The real-time ECU's intake of a sensor burst, on an injected clock and a scripted bus.

Oracle: the arrival times scripted into the fake bus. A cycle's computation may start
at the arrival of the burst's last expected frame (no idle wait after a complete burst);
a missing or late frame falls back to the idle rule (``burst_idle_s`` after the last
sensor frame), bounded by ``burst_wait_s`` after the release.
"""

from __future__ import annotations

from types import SimpleNamespace

import can
import pytest
from scripted_bus import FakeClock, ScriptedBus

import dbc
from dbc.codec import sensor_specs
from ecu.runner import EcuRunner, SensorBurst, burst_phase

PERIOD_S = 0.010
SPECS = sensor_specs()
FAST = [s.frame_id for s in SPECS if s.cycle_time_s == pytest.approx(PERIOD_S)]
SLOW = [s.frame_id for s in SPECS if s.cycle_time_s == pytest.approx(2 * PERIOD_S)]
FRAME_GAP_S = 6e-6
COMMANDS = sorted(dbc.COMMAND_FRAME_IDS)


class StubCore:
    """What the runner uses of an EcuCore: feed, and cycles that send command frames."""

    def __init__(self, clock: FakeClock | None = None) -> None:
        self.clock = clock
        self.fed: list[int] = []
        self.fed_at: list[tuple[float, int]] = []
        self.monitor = SimpleNamespace(min_interval_s=0.005)

    def feed(self, msg: can.Message, now: float | None = None) -> None:
        self.fed.append(msg.arbitration_id)
        if self.clock is not None:
            self.fed_at.append((self.clock.t, msg.arbitration_id))

    def cycle(self, now: float, overrun_last_cycle: bool) -> SimpleNamespace:
        return SimpleNamespace(step_us=0.0, command_frames=COMMANDS)

    def release(self, result: SimpleNamespace, now: float) -> list[can.Message]:
        return [can.Message(arbitration_id=fid) for fid in result.command_frames]

    def discard(self, result: SimpleNamespace) -> list[can.Message]:
        return []


def burst_ids(k: int) -> list[int]:
    """The frames of burst k as the plant sends them: every 10 ms message, and each
    20 ms message in every other burst."""
    return FAST + (SLOW if k % 2 == 0 else [])


def make_runner() -> tuple[EcuRunner, ScriptedBus, FakeClock, StubCore]:
    clock = FakeClock()
    bus = ScriptedBus(clock)
    core = StubCore()
    runner = EcuRunner(core, bus, period_s=PERIOD_S, clock=clock)  # type: ignore[arg-type]
    return runner, bus, clock, core


def send_burst(bus: ScriptedBus, t: float, ids: list[int], skip: int | None = None,
               late: dict[int, float] | None = None) -> float:
    """Script one burst from ``t``; returns the arrival of its last frame."""
    last = t
    for i, fid in enumerate(ids):
        if fid == skip:
            continue
        arrival = t + i * FRAME_GAP_S + (late or {}).get(fid, 0.0)
        bus.arrive(arrival, fid)
        last = max(last, arrival)
    return last


def drain_at(runner: EcuRunner, clock: FakeClock, t_release: float) -> float:
    clock.t = t_release
    runner._drain(t_release)
    return clock.t


def warm(runner: EcuRunner, bus: ScriptedBus, clock: FakeClock, bursts: int = 3) -> int:
    for k in range(bursts):
        t = k * PERIOD_S
        send_burst(bus, t, burst_ids(k))
        drain_at(runner, clock, t)
    return bursts


def test_sensor_burst_expects_each_message_at_its_own_rate() -> None:
    burst = SensorBurst({0x1: 0.010, 0x2: 0.020}, PERIOD_S)
    burst.begin(0.0)
    assert not burst.received(0x1, 0.0001)  # no history yet: completeness unknown
    assert not burst.received(0x2, 0.0002)
    burst.begin(0.010)  # both were seen; the 20 ms message only 10 ms ago
    assert burst.received(0x1, 0.0101)
    burst.begin(0.020)  # now the 20 ms message is due too
    assert not burst.received(0x1, 0.0201)
    assert burst.received(0x2, 0.0202)
    burst.begin(0.030)
    assert not burst.received(0x7, 0.0301)  # not a sensor message of this table
    assert burst.received(0x1, 0.0302)


def test_complete_burst_starts_the_cycle_at_its_last_frame() -> None:
    runner, bus, clock, core = make_runner()
    k = warm(runner, bus, clock)
    for j in (k, k + 1):  # with and without the 20 ms messages
        t = j * PERIOD_S
        last = send_burst(bus, t, burst_ids(j))
        assert drain_at(runner, clock, t) == pytest.approx(last, abs=1e-12)
        assert runner._burst_complete
    assert core.fed[-len(burst_ids(k + 1)):] == burst_ids(k + 1)


def test_missing_frame_falls_back_to_the_idle_rule() -> None:
    runner, bus, clock, _ = make_runner()
    k = warm(runner, bus, clock)
    t = k * PERIOD_S
    ids = burst_ids(k)
    last = send_burst(bus, t, ids, skip=ids[3])
    assert drain_at(runner, clock, t) == pytest.approx(last + runner.burst_idle_s, abs=1e-12)
    assert not runner._burst_complete


def test_frame_delayed_within_the_idle_time_is_waited_for() -> None:
    runner, bus, clock, core = make_runner()
    k = warm(runner, bus, clock)
    t = k * PERIOD_S
    ids = burst_ids(k)
    delay = 0.5 * runner.burst_idle_s
    last = send_burst(bus, t, ids, late={ids[-1]: delay})
    assert drain_at(runner, clock, t) == pytest.approx(last, abs=1e-12)
    assert runner._burst_complete and core.fed[-1] == ids[-1]


def test_frame_delayed_past_the_idle_time_waits_for_the_next_cycle() -> None:
    runner, bus, clock, core = make_runner()
    k = warm(runner, bus, clock)
    t = k * PERIOD_S
    ids = burst_ids(k)
    delay = 5 * runner.burst_idle_s
    send_burst(bus, t, ids, late={ids[-1]: delay})
    end = drain_at(runner, clock, t)
    previous = t + (len(ids) - 2) * FRAME_GAP_S
    assert end == pytest.approx(previous + runner.burst_idle_s, abs=1e-12)
    assert ids[-1] not in core.fed[-(len(ids) - 1):]
    # the next release takes it first, with the next burst
    t_next = t + PERIOD_S
    send_burst(bus, t_next, burst_ids(k + 1))
    drain_at(runner, clock, t_next)
    assert core.fed[-len(burst_ids(k + 1)) - 1] == ids[-1]


def test_silent_plant_is_waited_for_no_longer_than_the_burst_wait() -> None:
    runner, bus, clock, _ = make_runner()
    k = warm(runner, bus, clock)
    t = k * PERIOD_S
    assert drain_at(runner, clock, t) == pytest.approx(t + runner.burst_wait_s, abs=1e-12)


def test_release_before_the_burst_takes_its_frames_as_they_come() -> None:
    """With the release phased at the burst's start, a burst that comes a little late
    is waited for and taken frame by frame, ending at its last frame."""
    runner, bus, clock, _ = make_runner()
    k = warm(runner, bus, clock)
    t = k * PERIOD_S
    last = send_burst(bus, t + 0.0003, burst_ids(k))
    assert drain_at(runner, clock, t) == pytest.approx(last, abs=1e-12)


def test_echoes_of_sent_frames_are_taken_before_the_next_release() -> None:
    """On a bus that hands the sender its own frames back, the echoes of a cycle's
    commands are fed in that cycle's slack: each release finds only its sensor burst."""
    clock = FakeClock()
    bus = ScriptedBus(clock, echo=True)
    core = StubCore(clock)
    runner = EcuRunner(core, bus, period_s=PERIOD_S, clock=clock,  # type: ignore[arg-type]
                       sleep=lambda dt: setattr(clock, "t", clock.t + dt))
    for k in range(20):
        send_burst(bus, k * PERIOD_S, burst_ids(k))
    stats = runner.run(duration_s=0.115)  # releases 0.04-0.11 s
    assert stats.cycles == 8 and stats.overruns == 0 and stats.complete_bursts == 8
    releases = sorted({round(t / PERIOD_S) * PERIOD_S for t, fid in core.fed_at
                       if fid in dbc.SENSOR_FRAME_IDS and t >= 0.05})
    echoes = [t for t, fid in core.fed_at if fid in dbc.COMMAND_FRAME_IDS]
    assert len(echoes) == 8 * len(COMMANDS)
    for t_release in releases:
        first = next(fid for t, fid in core.fed_at if t >= t_release)
        assert first in dbc.SENSOR_FRAME_IDS, (t_release, hex(first))


def test_summary_event_times_are_seconds_since_the_first_release() -> None:
    """The core stamps the first foreign frame and the first feedback mismatch on the
    runner's (monotonic) clock; the summary gives them as run time, as lockstep does.
    Oracle: bursts scripted from t = 0 every 10 ms; the alignment watches five bursts and
    releases at the start of the fifth (phase 0, the clock at its first frame): 0.04 s."""

    class EventCore(StubCore):
        def summary(self) -> dict:
            return {"foreign_first_seen_s": 0.0731, "feedback_first_mismatch_s": None,
                    "own_command_echoes": 7}

    clock = FakeClock()
    bus = ScriptedBus(clock)
    runner = EcuRunner(EventCore(), bus, period_s=PERIOD_S, clock=clock,  # type: ignore[arg-type]
                       sleep=lambda dt: setattr(clock, "t", clock.t + dt))
    for k in range(12):
        send_burst(bus, k * PERIOD_S, burst_ids(k))
    runner.run(duration_s=0.03)
    s = runner.summary()
    assert s["foreign_first_seen_s"] == pytest.approx(0.0331, abs=1e-12)
    assert s["feedback_first_mismatch_s"] is None
    assert s["own_command_echoes"] == 7


@pytest.mark.parametrize(("starts_ms", "phase_ms"), [
    ([0.0, 10.0, 20.0, 30.0, 40.0], 0.0),
    ([0.3, 10.1, 20.4, 30.2, 40.6], 0.1),  # the least delayed burst sets the phase
    # a plant catching up after a stall: its second burst 7 ms late wraps to -3 ms
    ([0.0, 16.95, 30.04, 40.07, 49.88], -0.12),
    ([2.0], 2.0),
])
def test_burst_phase_is_the_earliest_of_the_bursts_that_agree(starts_ms: list[float],
                                                              phase_ms: float) -> None:
    """Oracle: the scripted start times; delays are only ever positive, so a burst that
    wraps to look 3 ms early (7 ms late) is not the schedule's phase. (The last case is
    what a loaded machine gave: the earliest-of-all rule released 7.7 ms after every
    burst for the whole run.)"""
    phase = burst_phase([t * 1e-3 for t in starts_ms], PERIOD_S)
    assert phase == pytest.approx(phase_ms * 1e-3, abs=1e-12)


def test_a_late_burst_during_the_alignment_does_not_shift_the_schedule() -> None:
    """Bursts every 10 ms from t = 0, the second one 7 ms late: every release still comes
    at its burst's start, so each cycle computes on the burst of its own period.
    Oracle: the scripted arrival times."""
    clock = FakeClock()
    bus = ScriptedBus(clock)
    core = StubCore(clock)
    runner = EcuRunner(core, bus, period_s=PERIOD_S, clock=clock,  # type: ignore[arg-type]
                       sleep=lambda dt: setattr(clock, "t", clock.t + dt))
    for k in range(20):
        send_burst(bus, k * PERIOD_S + (0.007 if k == 1 else 0.0), burst_ids(k))
    stats = runner.run(duration_s=0.125)  # releases 0.05-0.12 s
    # five burst starts seen (0, 17, 30, 40, 50 ms: the 20 ms burst follows the late one
    # within half a period): the first release at the fifth, on the bursts' phase
    assert runner._t0_s == pytest.approx(0.05, abs=1e-9)
    assert stats.cycles == 8 and stats.complete_bursts == 8


def test_the_ecu_ends_with_the_plant_s_last_burst() -> None:
    """The plant publishes at 0, 10, ..., 120 ms for a 0.12 s run; the ECU given the same
    duration computes on each burst from its first release (the fifth, 40 ms) to the
    plant's last, and none of its cycles goes without sensor data (counted from its first
    release it would outlive the plant by 40 ms: four cycles without a burst at the end of
    every run). Oracle: the scripted bursts."""
    clock = FakeClock()
    bus = ScriptedBus(clock)
    runner = EcuRunner(StubCore(clock), bus, period_s=PERIOD_S, clock=clock,  # type: ignore[arg-type]
                       sleep=lambda dt: setattr(clock, "t", clock.t + dt))
    for k in range(13):
        send_burst(bus, k * PERIOD_S, burst_ids(k))
    stats = runner.run(duration_s=0.12)
    assert stats.cycles == 9 and stats.complete_bursts == 9
