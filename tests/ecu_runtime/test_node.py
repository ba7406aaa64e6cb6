"""EcuCore's handling of frames it may not send: monitor blocks and missed deadlines.

Oracle: the raw-unit rules of dbc.limits applied to the frames actually released, and
the documented reaction (re-anchor on what was really sent, never blocked for good).
"""

from __future__ import annotations

import numpy as np

import dbc
from dbc import limits
from dbc.types import Sensors
from ecu.calibration import Calibration
from ecu.modes import Mode
from ecu.node import EcuCore
from ecu.options import Options
from ecu.reference import PathReference


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def straight(speed: float = 22.0) -> PathReference:
    s = np.linspace(0.0, 1000.0, 201)
    z = np.zeros_like(s)
    return PathReference(s, s.copy(), z + 0.5, z, z, z + speed)  # 0.5 m to the left


def make_core() -> tuple[EcuCore, Clock, dbc.SensorEncoder]:
    clock = Clock()
    cal = Calibration.load("default")
    core = EcuCore(cal, Options(), straight(), clock=clock)
    return core, clock, dbc.SensorEncoder()


def sensors(x: float) -> Sensors:
    cal = Calibration.load("default")
    return Sensors(vx_mps=22.0, x_m=x, wheel_speed_rad_s=np.full(4, 22.0 / cal.wheel_radius_m),
                   wheel_load_n=cal.static_fz_n)


def run_cycles(core, clock, enc, n, release=True, t0=0.0):
    out = []
    for k in range(n):
        clock.t = t0 + 0.01 * k
        for frame in enc.encode(sensors(22.0 * clock.t)):
            core.feed(frame)
        res = core.cycle(now=clock.t)
        out.append((res, core.release(res, clock.t) if release else core.discard(res)))
    return out


def commands_of(frames):
    return [f for f in frames if f.arbitration_id in dbc.COMMAND_FRAME_IDS]


def test_after_a_monitor_block_later_frames_pass_again() -> None:
    core, clock, enc = make_core()
    run_cycles(core, clock, enc, 20)
    # A second release 1 ms after the last one: the monitor blocks it ("too_often").
    clock.t += 0.001
    res = core.cycle(now=clock.t)
    sent = core.release(res, clock.t)
    assert res.blocked == 4 and commands_of(sent) == []
    later = run_cycles(core, clock, enc, 20, t0=clock.t + 0.01)
    assert all(r.blocked == 0 for r, _ in later)
    assert all(len(commands_of(s)) == 4 for _, s in later)
    assert core.modes.mode is Mode.NORMAL


def test_released_frames_respect_raw_rate_limits_across_a_dropped_cycle() -> None:
    """A discarded cycle is not sent; the next frame is within one step of the last sent."""
    core, clock, enc = make_core()
    history = run_cycles(core, clock, enc, 15)
    history += run_cycles(core, clock, enc, 1, release=False, t0=0.15)
    history += run_cycles(core, clock, enc, 15, t0=0.16)
    last: dict[int, dict[str, int]] = {}
    for _, frames in history:
        for f in commands_of(frames):
            raw = dbc.command_raw(f)
            assert limits.check_command_frame(raw, last.get(f.arbitration_id)) is None
            last[f.arbitration_id] = raw


def test_after_a_rate_violation_block_the_core_reanchors_and_recovers() -> None:
    """A frame over the rate limit (as a limiter bug would make) is blocked; the monitor then
    holds no reference (opendbc style), so without re-anchoring every later frame would be
    blocked as unanchored."""
    core, clock, enc = make_core()
    run_cycles(core, clock, enc, 20)
    clock.t = 0.20
    for frame in enc.encode(sensors(22.0 * clock.t)):
        core.feed(frame)
    res = core.cycle(now=clock.t)
    bad = dbc.frame_from_raw("TorqueCmd_F", {"TrqDem_FL": limits.TORQUE_MAX_RAW,
                                             "TrqDem_FR": 0}, counter=3)
    res.command_frames[0] = bad
    core.release(res, clock.t)
    assert core.monitor.blocked.get("rate", 0) + core.monitor.blocked.get("magnitude", 0) >= 1
    later = run_cycles(core, clock, enc, 10, t0=0.21)
    assert all(r.blocked == 0 for r, _ in later), core.monitor.blocked


def test_sent_record_equals_decoding_the_released_frames_again() -> None:
    """What the core records as sent per actuator (from the monitor's decoded values) is
    what ``_note_sent_reference`` finds decoding the allowed frames again, cycle by cycle,
    through blocks (too often, over the rate) and a dropped cycle."""
    core, clock, enc = make_core()
    twin_t, twin_s = np.zeros(4), np.zeros(4)
    for k in range(60):
        clock.t = 0.01 * k
        for frame in enc.encode(sensors(22.0 * clock.t)):
            core.feed(frame)
        res = core.cycle(now=clock.t)
        if k == 30:
            res.command_frames[0] = dbc.frame_from_raw(
                "TorqueCmd_F", {"TrqDem_FL": limits.TORQUE_MAX_RAW, "TrqDem_FR": 0}, counter=3)
        if k == 40:
            core.discard(res)
            continue
        allowed = core.monitor.check(res.command_frames, clock.t if k != 50 else None)
        saved = core._sent_torque_nm, core._sent_steer_rad
        core._sent_torque_nm, core._sent_steer_rad = twin_t, twin_s
        core._note_sent_reference(allowed)
        core._sent_torque_nm, core._sent_steer_rad = saved
        core._note_sent(allowed)
        np.testing.assert_array_equal(core._sent_torque_nm, twin_t)
        np.testing.assert_array_equal(core._sent_steer_rad, twin_s)
        if len(allowed) != len(res.command_frames):
            core.monitor.reset(core._sent_torque_nm, core._sent_steer_rad)
            core.controller.limiter.reset(core._sent_torque_nm, core._sent_steer_rad)
    assert core.monitor.blocked


def _frames(frames) -> list[tuple[int, bytes]]:
    return [(f.arbitration_id, bytes(f.data)) for f in frames]


def _core_state(core: EcuCore) -> tuple:
    c = core.counters
    return (c.cycles, c.overruns, dict(c.mode_cycles), core.modes.mode, core.modes.stale_cycles,
            core._solver_status, core._solver_iterations, core._feedback_verdict,
            core.controller.limiter.raw, core.summary())


def test_cycle_equals_cycle_reference(monkeypatch) -> None:
    """``cycle`` against ``cycle_reference`` (the plain form, the oracle) on two cores fed
    the same frames through start-up, normal cycles, overruns, a sensor outage into SAFE
    and back: the same frames (status step time from one fake clock), results and state
    after every cycle."""
    import ecu.node as node

    ticks = iter(range(10**6))
    fake = lambda: next(ticks) * 2.0**-16  # noqa: E731  (exact steps: equal differences)
    monkeypatch.setattr(node.time, "perf_counter", fake)
    fast, clock, enc = make_core()
    ref, ref_clock, ref_enc = make_core()
    for k in range(260):
        t = 0.01 * k
        clock.t = ref_clock.t = t
        outage = 40 <= k < 60  # no sensor frames: stale, then SAFE (recovery after 1 s)
        if not outage:
            for core, e in ((fast, enc), (ref, ref_enc)):
                for frame in e.encode(sensors(22.0 * t)):
                    core.feed(frame)
        overrun = k in (20, 21, 150)
        a = fast.cycle(now=t, overrun_last_cycle=overrun)
        b = ref.cycle_reference(now=t, overrun_last_cycle=overrun)
        assert _frames(a.command_frames) == _frames(b.command_frames), k
        assert _frames(a.status_frames) == _frames(b.status_frames), k
        assert (a.mode, a.step_us, a.commands is None, a.output is None, a.sensors is None) == (
            b.mode, b.step_us, b.commands is None, b.output is None, b.sensors is None), k
        assert _frames(fast.release(a, t)) == _frames(ref.release(b, t)), k
        assert _core_state(fast) == _core_state(ref), k
    assert {"normal", "safe"} <= set(fast.counters.mode_cycles)
