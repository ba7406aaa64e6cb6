"""The fault wrapper's received frames carry the receive stamp a receiver reckons from.

The processes judge a frame at its arrival, the bus's receive stamp (docs/plant.md), so
a fault that makes a frame arrive later must say so in the stamp. Oracle: the spec
definitions (delay adds its delay; dup and replay deliver with the frame that carries
them) on frames sent with chosen stamps over a virtual bus that preserves them.
"""

from __future__ import annotations

import uuid

import can
import pytest
from robust_helpers import FakeClock, drain

import faults
from dbc.codec import frame_from_raw


def imu(counter: int, stamp: float) -> can.Message:
    msg = frame_from_raw("IMU_Accel", {"Ax": 100, "Ay": 0, "Az": 0}, counter)
    msg.timestamp = stamp
    return msg


def wrapped(spec: str):
    ch = f"stamps-{uuid.uuid4().hex}"
    tx = can.Bus(interface="virtual", channel=ch, preserve_timestamps=True)
    rx = can.Bus(interface="virtual", channel=ch)
    clock = FakeClock()
    plan = faults.FaultPlan.parse([spec]).frames_for("ecu")
    return clock, tx, faults.wrap_bus(rx, plan, clock=clock, seed=0, t0_s=0.0)


def test_a_delayed_frame_is_stamped_as_arriving_that_much_later() -> None:
    clock, tx, rx = wrapped("sensor-delay:5")
    tx.send(imu(0, 1000.0))
    assert drain(rx) == []
    clock.t = 0.005
    (m,) = drain(rx)
    assert m.timestamp == pytest.approx(1000.005, abs=1e-9)


def test_duplicated_and_replayed_frames_arrive_with_the_frame_that_carries_them() -> None:
    clock, tx, rx = wrapped("sensor-dup:1.0")
    tx.send(imu(0, 1000.0))
    assert [m.timestamp for m in drain(rx)] == [1000.0, 1000.0]
    clock, tx, rx = wrapped("sensor-replay:1.0:50")
    got = []
    for k in range(7):
        clock.t = k * 0.01
        tx.send(imu(k, 1000.0 + k * 0.01))
        got.append([m.timestamp for m in drain(rx)])
    assert got[6] == [1000.06, 1000.06]  # frame 6, then the replay of frame 1 with it
    assert all(len(g) == 1 for g in got[:5])
