"""Raw-unit actuator limits at their exact boundaries, and the codec/limit conversions.

Oracle: Table I of the paper (+-1250 Nm, 500 Nm per 10 ms, +-35 deg, 0.5 deg per 10 ms) and
the DBC scaling (0.1 Nm, 0.01 deg per LSB): the limit passes, one LSB more fails.
"""

from __future__ import annotations

import math

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
from dbc import limits
from dbc.codec import frame_from_raw

AXES = [
    ("torque", limits.TORQUE_MAX_RAW, limits.TORQUE_RATE_RAW),
    ("steer", limits.STEER_MAX_RAW, limits.STEER_RATE_RAW),
]


def test_raw_limits_are_table_one() -> None:
    """The raw integers are exactly the SI limits in LSBs."""
    assert math.isclose(limits.TORQUE_MAX_RAW * limits.TORQUE_LSB_NM, limits.TORQUE_MAX_NM)
    assert math.isclose(limits.TORQUE_RATE_RAW * limits.TORQUE_LSB_NM, 500.0)
    assert limits.steer_raw_to_rad(limits.STEER_MAX_RAW) == pytest.approx(limits.STEER_MAX_RAD)
    assert limits.steer_raw_to_rad(limits.STEER_RATE_RAW) == pytest.approx(
        limits.STEER_RATE_RAD_PER_PERIOD)


@pytest.mark.parametrize(("axis", "max_raw", "rate_raw"), AXES)
@pytest.mark.parametrize("sign", [1, -1])
def test_check_command_raw_boundaries(axis: str, max_raw: int, rate_raw: int, sign: int) -> None:
    """Magnitude and rate, both signs: exactly at the limit passes, one LSB beyond fails."""
    check = limits.check_command_raw
    assert check(sign * max_raw, None, max_raw, rate_raw) is None
    assert check(sign * (max_raw + 1), None, max_raw, rate_raw) == "magnitude"
    assert check(sign * rate_raw, 0, max_raw, rate_raw) is None
    assert check(sign * (rate_raw + 1), 0, max_raw, rate_raw) == "rate"
    prev = sign * (max_raw - rate_raw)  # rate step onto the magnitude limit
    assert check(sign * max_raw, prev, max_raw, rate_raw) is None
    assert check(sign * (max_raw + 1), prev - sign, max_raw, rate_raw) == "magnitude"
    assert check(prev - sign * rate_raw, prev, max_raw, rate_raw) is None
    assert check(prev - sign * (rate_raw + 1), prev, max_raw, rate_raw) == "rate"


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize(
    ("name", "sig", "max_raw", "rate_raw"),
    [("TorqueCmd_F", "TrqDem_FR", 12500, 5000), ("TorqueCmd_R", "TrqDem_RL", 12500, 5000),
     ("SteerCmd_F", "StrDem_FL", 3500, 50), ("SteerCmd_R", "StrDem_RR", 3500, 50)],
)
def test_check_command_frame_on_encoded_frames(name, sig, max_raw, rate_raw, sign) -> None:
    """The per-frame check on real encoded frames (``dbc.command_raw``), at and beyond."""
    others = {s: 0 for s in limits.COMMAND_SIGNAL_LIMITS if s[:3] == sig[:3] and
              s[-2] == sig[-2] and s != sig}

    def raw(v: int) -> dict[str, int]:
        return dbc.command_raw(frame_from_raw(name, {sig: v, **others}))

    assert limits.check_command_frame(raw(sign * max_raw)) is None
    assert limits.check_command_frame(raw(sign * (max_raw + 1))) == "magnitude"
    zero = raw(0)
    assert limits.check_command_frame(raw(sign * rate_raw), zero) is None
    assert limits.check_command_frame(raw(sign * (rate_raw + 1)), zero) == "rate"


def test_conversions_round_trip_exhaustively() -> None:
    """Every raw command value converts to SI and back to itself (bus-exact outputs)."""
    for r in range(-30000, 30001):
        assert limits.torque_nm_to_raw(limits.torque_raw_to_nm(r)) == r
    for r in range(-4500, 4501):
        assert limits.steer_rad_to_raw(limits.steer_raw_to_rad(r)) == r


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.floats(-3000, 3000), min_size=4, max_size=4),
    st.lists(st.floats(-math.radians(45), math.radians(45)), min_size=4, max_size=4),
)
def test_codec_rounding_equals_limits_rounding(tq, sr) -> None:
    """What the encoder puts on the bus is exactly limits.*_to_raw of the value."""
    frames = dbc.CommandEncoder().encode(dbc.Commands(np.array(tq), np.array(sr)))
    raw = {}
    for f in frames:
        raw.update(dbc.command_raw(f))
    for i, w in enumerate(dbc.WHEELS):
        assert raw[f"TrqDem_{w}"] == limits.torque_nm_to_raw(tq[i])
        assert raw[f"StrDem_{w}"] == limits.steer_rad_to_raw(sr[i])


def test_command_raw_on_malformed_is_none() -> None:
    """Wrong ID or length gives None instead of raising."""
    import can

    assert dbc.command_raw(can.Message(arbitration_id=0x110, data=bytes(8))) is None
    assert dbc.command_raw(can.Message(arbitration_id=0x100, data=bytes(5),
                                       is_extended_id=False)) is None


def test_non_finite_conversion_raises() -> None:
    """The SI -> raw helpers refuse NaN/inf instead of inventing a value."""
    for f in (limits.torque_nm_to_raw, limits.steer_rad_to_raw):
        for bad in (math.nan, math.inf, -math.inf):
            with pytest.raises(ValueError):
                f(bad)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(dbc.COMMAND_FRAME_IDS)), st.binary(min_size=8, max_size=8))
def test_command_raw_equals_cantools_raw_decode(fid: int, data: bytes) -> None:
    """Oracle: cantools' own raw decode of the DBC message, for any payload."""
    message = dbc.database().get_message_by_frame_id(fid)
    data = data[: message.length]
    msg = can.Message(arbitration_id=fid, is_extended_id=False, data=data)
    expected = message.decode(data, decode_choices=False, scaling=False)
    assert dbc.command_raw(msg) == {k: int(v) for k, v in expected.items()}


# --- the hot-path forms (raw values in signal order) against the named-dict forms ----------
@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(dbc.COMMAND_FRAME_IDS | {0x110, 0x7FF})),
       st.binary(min_size=0, max_size=8), st.booleans(), st.booleans())
def test_command_values_equal_cantools_raw_decode(fid, data, extended, remote) -> None:
    """Oracle: cantools' raw decode, in the order of command_signal_names; None exactly
    where command_raw is None (other IDs, wrong length, extended or remote frames)."""
    msg = can.Message(arbitration_id=fid, is_extended_id=extended, is_remote_frame=remote,
                      data=None if remote else data, dlc=len(data))
    got = dbc.command_values(msg)
    if dbc.command_raw(msg) is None:
        assert got is None
        return
    message = dbc.database().get_message_by_frame_id(fid)
    expected = message.decode(bytes(data), decode_choices=False, scaling=False)
    assert got == tuple(int(expected[n]) for n in dbc.command_signal_names(fid))


_RAW = st.integers(-20000, 20000)


@settings(max_examples=500, deadline=None)
@given(st.sampled_from(sorted(dbc.COMMAND_FRAME_IDS)), st.data())
def test_check_command_values_equals_check_command_frame(fid, data) -> None:
    """Same verdict as the named-dict check for any values, reference and gap, including
    values at and one LSB beyond each limit."""
    names = dbc.command_signal_names(fid)
    near = [v for n in names for lim in limits.COMMAND_SIGNAL_LIMITS[n]
            for v in (lim, lim + 1, -lim, -lim - 1)]
    value = st.one_of(_RAW, st.sampled_from(near))
    values = tuple(data.draw(value) for _ in names)
    prev = data.draw(st.none() | st.tuples(*[value for _ in names]))
    periods = data.draw(st.integers(1, 5))
    want = limits.check_command_frame(
        dict(zip(names, values, strict=True)),
        None if prev is None else dict(zip(names, prev, strict=True)), periods)
    got = limits.check_command_values(values, prev, limits.command_signal_limits(names),
                                      periods)
    assert got == want


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(sorted(dbc.COMMAND_FRAME_IDS)), st.lists(_RAW, min_size=2, max_size=2))
def test_apply_command_values_equals_apply_command_raw(fid, values) -> None:
    """The same SI values written to the same wheels as the named-dict form."""
    names = dbc.command_signal_names(fid)
    want_t, want_s, got_t, got_s = (np.full(4, 7.0) for _ in range(4))
    limits.apply_command_raw(dict(zip(names, values, strict=True)), want_t, want_s)
    limits.apply_command_values(values, limits.command_targets(names), got_t, got_s)
    assert np.array_equal(got_t, want_t) and np.array_equal(got_s, want_s)
