"""The lockstep engine's array path (frame bursts as rows) against its python-can path.

Oracles: the frame-by-frame forms the array path replaces, driven with the same frames:
``BusLogWriter.log`` of ``burst.messages()`` (byte for byte), ``PlantCore.publish``,
``EcuCore.feed_all``; and a whole lockstep run on python-can's virtual bus
(``run_lockstep(..., bursts=False)``), whose ``bus.blf`` must be the same bytes and whose
records the same values.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import can
import numpy as np
import pytest

import dbc
import ecu.node
from dbc.burst import FrameBurst
from dbc.types import Commands, Sensors
from ecu.calibration import Calibration
from ecu.node import EcuCore
from ecu.options import Options
from plant import Plant, VehicleParams
from plant.core import PlantCore, truth_table_for
from sil.rig.config import RunConfig
from sil.rig.lockstep import VirtualClock, run_lockstep
from sil.rig.records import BusLogWriter
from sil.scenario import maneuvers
from tests.sil_unit.test_lockstep_bursts import _straight


def _random_burst(rng: np.random.Generator, t: float) -> FrameBurst:
    n = int(rng.integers(0, 20))
    return FrameBurst([int(x) for x in rng.integers(0, 0x800, n)],
                      [int(x) for x in rng.integers(0, 9, n)],
                      rng.integers(0, 256, (n, 8), dtype=np.uint8), t)  # bytes past a DLC too


@pytest.mark.parametrize("background", [False, True])
def test_log_burst_writes_the_bytes_of_log(tmp_path: Path, background: bool) -> None:
    """Random IDs, DLCs 0..8 (the row's bytes past the DLC are garbage), bursts mixed with
    frames logged one by one, enough of them to fill several 128 KiB containers."""
    rng = np.random.default_rng(8)
    files = []
    for rows in (True, False):
        path = tmp_path / f"{rows}.blf"
        rng_k = np.random.default_rng(8)
        with BusLogWriter(path, background=background, compression_level=1) as w:
            for k in range(3000):
                t = 3.7 + 0.001 * k
                burst = _random_burst(rng_k, t)
                if rows:
                    w.log_burst(burst)
                else:
                    w.log(burst.messages())
                if k % 5 == 0:  # Messages between bursts: the ECU's frames
                    msgs = [can.Message(arbitration_id=0x100, data=bytes(6), timestamp=t,
                                        is_extended_id=False)]
                    w.log(msgs)
        files.append(path.read_bytes())
    assert files[0] == files[1]
    assert len(files[0]) > 3 * 128 * 1024 // 4  # several containers even compressed
    assert rng is not None


def test_publish_burst_is_publish() -> None:
    params = VehicleParams.load("default")
    got = []
    for rows in (True, False):
        plant = Plant(params, vx0=20.0)
        core = PlantCore(plant, clock=VirtualClock(), truth_table=truth_table_for(plant))
        out = []
        for k in range(25):
            core.integrate_to(0.01 * k)
            if rows:
                burst = core.publish_burst(0.01 * k)
                out.append((burst.timestamp, [(m.arbitration_id, bytes(m.data), m.dlc)
                                              for m in burst.messages()]))
            else:
                frames = core.publish(0.01 * k)
                out.append((0.01 * k, [(m.arbitration_id, bytes(m.data), m.dlc)
                                       for m in frames]))
        got.append((out, core.frames_encoded, core.truth_table.values().tobytes()))
    assert got[0] == got[1]


def test_feed_frames_is_feed_all() -> None:
    """Sensor bursts with corrupted rows, repeats, foreign IDs and the ECU's own command
    IDs (an echo and a foreign sender's frame) amid the sensor rows."""
    cal = Calibration.load("default")
    states = []
    for rows in (True, False):
        clock = VirtualClock()
        core = EcuCore(cal, Options(), _straight(), clock=clock)
        enc, cmd = dbc.SensorEncoder(), dbc.CommandEncoder()
        rng = np.random.default_rng(4)
        for k in range(40):
            clock.t = 0.01 * k
            frames = enc.encode(Sensors(vx_mps=22.0, x_m=0.22 * k,
                                        wheel_speed_rad_s=np.full(4, 70.0),
                                        wheel_load_n=cal.static_fz_n))
            own = cmd.encode(Commands(torque_nm=np.full(4, 10.0 + k)))
            if k % 3 == 0:
                core.feedback.note_sent(own[0])  # its echo: an own frame
            frames += own[:2]
            for f in frames:
                f.timestamp = clock.t
                if rng.integers(0, 6) == 0:
                    f.data[int(rng.integers(0, len(f.data)))] ^= 0x5A
            if k % 7 == 3:
                frames.append(frames[0])
            if k % 5 == 1:
                frames.append(can.Message(arbitration_id=0x7A1, data=bytes(8),
                                          timestamp=clock.t, is_extended_id=False))
            if rows:
                core.feed_frames(FrameBurst.from_messages(frames))
            else:
                core.feed_all(frames)
        rx = core.receiver
        value = rx.value()
        states.append((list(rx.rejects.items()), rx.accepted, rx.ignored, rx.stale(clock.t),
                       None if value is None else repr(value), core.summary()))
    assert states[0] == states[1]
    summary = states[0][5]
    assert states[0][1] > 0 and summary["own_command_echoes"] > 0
    assert summary["foreign_command_frames"] > 0


def _rows(rows) -> list:
    """Every field of every row, arrays as their bytes."""
    return [[(k, np.asarray(v).tobytes() if isinstance(v, np.ndarray) else v)
             for k, v in row.items()] for row in rows]


def _deterministic_step_time(monkeypatch: pytest.MonkeyPatch) -> None:
    """The ECU's step time (in its status frame) from a counter, not the wall clock, so
    two runs put the same bytes on the bus."""
    ticks = itertools.count()

    class _Time:
        def __getattr__(self, name: str):
            return getattr(time, name)

        @staticmethod
        def perf_counter() -> float:
            return next(ticks) * 3.7e-5

    monkeypatch.setattr(ecu.node, "time", _Time())


@pytest.mark.parametrize("faults", [(), ("kill-ecu:1.2",), ("kill-plant:1.1",),
                                    ("overrun:0.6:30:3",)])
def test_run_on_rows_is_the_run_on_python_can(tmp_path: Path, monkeypatch, faults) -> None:
    """The first 1.8 s of the DLC both ways (and with the faults that leave the frames
    alone): bus.blf the same bytes, the same records and summaries."""
    cfg = RunConfig(maneuver="dlc", mode="lockstep", faults=list(faults))
    man = maneuvers.build("dlc", speed_mps=cfg.speed_mps)
    runs = []
    for bursts in (None, False):
        _deterministic_step_time(monkeypatch)
        out = tmp_path / str(bursts)
        out.mkdir()
        raw = run_lockstep(cfg, man.reference, 1.8, out, bursts=bursts)
        ecu_side = {k: v for k, v in raw.ecu.items() if k != "ecu_step_ms"}
        runs.append(((out / "bus.blf").read_bytes(), ecu_side, raw.plant, raw.frames_logged,
                     raw.plant_rows.values().tobytes(), _rows(raw.ecu_rows), raw.killed))
    assert runs[0] == runs[1]
    assert runs[0][3] > 1000


def test_frame_faults_keep_the_python_can_path(tmp_path: Path, monkeypatch) -> None:
    """A run with frame faults or a foreign node never takes the array path, and asking
    for it there is refused."""
    called = []
    monkeypatch.setattr(PlantCore, "publish_burst",
                        lambda self, t: called.append(t) or pytest.fail("array path taken"))
    man = maneuvers.build("dlc", speed_mps=RunConfig(maneuver="dlc").speed_mps)
    for fault in ("sensor-drop:0.05", "foreign-crc:50"):
        cfg = RunConfig(maneuver="dlc", mode="lockstep", faults=[fault])
        out = tmp_path / fault.replace(":", "_")
        out.mkdir()
        raw = run_lockstep(cfg, man.reference, 0.3, out)
        assert raw.frames_logged > 0
        with pytest.raises(ValueError, match="frame bursts need"):
            run_lockstep(cfg, man.reference, 0.3, out, bursts=True)
    assert not called
