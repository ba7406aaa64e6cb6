"""The lockstep bus: what a python-can virtual bus delivers, with one shared received copy."""

from __future__ import annotations

import uuid
from pathlib import Path

import can
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
from sil.rig.config import RunConfig
from sil.rig.lockstep import LockstepBus, received, run_lockstep
from sil.rig.run import build_maneuver


def _buses(n: int) -> list[LockstepBus]:
    ch = f"test-{uuid.uuid4().hex}"
    return [LockstepBus(channel=ch, preserve_timestamps=True) for _ in range(n)]


def test_every_other_bus_gets_the_frame_in_order_and_the_sender_none() -> None:
    a, b, c = _buses(3)
    for i in range(3):
        a.send(can.Message(arbitration_id=0x100 + i, data=[i] * 8, is_extended_id=False,
                           timestamp=0.01 * i))
    assert a.drain() == []
    for bus in (b, c):
        got = received(bus)
        assert [m.arbitration_id for m in got] == [0x100, 0x101, 0x102]
        assert [bytes(m.data) for m in got] == [bytes([i] * 8) for i in range(3)]
        assert [m.timestamp for m in got] == [0.0, 0.01, 0.02]
        assert all(m.is_rx for m in got)
        assert received(bus) == []


def test_the_senders_frame_is_copied() -> None:
    a, b = _buses(2)
    msg = can.Message(arbitration_id=0x10, data=[1, 2, 3], is_extended_id=False, timestamp=1.0)
    a.send(msg)
    msg.data[0] = 99
    msg.timestamp = 5.0
    (rx,) = b.drain()
    assert bytes(rx.data) == b"\x01\x02\x03" and rx.timestamp == 1.0


def test_drain_honours_filters_as_recv_does() -> None:
    a, b = _buses(2)
    b.set_filters([{"can_id": 0x20, "can_mask": 0x7FF}])
    for fid in (0x10, 0x20, 0x30, 0x20):
        a.send(can.Message(arbitration_id=fid, data=[0], is_extended_id=False))
    assert [m.arbitration_id for m in b.drain()] == [0x20, 0x20]


def test_frames_corrupted_at_the_ecus_receive_reach_the_log_intact(tmp_path: Path,
                                                                   monkeypatch) -> None:
    """The ECU's fault wrapper corrupts its own copy; the log (sharing the received frame)
    must still hold every sensor frame exactly as the plant sent it (valid E2E)."""
    monkeypatch.setenv("SIL_CACHE_DIR", str(tmp_path / "cache"))
    cfg = RunConfig(maneuver="step-yaw", mode="lockstep", duration_s=1.5,
                    faults=("sensor-corrupt:0.3",))
    man = build_maneuver(cfg)
    raw = run_lockstep(cfg, man.reference, man.duration_s, tmp_path)
    assert raw.ecu["e2e_rejects"].get("crc", 0) > 50  # the fault did act on the ECU side
    rx = dbc.SensorReceiver(clock=lambda: 0.0)
    with can.BLFReader(str(tmp_path / "bus.blf")) as reader:
        frames = [m for m in reader if m.arbitration_id in dbc.SENSOR_FRAME_IDS]
    assert len(frames) > 500
    for m in frames:
        rx.feed(m)
    assert "crc" not in rx.rejects, rx.rejects


_SLOTS = [s for s in can.Message.__slots__ if s != "__weakref__"]


def _slots(m: can.Message) -> dict:
    return {s: getattr(m, s) for s in _SLOTS}


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 0x1FFFFFFF), st.booleans(), st.booleans(), st.booleans(),
       st.binary(max_size=8), st.floats(0, 1e4), st.sampled_from([None, 0, "vcan0"]),
       st.booleans())
def test_received_copy_equals_the_constructor_copy(fid, ext, remote, error, data, ts, channel,
                                                   is_rx) -> None:
    """Oracle: python-can's Message constructor with the same arguments: every slot equal,
    the data a new bytearray."""
    from sil.rig.lockstep import received_copy, received_copy_reference

    msg = can.Message(arbitration_id=fid if ext else fid & 0x7FF, is_extended_id=ext,
                      is_remote_frame=remote, is_error_frame=error, data=data, timestamp=ts,
                      channel=channel, is_rx=is_rx, dlc=len(data))
    got, want = received_copy(msg), received_copy_reference(msg)
    assert _slots(got) == _slots(want)
    assert type(got.data) is bytearray and got.data is not msg.data


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_encoded_frames_equal_constructor_frames(data) -> None:
    """Every compiled encoder's frame has the slots of ``can.Message(arbitration_id=...,
    data=..., is_extended_id=False, dlc=...)`` of the same bytes."""
    import numpy as np

    from dbc import CommandEncoder, Commands, SensorEncoder, Sensors, StatusEncoder
    from dbc.types import EcuStatus

    small = st.floats(-0.5, 0.5)  # within every signal range (0.5 rad is 28.6 deg)
    arr = lambda: np.array([data.draw(small) for _ in range(4)])  # noqa: E731
    frames = (SensorEncoder().encode(Sensors(ax_mps2=data.draw(small), wheel_speed_rad_s=arr(),
                                             steer_rad=arr()), force_all=True)
              + CommandEncoder().encode(Commands(torque_nm=arr(), steer_rad=arr()))
              + StatusEncoder().encode(EcuStatus(cycle_counter=data.draw(st.integers(0, 99)))))
    for f in frames:
        ref = can.Message(arbitration_id=f.arbitration_id, data=bytearray(f.data),
                          is_extended_id=False, dlc=len(f.data))
        assert _slots(f) == _slots(ref)
        assert type(f.data) is bytearray
