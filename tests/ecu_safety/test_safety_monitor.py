"""Safety monitor on encoded command frames at the exact raw boundaries, and its resets.

Oracle: the raw-unit limits of dbc.limits (Table I in LSBs) applied to frames built from raw
integers (dbc.frame_from_raw): the limit passes, one LSB beyond is blocked and counted.
"""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
from dbc.codec import frame_from_raw
from ecu.safety import SafetyMonitor


def _tq(fl: int, fr: int = 0) -> can.Message:
    return frame_from_raw("TorqueCmd_F", {"TrqDem_FL": fl, "TrqDem_FR": fr})


def _st(rl: int, rr: int = 0) -> can.Message:
    return frame_from_raw("SteerCmd_R", {"StrDem_RL": rl, "StrDem_RR": rr})


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize(("make", "max_raw", "rate_raw"), [(_tq, 12500, 5000), (_st, 3500, 50)])
def test_rate_boundary(make, max_raw: int, rate_raw: int, sign: int) -> None:
    """From the initial reference 0: a step of exactly the rate passes, one LSB more blocks."""
    mon = SafetyMonitor()
    assert mon.check([make(sign * rate_raw)]) != []
    mon = SafetyMonitor()
    assert mon.check([make(sign * (rate_raw + 1))]) == []
    assert mon.blocked == {"rate": 1}


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize(("make", "max_raw", "rate_raw"), [(_tq, 12500, 5000), (_st, 3500, 50)])
def test_magnitude_boundary(make, max_raw: int, rate_raw: int, sign: int) -> None:
    """Ramping up in allowed steps reaches exactly the magnitude limit; one LSB more blocks."""
    mon = SafetyMonitor()
    v = 0
    while v != sign * max_raw:
        v = sign * min(max_raw, abs(v) + rate_raw)
        assert mon.check([make(v)]), v
    assert mon.check([make(sign * (max_raw + 1))]) == []
    assert mon.blocked == {"magnitude": 1}


def test_rate_is_relative_to_last_allowed_frame_per_actuator() -> None:
    """A blocked frame does not move the reference; the second signal is checked too."""
    mon = SafetyMonitor()
    assert mon.check([_tq(5000, -5000)])
    assert mon.check([_tq(10000, -10000)])
    assert mon.check([_tq(10000, -4999)]) == []  # FR one LSB beyond its rate (upward)
    assert mon.blocked == {"rate": 1}


def test_violation_drops_references_until_reset() -> None:
    """After a block, both actuators of that frame are unanchored: their frames are blocked
    ("unanchored") until reset(measured); other frames are unaffected."""
    mon = SafetyMonitor()
    assert mon.check([_tq(5001)]) == []
    assert mon.check([_tq(0)]) == [] and mon.blocked["unanchored"] == 1
    assert mon.check([_st(10)])  # steering frames still pass
    mon.reset(torque_nm=[300.0, 0.0, 0.0, 0.0], steer_rad=np.radians([0, 0, 0.1, 0]))
    assert mon.references()["TrqDem_FL"] == 3000
    assert mon.check([_tq(8000)])  # within 5000 of the measured 300 Nm
    assert mon.check([_tq(13001)]) == []  # 8000 + 5001


def test_reset_clamps_and_handles_nan() -> None:
    """Measured values beyond the limit anchor at the limit, NaN at 0; reset() -> all 0."""
    mon = SafetyMonitor()
    mon.reset(torque_nm=[2000.0, math.nan, 0, 0], steer_rad=np.radians([-50, 0, 0, 0]))
    ref = mon.references()
    assert (ref["TrqDem_FL"], ref["TrqDem_FR"], ref["StrDem_FL"]) == (12500, 0, -3500)
    mon.reset()
    assert set(mon.references().values()) == {0}


def test_duplicate_and_too_often() -> None:
    """Same ID twice in one check is blocked; with a clock, a frame sooner than half a period
    after the last allowed one is blocked; exactly half a period passes."""
    mon = SafetyMonitor()
    assert len(mon.check([_tq(1), _tq(2)], now=0.0)) == 1
    assert mon.blocked == {"duplicate": 1}
    assert mon.check([_tq(3)], now=0.0049) == []
    assert mon.blocked["too_often"] == 1
    assert mon.check([_tq(3)], now=0.005)
    assert mon.references()["TrqDem_FL"] == 3


def test_malformed_and_other_frames() -> None:
    """Wrong length or unknown IDs are blocked; the status frame passes untouched."""
    mon = SafetyMonitor()
    (status,) = dbc.StatusEncoder().encode(dbc.EcuStatus())
    short = can.Message(arbitration_id=0x100, data=bytes(5), is_extended_id=False)
    other = can.Message(arbitration_id=0x110, data=bytes(8), is_extended_id=False)
    ext = can.Message(arbitration_id=0x100, data=bytes(6), is_extended_id=True)
    assert mon.check([status, short, other, ext]) == [status]
    assert mon.blocked == {"length": 1, "unknown_id": 2}


def test_encoded_limit_commands_pass() -> None:
    """The codec's own frames for commands at the limits pass once ramped to."""
    mon = SafetyMonitor()
    mon.reset(torque_nm=[1250, -1250, 1250, -1250], steer_rad=np.radians([35, -35, 35, -35]))
    cmds = dbc.Commands(torque_nm=np.array([1250.0, -1250.0, 1250.0, -1250.0]),
                        steer_rad=np.radians([35.0, -35.0, 35.0, -35.0]))
    frames = dbc.CommandEncoder().encode(cmds)
    assert mon.check(frames) == frames


def test_allowed_values_are_the_allowed_frames_decoded() -> None:
    """``allowed_values`` after every check: ``dbc.command_values`` of each allowed command
    frame, in order (the oracle: the codec's own unpacking), over a random stream of
    in-range, over-the-limit, malformed, status and foreign frames."""
    rng = np.random.default_rng(7)
    mon = SafetyMonitor()
    status = dbc.StatusEncoder().encode(dbc.EcuStatus())[0]
    for _ in range(300):
        frames = []
        for _ in range(int(rng.integers(0, 6))):
            kind = int(rng.integers(0, 6))
            if kind == 0:
                frames.append(_tq(int(rng.integers(-14000, 14000)), int(rng.integers(-3000, 3000))))
            elif kind == 1:
                frames.append(_st(int(rng.integers(-60, 60)), int(rng.integers(-4000, 4000))))
            elif kind == 2:
                frames.append(status)
            elif kind == 3:
                frames.append(can.Message(arbitration_id=0x7FF, data=b"\x00" * 8,
                                          is_extended_id=False))
            elif kind == 4:
                good = _tq(int(rng.integers(-100, 100)))
                frames.append(can.Message(arbitration_id=good.arbitration_id,
                                          data=bytes(good.data)[:-1], is_extended_id=False))
            else:
                frames.append(_tq(int(rng.integers(-100, 100))))
        if rng.random() < 0.2:
            mon.reset()
        out = mon.check(frames)
        expected = [(f.arbitration_id, dbc.command_values(f)) for f in out
                    if f.arbitration_id in dbc.COMMAND_FRAME_IDS]
        assert mon.allowed_values == expected


def _monitor_state(mon: SafetyMonitor) -> tuple:
    return (mon.references(), dict(mon._last_t), dict(mon.blocked), mon.passed,
            list(mon.allowed_values))


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_check_equals_check_reference(data) -> None:
    """``check``'s one-pass judgement against ``check_reference`` (``_check_one`` frame by
    frame, the oracle): bursts of command frames near and beyond the limits, duplicates,
    frames too soon, unanchored actuators after a block, resets, status and unknown IDs,
    wrong lengths, frame types and data types; the same frames allowed and the same state
    after every burst."""
    fast, ref = SafetyMonitor(), SafetyMonitor()
    specs = dbc.codec.command_specs()
    t = 0.0
    for _ in range(data.draw(st.integers(1, 40), label="bursts")):
        t += data.draw(st.sampled_from([0.0, 0.002, 0.005, 0.0049, 0.01, 0.01, 0.02]))
        now = data.draw(st.sampled_from([t, t, t, None]))
        burst = []
        for _ in range(data.draw(st.integers(0, 6))):
            spec = data.draw(st.sampled_from(specs))
            names = [s.name for s in spec.signals]
            max_raw, rate_raw = dbc.limits.COMMAND_SIGNAL_LIMITS[names[0]]
            refs = fast.references()
            vals = {}
            for n in names:
                base = refs[n] if refs[n] is not None else 0
                vals[n] = int(np.clip(base + data.draw(st.integers(-rate_raw - 1, rate_raw + 1)),
                                      -max_raw - 1, max_raw + 1))
            msg = frame_from_raw(spec.name, vals)
            kind = data.draw(st.sampled_from(["ok"] * 6 + ["status", "unknown", "length",
                                                            "extended", "remote", "bytes"]))
            if kind == "status":
                msg = dbc.StatusEncoder().encode(dbc.types.EcuStatus())[0]
            elif kind == "unknown":
                msg.arbitration_id = 0x1F0
            elif kind == "length":
                msg.data = msg.data[:-1]
            elif kind == "extended":
                msg.is_extended_id = True
            elif kind == "remote":
                msg.is_remote_frame = True
            elif kind == "bytes":
                msg.data = bytes(msg.data)
            burst.append(msg)
        assert fast.check(burst, now) == ref.check_reference(burst, now)
        assert _monitor_state(fast) == _monitor_state(ref)
        if data.draw(st.integers(0, 9)) == 0:
            torque = data.draw(st.lists(st.floats(-2000, 2000), min_size=4, max_size=4))
            fast.reset(torque, None)
            ref.reset(torque, None)
