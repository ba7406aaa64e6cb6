"""The burst receive path (one compiled E2E check and decode over a period's frames) against
feeding the same frames one by one, the readable path and the oracle.

Equal means: every reject reason counted the same number of times and in the same order
(the dict's key order), the same accepted and ignored counts, the same per-message receive
state (counter reference, times, decoded values bit for bit, stale flag) and the same
assembled ``Sensors``, over random streams that mix valid frames with every way a frame is
refused: frame type, extended or unknown ID, the other direction's ID, length and DLC, CRC,
the invalid counter 15, repeated and jumping counters, raw values outside the DBC range,
silences beyond the timeout, and data that is not bytes.
"""

from __future__ import annotations

import can
import numpy as np
import pytest

import dbc
from dbc import _kernels as K  # noqa: N812
from dbc import codec
from dbc.codec import frame_from_raw, sensor_specs
from dbc.types import Sensors


def _state(rx: dbc.SensorReceiver) -> tuple:
    slots = tuple((s.counter, s.t_ref, s.t_last, s.stale_counted,
                   None if s.values is None else tuple(v.hex() for v in s.values))
                  for s in rx._slot_list)
    return (list(rx.rejects.items()), rx.accepted, rx.ignored, slots)


def _sensors_equal(a: Sensors | None, b: Sensors | None) -> None:
    assert (a is None) == (b is None)
    if a is None:
        return
    for name, va in a.__dict__.items():
        np.testing.assert_array_equal(np.asarray(va), np.asarray(b.__dict__[name]), err_msg=name)


def _random_sensors(rng: np.random.Generator) -> Sensors:
    return Sensors(
        vx_mps=float(rng.uniform(-5, 60)), vy_mps=float(rng.normal(0, 2)),
        ax_mps2=float(rng.normal(0, 5)), ay_mps2=float(rng.normal(0, 5)),
        yaw_rate_rad_s=float(rng.normal(0, 0.5)), heading_rad=float(rng.uniform(-10, 10)),
        x_m=float(rng.uniform(-1e3, 1e3)), y_m=float(rng.uniform(-1e3, 1e3)),
        wheel_speed_rad_s=rng.uniform(-10, 200, 4), steer_rad=rng.uniform(-0.5, 0.5, 4),
        torque_nm=rng.uniform(-1500, 1500, 4), wheel_load_n=rng.uniform(0, 9000, 4),
        susp_travel_m=rng.uniform(-0.1, 0.1, 4),
    )


def _hostile(rng: np.random.Generator, frame: can.Message) -> can.Message:
    """One mutation of a valid frame, chosen at random (or the frame as it is)."""
    data = bytearray(frame.data)
    fid, ext, dlc = frame.arbitration_id, False, frame.dlc
    kind = int(rng.integers(0, 14))
    if kind == 0:  # CRC byte or a payload byte flipped
        data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
    elif kind == 1:  # the invalid alive counter, CRC right
        data[1] = (data[1] & 0xF0) | 15
        spec = codec._spec_by_id()[fid]
        data[0] = dbc.e2e.crc8_from_register(spec.crc_register, data[1:])
    elif kind == 2:  # a raw value outside the DBC range, CRC right
        spec = codec._spec_by_id()[fid]
        data[2:] = bytes(int(b) for b in rng.integers(0, 256, len(data) - 2))
        data[0] = dbc.e2e.crc8_from_register(spec.crc_register, data[1:])
    elif kind == 3:
        return can.Message(arbitration_id=fid, data=data[:-1], is_extended_id=False)
    elif kind == 4:
        return can.Message(arbitration_id=fid, data=data, is_extended_id=False, dlc=dlc - 1,
                           check=False)
    elif kind == 5:
        ext = True
    elif kind == 6:
        fid = 0x7F3
    elif kind == 7:
        return can.Message(arbitration_id=fid, is_remote_frame=True, dlc=dlc,
                           is_extended_id=False)
    elif kind == 8:
        return can.Message(arbitration_id=fid, is_error_frame=True, is_extended_id=False)
    elif kind == 9:  # a command frame (the other direction)
        return dbc.CommandEncoder().encode(dbc.Commands())[0]
    elif kind == 10:  # data not bytes (a list of ints, then one that is not a byte)
        m = can.Message(arbitration_id=fid, data=data, is_extended_id=False)
        m.data = list(data) if rng.random() < 0.5 else [*list(data)[:-1], 300]
        return m
    return can.Message(arbitration_id=fid, data=data, is_extended_id=ext, dlc=dlc,
                       check=False)


@pytest.mark.parametrize("seed", range(6))
def test_burst_equals_frame_by_frame(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = [0.0]
    one = dbc.SensorReceiver(clock=lambda: t[0])
    burst = dbc.SensorReceiver(clock=lambda: t[0])
    enc = dbc.SensorEncoder()
    for _ in range(400):
        t[0] += 0.01 if rng.random() < 0.95 else float(rng.uniform(0.02, 0.3))
        frames = enc.encode(_random_sensors(rng), force_all=rng.random() < 0.05)
        mutate = rng.random() < 0.4
        msgs = [(_hostile(rng, f) if mutate and rng.random() < 0.3 else f) for f in frames]
        if rng.random() < 0.1:  # repeated frames (counter repeat) and a shuffled burst
            msgs = msgs + msgs[: int(rng.integers(0, len(msgs) + 1))]
            rng.shuffle(msgs)
        now = None if rng.random() < 0.5 else t[0]
        for m in msgs:
            one.feed(m, now)
        burst.feed_burst(msgs, now)
        assert _state(burst) == _state(one)
        _sensors_equal(burst.value(), one.value())
        assert burst.stale(t[0]) == one.stale(t[0])
    assert one.accepted > 1000
    assert {"crc", "counter", "range", "length", "resync", "unknown_id", "frame_type",
            "malformed", "stale"} <= set(one.rejects)
    assert one.ignored > 0


def test_kernel_decodes_as_the_generated_decoders() -> None:
    """Per message, random payloads with the right CRC (and some without): the kernel's
    verdict, counter and values are the generated decoder's, bit for bit."""
    rng = np.random.default_rng(11)
    specs = sensor_specs()
    dec = codec._BurstDecoder(specs)
    reasons = {K.REJECT_CRC: "crc", K.REJECT_COUNTER: "counter", K.REJECT_RANGE: "range"}
    for _ in range(3000):
        k = int(rng.integers(0, len(specs)))
        spec = specs[k]
        data = bytearray(int(b) for b in rng.integers(0, 256, spec.length))
        if rng.random() < 0.3:
            data[1] = (data[1] & 0xF0) | 15
        if rng.random() < 0.9:
            data[0] = dbc.e2e.crc8_from_register(spec.crc_register, data[1:])
        status, counters, values = dec.decode([bytes(data)], [k])
        ref = codec._frame_decoder(spec.name)(data)
        if isinstance(ref, str):
            assert reasons[status[0]] == ref
        else:
            assert status[0] == K.DECODED
            assert counters[0] == ref[0]
            got = values[0][: len(spec.signals)]
            assert [v.hex() for v in got] == [v.hex() for v in ref[1]]


def test_verdict_codes_agree() -> None:
    assert (codec._DECODED, codec._NOT_DECODED) == (K.DECODED, K.NOT_DECODED)
    assert codec._BURST_REJECTS == {K.REJECT_CRC: "crc", K.REJECT_COUNTER: "counter",
                                    K.REJECT_RANGE: "range"}


@pytest.mark.parametrize(("name", "signal"), [("IMU_Accel", "Ax"), ("INS_Velocity", "Vx"),
                                             ("WSS_Speeds", "WhlSpd_RR")])
def test_burst_at_exact_range_boundaries(name: str, signal: str) -> None:
    """Raw values at the DBC minimum and maximum pass, one LSB beyond is refused as
    "range" (signed and unsigned signals), through the burst path as frame by frame."""
    spec = codec.spec_by_name(name)
    sig = next(s for s in spec.signals if s.name == signal)
    t = [0.0]
    one = dbc.SensorReceiver(clock=lambda: t[0])
    burst = dbc.SensorReceiver(clock=lambda: t[0])
    lo = -(1 << (sig.length - 1)) if sig.signed else 0
    hi = (1 << (sig.length - 1)) - 1 if sig.signed else (1 << sig.length) - 1
    cases = [0, 0, sig.raw_min, sig.raw_max, sig.raw_min - 1, sig.raw_max + 1]
    expect = [(False, "resync"), (True, None), (True, None), (True, None),
              (False, "range"), (False, "range")]
    for k, (raw, verdict) in enumerate(zip(cases, expect, strict=True)):
        t[0] += 0.01
        if not lo <= raw <= hi:  # not representable in the signal's bits
            continue
        msg = frame_from_raw(spec.name, {s.name: (raw if s is sig else 0) for s in spec.signals},
                             k)
        assert one.feed(msg) == verdict
        burst.feed_burst([msg])
        assert _state(burst) == _state(one)
    assert one.rejects.get("range", 0) >= 1


class _Odd:
    """A frame-like object whose attributes fail in the ways hostile input can."""

    def __init__(self, **kw) -> None:
        self.is_error_frame = False
        self.is_remote_frame = False
        self.is_extended_id = False
        self.dlc = 8
        self.arbitration_id = 0x100
        self.data = bytearray(8)
        self.__dict__.update(kw)


def test_burst_equals_frame_by_frame_on_odd_objects() -> None:
    """Objects with an unhashable ID, data without a length, a missing attribute: the same
    reason ("frame_type" where the frame type is checked first, else "malformed")."""
    good = dbc.SensorEncoder().encode(Sensors())
    fid = good[0].arbitration_id
    odd = [_Odd(arbitration_id=[1]), _Odd(arbitration_id=[1], is_error_frame=True),
           _Odd(arbitration_id=fid, data=None), _Odd(arbitration_id=fid, data=object(),
                                                     is_remote_frame=True),
           _Odd(arbitration_id=fid, dlc=None), object()]
    one = dbc.SensorReceiver(clock=lambda: 0.0)
    burst = dbc.SensorReceiver(clock=lambda: 0.0)
    msgs = [*good, *odd, *good]
    for m in msgs:
        one.feed(m)
    burst.feed_burst(msgs)
    assert _state(burst) == _state(one)
    assert {"frame_type", "malformed"} <= set(one.rejects)
