"""The lockstep engine's one-call-per-burst paths against their frame-by-frame forms.

Oracle: the readable per-frame calls (``LockstepBus.send``, ``EcuCore.feed``,
``PlantCore.receive``) driven with the same frames; every observable state must match.
"""

from __future__ import annotations

import uuid

import can
import numpy as np

import dbc
from dbc.types import Commands, Sensors
from ecu.calibration import Calibration
from ecu.node import EcuCore
from ecu.options import Options
from ecu.reference import PathReference
from plant import Plant, VehicleParams
from plant.core import PlantCore
from sil.rig.lockstep import LockstepBus, VirtualClock, send_burst


def _fields(m: can.Message) -> tuple:
    return (m.timestamp, m.arbitration_id, m.is_extended_id, m.is_remote_frame,
            m.is_error_frame, m.dlc, bytes(m.data), m.channel, m.is_rx, m.is_fd)


def _frames(rng: np.random.Generator, n: int) -> list[can.Message]:
    return [can.Message(arbitration_id=int(rng.integers(0, 0x800)), is_extended_id=False,
                        data=rng.integers(0, 256, int(rng.integers(0, 9)),
                                          dtype=np.uint8).tobytes(),
                        is_remote_frame=bool(rng.integers(0, 5) == 0), timestamp=-1.0)
            for _ in range(n)]


def test_send_all_delivers_what_send_does() -> None:
    got = []
    for burst in (True, False):
        ch = f"burst-{uuid.uuid4().hex}"
        a, b, c = (LockstepBus(channel=ch, preserve_timestamps=True) for _ in range(3))
        rng_k = np.random.default_rng(11)
        for k in range(20):
            msgs = _frames(rng_k, int(rng_k.integers(0, 7)))
            t = 0.01 * k
            if burst:
                send_burst(a, msgs, t)
            else:
                for m in msgs:
                    m.timestamp = t
                    a.send(m)
            assert all(m.timestamp == t for m in msgs)
        got.append(([_fields(m) for m in b.drain()], [_fields(m) for m in c.drain()],
                    a.drain(), a.sent))
    assert got[0] == got[1]
    assert got[0][3] > 0 and got[0][0]


def _straight(speed: float = 22.0) -> PathReference:
    s = np.linspace(0.0, 1000.0, 201)
    z = np.zeros_like(s)
    return PathReference(s, s.copy(), z + 0.5, z, z, z + speed)


def test_feed_all_is_feed_frame_by_frame() -> None:
    """Valid sensor frames, corrupted ones, repeats and the ECU's own command IDs."""
    cal = Calibration.load("default")
    states = []
    for burst in (True, False):
        clock = VirtualClock()
        core = EcuCore(cal, Options(), _straight(), clock=clock)
        enc, cmd = dbc.SensorEncoder(), dbc.CommandEncoder()
        rng = np.random.default_rng(2)
        for k in range(40):
            clock.t = 0.01 * k
            frames = enc.encode(Sensors(vx_mps=22.0, x_m=0.22 * k,
                                        wheel_speed_rad_s=np.full(4, 70.0),
                                        wheel_load_n=cal.static_fz_n))
            frames += cmd.encode(Commands(torque_nm=np.full(4, 10.0)))
            for f in frames:
                if rng.integers(0, 6) == 0:
                    f.data[int(rng.integers(0, len(f.data)))] ^= 0x5A
            if k % 7 == 3:
                frames.append(frames[0])
            if burst:
                core.feed_all(frames)
            else:
                for f in frames:
                    core.feed(f)
        rx = core.receiver
        value = rx.value()
        states.append((dict(rx.rejects), rx.accepted, rx.ignored, rx.stale(clock.t),
                       None if value is None else repr(value), core.summary()))
    assert states[0] == states[1]
    assert states[0][1] > 0 and states[0][0]


def test_receive_all_is_receive_frame_by_frame() -> None:
    """A burst of command frames (one corrupted, one over the rate limit) mid-step."""
    params = VehicleParams.load("default")
    states = []
    for burst in (True, False):
        clock = VirtualClock()
        core = PlantCore(Plant(params, vx0=20.0), clock=clock)
        enc = dbc.CommandEncoder()
        for k in range(30):
            torque = np.array([5.0, 5.0, 5.0, 5.0]) * k
            if k == 17:
                torque[2] += 1500.0
            frames = enc.encode(Commands(torque_nm=torque, steer_rad=np.full(4, 0.001 * k)))
            if k == 9:
                frames[1].data[0] ^= 0xFF
            t = 0.01 * k + 0.0023
            core.integrate_to(0.01 * k)
            clock.t = t
            if burst:
                core.receive_all(frames, t)
            else:
                for f in frames:
                    core.receive(f, t)
            core.integrate_to(0.01 * (k + 1))
        states.append((core.plant.t, core.summary(), core.intake.torque_nm.tolist(),
                       core.intake.steer_rad.tolist(), repr(core.plant.truth())))
    assert states[0] == states[1]
    summary = states[0][1]
    assert summary["commands_applied"] > 0 and summary["limit_violations"] > 0
    assert summary["e2e_rejects"]
