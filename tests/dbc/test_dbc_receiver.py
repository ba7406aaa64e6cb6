"""E2E and receiver checks against hostile input: each rejected with its reason, counted,
nothing raises.

Oracles: crccheck's Crc8SaeJ1850 (independent of the codec's tabulated fast path) and the
documented receiver rules of dbc/receivers.py and docs/can.md (counter delta
1..MAX_COUNTER_DELTA, timeout TIMEOUT_CYCLES x cycle time, resync on two consecutive frames).
"""

from __future__ import annotations

import can
import pytest
from crccheck.crc import Crc8SaeJ1850
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
from dbc import e2e
from dbc.codec import frame_from_raw, sensor_specs, spec_by_name

REASONS = {"frame_type", "unknown_id", "length", "crc", "counter", "resync", "range", "stale",
           "malformed"}


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 0xFFFF), st.binary(max_size=8))
def test_crc_matches_crccheck(data_id: int, payload: bytes) -> None:
    """Fast path == crccheck over [DataID low, DataID high] + payload."""
    expected = Crc8SaeJ1850.calc(bytes((data_id & 0xFF, data_id >> 8)) + payload)
    assert e2e.e2e_crc(data_id, payload) == expected


def test_crc_catalogue_check_value() -> None:
    """CRC-8/SAE-J1850 of b'123456789' is 0x4B (reveng catalogue)."""
    assert Crc8SaeJ1850.calc(b"123456789") == 0x4B
    assert e2e.crc8_from_register(0xFF, b"123456789") == 0x4B


def _imu(counter: int, ax: int = 0) -> can.Message:
    return frame_from_raw("IMU_Accel", {"Ax": ax, "Ay": 0, "Az": 0}, counter)


def _rx(t: list[float]) -> dbc.SensorReceiver:
    return dbc.SensorReceiver(clock=lambda: t[0])


def test_data_id_is_folded_in() -> None:
    """The same payload under another message's Data ID fails the CRC."""
    good = _imu(0)
    forged = can.Message(arbitration_id=spec_by_name("IMU_Rate").frame_id, data=good.data,
                         is_extended_id=False)
    rx = _rx([0.0])
    assert rx.feed(_imu(14)) == (False, "resync")  # the reference
    assert rx.feed(good) == (True, None)
    assert rx.feed(forged) == (False, "crc")


@pytest.mark.parametrize("byte", range(8))
def test_any_flipped_byte_fails_crc(byte: int) -> None:
    """A single corrupted byte anywhere (CRC byte included) is caught."""
    msg = _imu(3, ax=1234)
    msg.data[byte] ^= 0x10
    rx = _rx([0.0])
    assert rx.feed(msg) == (False, "crc")
    assert rx.rejects == {"crc": 1}


def test_wrong_length_and_frame_types() -> None:
    """Short, long, remote, error and extended frames and unknown IDs are each rejected."""
    rx = _rx([0.0])
    good = _imu(0)
    short = can.Message(arbitration_id=good.arbitration_id, data=good.data[:7],
                        is_extended_id=False)
    assert rx.feed(short) == (False, "length")
    long_dlc = can.Message(arbitration_id=0x121, data=bytes(8), is_extended_id=False)
    assert rx.feed(long_dlc) == (False, "length")
    remote = can.Message(arbitration_id=0x110, is_remote_frame=True, dlc=8, is_extended_id=False)
    assert rx.feed(remote) == (False, "frame_type")
    err = can.Message(arbitration_id=0x110, is_error_frame=True, is_extended_id=False)
    assert rx.feed(err) == (False, "frame_type")
    ext = can.Message(arbitration_id=0x110, data=good.data, is_extended_id=True)
    assert rx.feed(ext) == (False, "unknown_id")
    assert rx.feed(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False)) == (
        False, "unknown_id")
    assert rx.feed(None) == (False, "malformed")  # type: ignore[arg-type]
    assert rx.rejects == {"length": 2, "frame_type": 2, "unknown_id": 2, "malformed": 1}
    assert rx.accepted == 0


def test_foreign_direction_is_ignored_not_rejected() -> None:
    """A valid command frame on the ECU's sensor receiver is not a fault: counted as ignored."""
    rx = _rx([0.0])
    (cmd, *_rest) = dbc.CommandEncoder().encode(dbc.Commands())
    assert rx.feed(cmd) == (False, "not_mine")
    assert rx.ignored == 1 and rx.rejects == {}


def test_counter_rules() -> None:
    """Repeat rejected; delta 1..MAX accepted; a bigger jump rejected and the reference kept;
    15 invalid."""
    assert dbc.MAX_COUNTER_DELTA == 2
    rx = _rx([0.0])
    assert rx.feed(_imu(12)) == (False, "resync")  # first frame: only the reference
    assert rx.feed(_imu(12)) == (False, "counter")  # repeat of the reference
    assert rx.feed(_imu(13)).accepted  # delta 1 from the reference
    assert rx.feed(_imu(13)) == (False, "counter")  # repeated
    assert rx.feed(_imu(14)).accepted  # delta 1
    assert rx.feed(_imu(1)).accepted  # delta 2 across the wrap (14 -> 0 -> 1)
    assert rx.feed(_imu(4)) == (False, "counter")  # delta 3: jump
    assert rx.feed(_imu(5)) == (False, "counter")  # the jumped frame moved nothing
    assert rx.feed(_imu(2)).accepted  # delta 1 from the kept reference
    bad = frame_from_raw("IMU_Accel", {"Ax": 0, "Ay": 0, "Az": 0}, 0)
    bad.data[1] = (bad.data[1] & 0xF0) | 0x0F
    bad.data[0] = e2e.e2e_crc(spec_by_name("IMU_Accel").data_id, bytes(bad.data[1:]))
    assert rx.feed(bad) == (False, "counter")  # 15 is never valid
    assert rx.rejects == {"resync": 1, "counter": 5}


def test_start_up_needs_two_consecutive_frames() -> None:
    """At start a frame only sets the reference; the next one with a step 1..MAX is accepted,
    a jump is rejected and leaves the reference."""
    t = [0.0]
    rx = _rx(t)
    assert rx.feed(_imu(5)) == (False, "resync")
    assert rx.last_rx_time("IMU_Accel") is None and rx.raw_values("IMU_Accel") is None
    t[0] = 0.01
    assert rx.feed(_imu(8)) == (False, "counter")  # delta 3 from the reference
    t[0] = 0.02
    assert rx.feed(_imu(10)) == (False, "counter")  # delta 5: the reference stayed at 5
    assert rx.feed(_imu(7)).accepted  # delta 2 from the kept reference
    assert rx.last_rx_time("IMU_Accel") == 0.02


@pytest.mark.parametrize(("dt_s", "accepted"), [(0.030, True), (0.0301, False)])
def test_reference_ages_out_at_the_timeout_exactly(dt_s: float, accepted: bool) -> None:
    """The in-sequence frame exactly one timeout (30 ms) after the reference is accepted; a
    later one only sets a new reference."""
    t = [0.0]
    rx = _rx(t)
    rx.feed(_imu(0))
    t[0] = dt_s
    res = rx.feed(_imu(1))
    assert res == ((True, None) if accepted else (False, "resync"))


def test_stuck_counter_is_never_accepted() -> None:
    """A sender repeating one counter (valid CRC) is rejected forever: the reference ages
    out every 30 ms and is set again by the stuck frame, never accepted; the message goes
    stale once."""
    t = [0.0]
    rx = _rx(t)
    rx.feed(_imu(3))
    t[0] = 0.01
    assert rx.feed(_imu(4)).accepted
    for k in range(2, 60):  # 580 ms of counter 4
        t[0] = 0.01 * k
        assert not rx.feed(_imu(4)).accepted
    assert rx.rejects["stale"] == 1 and rx.rejects["resync"] >= 10
    assert "IMU_Accel" in rx.stale()
    t[0] = 1.0
    assert rx.feed(_imu(4)) == (False, "resync")  # a stuck frame long after: the reference
    t[0] = 1.01
    assert rx.feed(_imu(5)).accepted  # the sender recovers: in sequence with the stuck frame


def test_freshness_timeout_and_resync() -> None:
    """Stale after 3 cycles (30 ms for a 10 ms frame, 60 ms for 20 ms); counted once; after
    the silence a frame only sets the reference, the next in sequence is accepted."""
    t = [0.0]
    rx = _rx(t)
    enc = dbc.SensorEncoder()
    for msg in enc.encode(dbc.Sensors(), force_all=True) + enc.encode(dbc.Sensors(),
                                                                          force_all=True):
        rx.feed(msg)
    assert rx.value() is not None and rx.stale(now=0.030) == []
    stale = rx.stale(now=0.0301)
    assert "IMU_Accel" in stale and "SUSP_Travel" not in stale
    assert "SUSP_Travel" in rx.stale(now=0.0601)
    n_stale = rx.rejects["stale"]
    assert n_stale == len(sensor_specs())
    rx.stale(now=0.07)
    assert rx.rejects["stale"] == n_stale  # once per silence
    t[0] = 0.5
    assert rx.feed(_imu(9)) == (False, "resync")  # counter 9 after 1: only the reference
    assert rx.rejects["stale"] == n_stale  # the silence was counted already
    assert rx.last_rx_time("IMU_Accel") == 0.0
    t[0] = 0.51
    assert rx.feed(_imu(10)).accepted
    assert rx.last_rx_time("IMU_Accel") == 0.51
    assert "IMU_Accel" not in rx.stale(now=0.51)


def test_silence_seen_first_by_feed_is_counted_once() -> None:
    """A silence noticed by the next frame (no stale() poll in between) counts one "stale"."""
    t = [0.0]
    rx = _rx(t)
    rx.feed(_imu(0))
    t[0] = 0.01
    rx.feed(_imu(1))
    t[0] = 0.0401
    assert rx.feed(_imu(2)) == (False, "resync")
    assert rx.rejects["stale"] == 1
    rx.stale()
    t[0] = 0.0501
    assert rx.feed(_imu(3)).accepted
    assert rx.rejects == {"resync": 2, "stale": 1}


def test_never_received_is_stale_and_value_none() -> None:
    """Before every message has been seen once there is no Sensors value."""
    rx = _rx([0.0])
    assert rx.value() is None and len(rx.stale()) == len(sensor_specs())
    rx.feed(_imu(0))
    rx.feed(_imu(1))
    assert rx.last_rx_time("IMU_Accel") == 0.0
    assert rx.value() is None and rx.last_rx_time("IMU_Rate") is None


@pytest.mark.parametrize("spec", sensor_specs(), ids=lambda s: s.name)
def test_out_of_range_raw_is_rejected(spec) -> None:
    """One raw step beyond [min|max] of any signal (where the bits allow it) -> "range";
    exactly at the range is accepted."""
    base = {s.name: max(s.raw_min, min(s.raw_max, 0)) for s in spec.signals}
    for sig in spec.signals:
        cm = spec.message.get_signal_by_name(sig.name)
        top = (1 << (cm.length - 1)) - 1 if cm.is_signed else (1 << cm.length) - 1
        bottom = -(1 << (cm.length - 1)) if cm.is_signed else 0
        for edge, beyond in ((sig.raw_max, sig.raw_max + 1), (sig.raw_min, sig.raw_min - 1)):
            rx = _rx([0.0])
            rx.feed(frame_from_raw(spec.name, base, 0))  # the counter reference
            assert rx.feed(frame_from_raw(spec.name, {**base, sig.name: edge}, 1)).accepted
            if bottom <= beyond <= top:
                rx = _rx([0.0])
                res = rx.feed(frame_from_raw(spec.name, {**base, sig.name: beyond}, 1))
                assert res == (False, "range"), sig.name


@settings(max_examples=400, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.one_of(st.sampled_from(sorted(dbc.SENSOR_FRAME_IDS | dbc.COMMAND_FRAME_IDS)),
                      st.integers(0, 0x1FFFFFFF)),
            st.binary(max_size=8), st.booleans(), st.booleans(), st.booleans(),
        ),
        max_size=40,
    )
)
def test_random_frames_never_raise_and_are_all_accounted(frames) -> None:
    """Random IDs, lengths, payloads and flags: every frame accepted, ignored or rejected with a
    documented reason; the counts add up."""
    rx = _rx([0.0])
    n_accepted = 0
    for fid, data, ext, remote, error in frames:
        ext = ext or fid > 0x7FF
        msg = can.Message(arbitration_id=fid, data=data, is_extended_id=ext,
                          is_remote_frame=remote, is_error_frame=error, check=False)
        res = rx.feed(msg)
        if res.accepted:
            n_accepted += 1
        else:
            assert res.reason in REASONS | {"not_mine"}
    assert rx.accepted == n_accepted
    assert sum(rx.rejects.values()) + rx.ignored + rx.accepted == len(frames)
