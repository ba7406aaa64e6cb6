"""A held-up ECU judges its sensor frames at their arrivals, not when it reads them.

The runner drains a scripted bus on an injected clock; the frames are the plant's real
sensor frames (E2E counters, 10 and 20 ms messages), stamped with their arrival as
SocketCAN and udp_multicast stamp the kernel's receive time. A stub core hands them to a
real ``dbc.SensorReceiver`` at the time the runner gives.

Oracle: the receiver's rules (docs/can.md) on the scripted arrival times. An ECU held up
120 ms while the plant kept publishing every 10 ms saw no silence: no "stale", and only
the start-up "resync" of each message. A real 70-80 ms silence of the plant inside the
frames read together after the hold-up is one "stale" and one new "resync" per message
(every gap is past its message's 30 / 60 ms timeout).
"""

from __future__ import annotations

from types import SimpleNamespace

import can
from scripted_bus import FakeClock, ScriptedBus

import dbc
from dbc.codec import sensor_specs
from dbc.types import Sensors
from ecu.runner import EcuRunner

PERIOD_S = 0.010
FRAME_GAP_S = 6e-6
N_MESSAGES = len(sensor_specs())


class ReceiverCore:
    """What the runner uses of an EcuCore's intake: ``feed(msg, now)`` into a receiver."""

    def __init__(self, clock: FakeClock) -> None:
        self.receiver = dbc.SensorReceiver(clock=clock)
        self.monitor = SimpleNamespace(min_interval_s=0.005)

    def feed(self, msg: can.Message, now: float | None = None) -> None:
        self.receiver.feed(msg, now)


def script_bursts(bus: ScriptedBus, periods: int, silent: range = range(0)) -> None:
    """The plant's bursts at k * 10 ms (one encode per period, as the plant publishes);
    the bursts of ``silent`` periods never reach the bus."""
    enc = dbc.SensorEncoder()
    for k in range(periods):
        frames = enc.encode(Sensors(vx_mps=20.0))
        if k in silent:
            continue
        for i, frame in enumerate(frames):
            bus.arrive(k * PERIOD_S + i * FRAME_GAP_S, frame)


def run_with_hold_up(stamps: bool, silent: range = range(0)) -> dict[str, int]:
    """Releases 0.5 ms after each burst; the ECU is held up from the 4th release to 175 ms
    (releases 5-16 never happen), then drains what queued and runs on to 250 ms."""
    clock = FakeClock()
    bus = ScriptedBus(clock)
    core = ReceiverCore(clock)
    runner = EcuRunner(core, bus, period_s=PERIOD_S, clock=clock,  # type: ignore[arg-type]
                       stamp_clock=(lambda: clock.t) if stamps else None)
    script_bursts(bus, 26, silent)
    releases = [k * PERIOD_S + 0.0005 for k in range(5)] + [0.175] + [
        k * PERIOD_S + 0.0005 for k in range(18, 26)]
    for t in releases:
        clock.t = t
        runner._drain(t)
        if t > 0.03:  # (a 20 ms message is accepted from its second frame, at 20-30 ms)
            stale = core.receiver.stale(clock.t)
            assert stale == [], (t, stale)  # fresh at each cycle: its newest burst is recent
    assert runner.arrivals.fallbacks == 0
    return dict(core.receiver.rejects)


def test_a_held_up_ecu_sees_no_silence_where_the_plant_kept_publishing() -> None:
    rejects = run_with_hold_up(stamps=True)
    assert rejects.get("stale", 0) == 0
    assert rejects["resync"] == N_MESSAGES  # start-up only


def test_judged_at_the_read_time_the_same_hold_up_looks_like_a_silence() -> None:
    """The receive-time fallback (a bus with no usable stamps), and the ECU before it took
    the stamps: each message's first frame after the hold-up is 'stale' and only resyncs."""
    rejects = run_with_hold_up(stamps=False)
    assert rejects["stale"] == N_MESSAGES
    assert rejects["resync"] == 2 * N_MESSAGES


def test_a_real_silence_read_after_a_hold_up_is_still_a_silence() -> None:
    """The plant is silent for bursts 5-10 (the 10 ms messages' gap 70 ms, the 20 ms ones'
    80 ms), all of it queued while the ECU is held up: judged at the arrivals, each message
    went stale once and resyncs on its first frame after the silence."""
    rejects = run_with_hold_up(stamps=True, silent=range(5, 11))
    assert rejects["stale"] == N_MESSAGES
    assert rejects["resync"] == 2 * N_MESSAGES
