"""Frame bursts as arrays (``dbc.burst.FrameBurst``) against the python-can frames they stand for.

Oracles: the sensor encoder's frame-by-frame ``encode_vector`` (the same frames, counters
and bytes) and the receiver's ``feed`` / ``feed_burst`` of ``burst.messages()`` (the frames
python-can's virtual bus delivers): the same reject reasons counted the same number of
times in the same order, the same accepted and ignored counts, the same per-message
receive state and ``Sensors``, over random bursts mixed with every hostile frame a burst
can carry: bad CRC, the invalid counter 15, repeated and jumping counters, raw values out
of range, a DLC other than the DBC length, IDs unknown to the DBC, the other direction's
IDs, and silences beyond the timeout.
"""

from __future__ import annotations

import can
import numpy as np
import pytest

import dbc
from dbc import _kernels as K  # noqa: N812
from dbc import codec, receivers
from dbc.burst import FrameBurst
from dbc.types import Sensors, sensors_to_vector
from tests.dbc.test_dbc_burst_receive import _random_sensors, _sensors_equal, _state


def _fields(m: can.Message) -> tuple:
    return (m.timestamp, m.arbitration_id, m.is_extended_id, m.is_remote_frame,
            m.is_error_frame, m.dlc, bytes(m.data), m.channel, m.is_rx, m.is_fd,
            m.bitrate_switch, m.error_state_indicator, type(m.data))


def test_encode_vector_burst_is_encode_vector() -> None:
    """Same IDs, DLCs, bytes and alive counters period by period (20 ms messages, the
    first period's every message, ``force_all``); the rows beyond a DLC are not frames."""
    rng = np.random.default_rng(5)
    a, b = dbc.SensorEncoder(), dbc.SensorEncoder()
    for k in range(80):
        v = sensors_to_vector(_random_sensors(rng))
        force = k % 17 == 5
        frames = a.encode_vector(v, force_all=force)
        burst = b.encode_vector_burst(v, force_all=force)
        assert burst.ids == tuple(f.arbitration_id for f in frames)
        assert burst.dlcs == tuple(f.dlc for f in frames)
        assert [burst.payload(j) for j in range(len(burst))] == [bytes(f.data) for f in frames]
        burst.timestamp = 0.01 * k
        for f in frames:
            f.timestamp = 0.01 * k
        assert [_fields(m) for m in burst.messages()] == [_fields(f) for f in frames]
    assert a._counters == b._counters


def test_encode_vector_burst_refuses_what_encode_vector_refuses() -> None:
    v = sensors_to_vector(Sensors(vx_mps=float("nan")))
    with pytest.raises(ValueError, match="non-finite"):
        dbc.SensorEncoder().encode_vector_burst(v)


def test_from_messages_round_trip_and_refusals() -> None:
    frames = dbc.SensorEncoder().encode(Sensors(vx_mps=20.0))
    for f in frames:
        f.timestamp = 1.25
    burst = FrameBurst.from_messages(frames)
    assert burst.timestamp == 1.25
    assert [_fields(m) for m in burst.messages()] == [_fields(f) for f in frames]
    for bad in (can.Message(arbitration_id=0x110, is_extended_id=True, data=bytes(8)),
                can.Message(arbitration_id=0x110, is_remote_frame=True, dlc=8,
                            is_extended_id=False),
                can.Message(arbitration_id=0x110, is_extended_id=False, data=bytes(8), dlc=7,
                            check=False)):
        with pytest.raises(ValueError, match="not a classic"):
            FrameBurst.from_messages([bad])
    with pytest.raises(ValueError, match="one timestamp"):
        FrameBurst.from_messages([can.Message(arbitration_id=1, data=b"", timestamp=t,
                                              is_extended_id=False) for t in (0.0, 1.0)])


def _hostile_row(rng: np.random.Generator, fid: int, row: np.ndarray, dlc: int
                 ) -> tuple[int, np.ndarray, int]:
    """One mutation a burst can carry of a valid frame (or the frame as it is)."""
    row = row.copy()
    kind = int(rng.integers(0, 9))
    spec = codec._spec_by_id()[fid]

    def recrc() -> None:
        row[0] = dbc.e2e.crc8_from_register(spec.crc_register, bytes(row[1:dlc]))

    if kind == 0:  # a bit flipped: CRC or payload
        row[int(rng.integers(0, dlc))] ^= np.uint8(1 << int(rng.integers(0, 8)))
    elif kind == 1:  # the invalid counter 15, CRC right
        row[1] = (row[1] & 0xF0) | 15
        recrc()
    elif kind == 2:  # raw values out of range, CRC right
        row[2:dlc] = rng.integers(0, 256, dlc - 2, dtype=np.uint8)
        recrc()
    elif kind == 3:  # a DLC other than the DBC length
        dlc = int(rng.choice([d for d in range(9) if d != spec.length]))
    elif kind == 4:  # an ID the DBC does not know
        fid = int(rng.choice([0x7F3, 0x000, 0x7FF, 0x10F]))
    elif kind == 5:  # the other direction's ID (a command, or the ECU status)
        fid = int(rng.choice(sorted(dbc.COMMAND_FRAME_IDS | dbc.STATUS_FRAME_IDS)))
    elif kind == 6:  # a counter jump beyond the allowed delta, CRC right
        row[1] = (row[1] & 0xF0) | ((int(row[1] & 15) + 5) % 15)
        recrc()
    if kind != 0 and rng.random() < 0.3:  # garbage beyond the DLC is never a frame's byte
        row[dlc:] = rng.integers(0, 256, 8 - dlc, dtype=np.uint8)
    return fid, row, dlc


def _hostile_burst(rng: np.random.Generator, burst: FrameBurst, mutate: float) -> FrameBurst:
    ids, dlcs, rows = [], [], []
    for j in range(len(burst)):
        fid, row, dlc = burst.ids[j], burst.data[j].copy(), burst.dlcs[j]
        if rng.random() < mutate:
            fid, row, dlc = _hostile_row(rng, fid, row, dlc)
        ids.append(fid)
        dlcs.append(dlc)
        rows.append(row)
    order = list(range(len(ids)))
    if rng.random() < 0.1:  # repeated frames (counter repeats) in a shuffled burst
        order += order[: int(rng.integers(0, len(order) + 1))]
        rng.shuffle(order)
    data = np.array([rows[j] for j in order], dtype=np.uint8).reshape(-1, 8)
    return FrameBurst([ids[j] for j in order], [dlcs[j] for j in order], data,
                      burst.timestamp)


@pytest.mark.parametrize("seed", range(5))
def test_feed_frames_equals_feed_burst_and_feed(seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = [0.0]
    one = dbc.SensorReceiver(clock=lambda: t[0])
    msgs = dbc.SensorReceiver(clock=lambda: t[0])
    rows = dbc.SensorReceiver(clock=lambda: t[0])
    enc = dbc.SensorEncoder()
    for _ in range(400):
        t[0] += 0.01 if rng.random() < 0.95 else float(rng.uniform(0.02, 0.3))
        burst = enc.encode_vector_burst(sensors_to_vector(_random_sensors(rng)),
                                        force_all=rng.random() < 0.05)
        burst = _hostile_burst(rng, burst, 0.3 if rng.random() < 0.4 else 0.0)
        burst.timestamp = t[0]
        now = None if rng.random() < 0.5 else t[0]
        frames = burst.messages()
        for m in frames:
            one.feed(m, now)
        msgs.feed_burst(frames, now)
        rows.feed_frames(burst, now)
        assert _state(rows) == _state(one) == _state(msgs)
        _sensors_equal(rows.value(), one.value())
        assert rows.stale(t[0]) == one.stale(t[0]) == msgs.stale(t[0])
    assert one.accepted > 1000
    assert {"crc", "counter", "range", "length", "resync", "unknown_id", "stale"} <= set(
        one.rejects)
    assert one.ignored > 0


def test_feed_frames_of_an_empty_and_an_all_foreign_burst() -> None:
    one = dbc.SensorReceiver(clock=lambda: 0.0)
    rows = dbc.SensorReceiver(clock=lambda: 0.0)
    rows.feed_frames(FrameBurst((), (), np.zeros((0, 8), dtype=np.uint8)))
    burst = FrameBurst((0x7F0, 0x100, 0x200), (8, 6, 8), np.zeros((3, 8), dtype=np.uint8))
    for m in burst.messages():
        one.feed(m)
    rows.feed_frames(burst)
    assert _state(rows) == _state(one)
    assert one.rejects == {"unknown_id": 1} and one.ignored == 2


def test_row_kernel_decodes_as_the_generated_decoders() -> None:
    """Random payloads per message (most with the right CRC), each the first frame of a
    fresh receive state: ``receive_rows``' verdict is the generated decoder's reject, or
    the resync of a decoded frame with the decoder's counter and values, bit for bit."""
    rng = np.random.default_rng(17)
    specs = codec.sensor_specs()
    rx = dbc.SensorReceiver(clock=lambda: 0.0)
    dec = codec._BurstDecoder(specs, rx._by_id)
    reasons = {K.REJECT_CRC: "crc", K.REJECT_COUNTER: "counter", K.REJECT_RANGE: "range"}
    for _ in range(2000):
        k = int(rng.integers(0, len(specs)))
        spec = specs[k]
        data = bytearray(int(b) for b in rng.integers(0, 256, spec.length))
        if rng.random() < 0.3:
            data[1] = (data[1] & 0xF0) | 15
        if rng.random() < 0.9:
            data[0] = dbc.e2e.crc8_from_register(spec.crc_register, data[1:])
        row = np.zeros((1, 8), dtype=np.uint8)
        row[0, : spec.length] = np.frombuffer(bytes(data), dtype=np.uint8)
        state = receivers._RowState(specs, dec)
        state.receive(FrameBurst((spec.frame_id,), (spec.length,), row), 0.0)
        kind, verdict, _, counter = state._out[:, 0].tolist()
        assert kind == k
        ref = codec._frame_decoder(spec.name)(data)
        if isinstance(ref, str):
            assert reasons[verdict] == ref
        else:
            assert verdict == K.ROW_RESYNC
            assert counter == ref[0]
            got = state._scratch[0, : len(spec.signals)].tolist()
            assert [v.hex() for v in got] == [v.hex() for v in ref[1]]


def test_row_verdict_codes_agree() -> None:
    assert (receivers._ROW_UNKNOWN_ID, receivers._ROW_NOT_MINE, receivers._ROW_LENGTH) == (
        K.ROW_UNKNOWN_ID, K.ROW_NOT_MINE, K.ROW_LENGTH)
    assert K.MAX_STANDARD_ID == dbc.burst.MAX_STANDARD_ID


def test_feed_frames_of_rows_that_are_a_view() -> None:
    """A burst whose byte matrix is a non-contiguous view (every other row of a bigger
    one) is read as its rows."""
    enc = dbc.SensorEncoder()
    a, b = dbc.SensorReceiver(clock=lambda: 0.0), dbc.SensorReceiver(clock=lambda: 0.0)
    for k in range(3):
        dense = FrameBurst.from_messages(enc.encode(Sensors(vx_mps=20.0), force_all=True))
        big = np.zeros((2 * len(dense), 8), dtype=np.uint8)
        big[::2] = dense.data
        view = FrameBurst(dense.ids, dense.dlcs, big[::2])
        assert not view.data.flags.c_contiguous
        a.feed_frames(dense, 0.01 * k)
        b.feed_frames(view, 0.01 * k)
        assert _state(a) == _state(b)
    assert a.accepted == 2 * len(dense)


@pytest.mark.parametrize("seed", range(3))
def test_row_state_held_across_periods_and_handed_back(seed: int) -> None:
    """The array state kept live over runs of periods (only ``value`` and ``stale`` read
    in between, as the ECU's cycle does), then read through the slots, then frames fed
    one by one on the same receiver before rows again: the state of a receiver fed frame
    by frame throughout."""
    rng = np.random.default_rng(100 + seed)
    t = [0.0]
    one = dbc.SensorReceiver(clock=lambda: t[0])
    rows = dbc.SensorReceiver(clock=lambda: t[0])
    enc = dbc.SensorEncoder()
    for k in range(600):
        t[0] += 0.01 if rng.random() < 0.97 else float(rng.uniform(0.02, 0.2))
        burst = enc.encode_vector_burst(sensors_to_vector(_random_sensors(rng)))
        burst = _hostile_burst(rng, burst, 0.3 if rng.random() < 0.2 else 0.0)
        burst.timestamp = t[0]
        frames = burst.messages()
        for m in frames:
            one.feed(m)
        if rng.random() < 0.1:  # the frame path on the row receiver: slots take over
            for m in frames:
                rows.feed(m)
        else:
            rows.feed_frames(burst)
        _sensors_equal(rows.value(), one.value())
        assert rows.stale(t[0]) == one.stale(t[0])
        assert list(rows.rejects.items()) == list(one.rejects.items())
        if k % 97 == 0:
            assert _state(rows) == _state(one)
            spec = codec.sensor_specs()[k % len(codec.sensor_specs())]
            assert rows.last_rx_time(spec.name) == one.last_rx_time(spec.name)
            assert rows.raw_values(spec.name) == one.raw_values(spec.name)
    assert _state(rows) == _state(one)
    assert one.accepted > 3000 and {"stale", "resync", "counter", "crc"} <= set(one.rejects)


def test_row_resync_code_agrees() -> None:
    assert receivers._ROW_RESYNC == K.ROW_RESYNC
