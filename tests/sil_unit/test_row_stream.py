"""The real-time processes' row streams (``dbc.rowstream``, ``ecu.cycle_record.CycleStream``).

Oracles: the values written (round trip, and ``numpy.load`` as a user reads the file), a
file cut off as a killed writer leaves it, and the JSON-lines rows the processes wrote
before: the same recorded cycles written both ways give the same rows, trace and summary.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

import sil.rig.lockstep as lockstep
from dbc import rowstream
from ecu.cycle_record import REALTIME_LAYOUT, CycleStream
from ecu.node import cycle_row
from plant.core import truth_row_layout
from sil.rig import buscheck, records
from sil.rig.config import RunConfig
from sil.rig.rows import CycleRows
from sil.rig.run import compose_summary, frames_sent_total
from sil.scenario import maneuvers

LAYOUT = (("t", 0), ("w", 3), ("flag", 0), ("v", 2))


def _rows(n: int) -> np.ndarray:
    rng = np.random.default_rng(7)
    return rng.normal(size=(n, 7)) * 10.0 ** rng.integers(-300, 300, size=(n, 7))


def test_round_trip_and_numpy_load(tmp_path: Path) -> None:
    path = tmp_path / "rows.npy"
    want = _rows(123)
    w = rowstream.RowStreamWriter(path, LAYOUT, flush_rows=10)
    for k, row in enumerate(want):
        w.new_row()[:] = row
        if k % 3 == 0:
            w.flush_due()
    w.close()
    layout, got = rowstream.read(path)
    assert layout == LAYOUT and np.array_equal(got, want)  # bit for bit
    plain = np.load(path)  # what a user does: one call, named columns
    assert plain.dtype.names == ("t", "w[0]", "w[1]", "w[2]", "flag", "v[0]", "v[1]")
    assert plain.shape == (123,)
    assert np.array_equal(plain["w[2]"], want[:, 3]) and np.array_equal(plain["v[1]"], want[:, 6])
    assert rowstream.read_header(path)[2] == 123


def test_empty_stream(tmp_path: Path) -> None:
    path = tmp_path / "rows.npy"
    rowstream.RowStreamWriter(path, LAYOUT).close()
    layout, got = rowstream.read(path)
    assert layout == LAYOUT and got.shape == (0, 7) and np.load(path).shape == (0,)


def test_layout_names_round_trip() -> None:
    for layout in (LAYOUT, REALTIME_LAYOUT, truth_row_layout(), (("a", 1), ("b", 0))):
        assert rowstream.layout_from_names(rowstream.field_names(layout)) == tuple(layout)
    with pytest.raises(ValueError):  # would read back as a column "a" of width 1
        rowstream.field_names((("a[0]", 0), ("b", 1)))


@pytest.mark.parametrize("cut_bytes", [0, 1, 8, 55])
def test_a_killed_writer_leaves_every_whole_record(tmp_path: Path, cut_bytes: int) -> None:
    """Killed after two writes of 10 records, with part of a third write on disk."""
    path = tmp_path / "rows.npy"
    want = _rows(25)
    w = rowstream.RowStreamWriter(path, LAYOUT, flush_rows=10)
    for row in want:
        w.new_row()[:] = row
        w.flush_due()
    # 20 records written, 5 buffered: the kill loses those; a partial write leaves bytes
    with open(path, "ab") as fh:
        fh.write(want[20].tobytes()[:cut_bytes] if cut_bytes < 56 else want[20].tobytes())
    _, got = rowstream.read(path)
    assert np.array_equal(got, want[:20])
    assert np.array_equal(np.load(path)["t"], want[:20, 0])  # the header counts 20
    w.close()  # the test's own writer: the rest lands after the cut bytes


def test_not_a_stream_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "rows.npy"
    np.save(path, np.zeros(3, dtype=[("a", "<f4")]))
    with pytest.raises(ValueError):
        rowstream.read(path)
    path.write_bytes(b"\x93NUM")
    with pytest.raises(ValueError):
        rowstream.read(path)


def _recorded(monkeypatch, tmp: Path):
    """A short lockstep run with faults (cycles without output, safe state), every ECU
    cycle's result captured as the engine records it."""
    cycles: list[tuple] = []
    append = CycleRows.append

    def spy(self, result, t_release_s, t_sent_s, overran):
        cycles.append((result, t_release_s, t_sent_s, overran))
        append(self, result, t_release_s, t_sent_s, overran)

    monkeypatch.setattr(CycleRows, "append", spy)
    cfg = RunConfig(maneuver="dlc", mode="lockstep", faults=("overrun:0.5:30:3",
                                                                 "kill-plant:1.2"))
    man = maneuvers.build(cfg.maneuver, speed_mps=cfg.speed_mps)
    raw = lockstep.run_lockstep(cfg, man.reference, 1.6, tmp)
    return cfg, man, raw, cycles


def _write_both(raw, cycles, jsonl_dir: Path, stream_dir: Path) -> None:
    """The same cycles as the processes wrote them before (JSON lines) and now (streams)."""
    stream = CycleStream(stream_dir / "ecu_rows.npy", flush_rows=7)
    with open(jsonl_dir / "ecu_rows.jsonl", "w") as fh:
        for k, (result, t_rel, t_sent, overran) in enumerate(cycles):
            rx_ms, burst = 0.01 * k, k % 3 != 0
            injected = 4.5 if k == 40 else 0.0
            row = cycle_row(result, t_rel, t_sent, overran)
            row["rx_to_compute_ms"] = rx_ms
            row["complete_burst"] = burst
            if injected > 0.0:
                row["injected_delay_ms"], row["injected_at_s"] = injected, 0.4
            fh.write(json.dumps(row) + "\n")
            stream.append(result, t_rel, t_sent, overran, rx_ms, burst,
                          injected if injected > 0.0 else math.nan,
                          0.4 if injected > 0.0 else math.nan)
            stream.flush_due()
    stream.close()
    truth = rowstream.RowStreamWriter(stream_dir / "plant_rows.npy", truth_row_layout())
    with open(jsonl_dir / "plant_rows.jsonl", "w") as fh:
        for i in range(len(raw.plant_rows)):
            d = raw.plant_rows[i]
            fh.write(json.dumps({k: getattr(v, "tolist", lambda v=v: v)() for k, v in d.items()})
                     + "\n")
            truth.new_row()[:] = raw.plant_rows.values()[i]
            truth.flush_due()
    truth.close()
    for d in (jsonl_dir, stream_dir):
        (d / "ecu_stats.json").write_text(json.dumps(raw.ecu))
        (d / "plant_stats.json").write_text(json.dumps(raw.plant))


def test_stream_gives_the_rows_trace_and_summary_of_the_json_lines(monkeypatch) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        cfg, man, raw, cycles = _recorded(monkeypatch, base)
        a, b = base / "jsonl", base / "stream"
        a.mkdir()
        b.mkdir()
        _write_both(raw, cycles, a, b)
        launcher = {"return_codes": {"ecu": 0, "plant": 0}, "frames_logged": 10}
        old = records.RunRecords.from_realtime(launcher, a)
        new = records.RunRecords.from_realtime(launcher, b)
        assert isinstance(new.ecu_rows, CycleRows) and isinstance(old.ecu_rows, list)
        assert len(new.ecu_rows) == len(old.ecu_rows) == len(cycles) > 100
        assert list(new.ecu_rows) == old.ecu_rows
        assert new.ecu_rows.modes == [r["mode"] for r in old.ecu_rows]
        assert {r["mode"] for r in old.ecu_rows} >= {"normal", "safe"}
        assert [dict(r) | {k: np.asarray(v).tolist() for k, v in r.items()}
                for r in new.plant_rows] == old.plant_rows
        t_old = records.build_trace(old.plant_rows, old.ecu_rows)
        t_new = records.build_trace(new.plant_rows, new.ecu_rows)
        assert t_old.columns == t_new.columns and len(t_new) == len(raw.plant_rows)
        for name in t_old.columns:
            assert np.array_equal(t_old[name], t_new[name], equal_nan=True), name
        bus = buscheck.check_blf(base / "bus.blf", frames_sent=frames_sent_total(old))
        s_old = compose_summary(cfg, man, t_old, old, bus, "test", 1.0, base)
        s_new = compose_summary(cfg, man, t_new, new, bus, "test", 1.0, base)
        assert json.dumps(s_old, sort_keys=True) == json.dumps(s_new, sort_keys=True)


def test_a_killed_ecu_stream_reads_up_to_its_last_write(monkeypatch) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        _, _, raw, cycles = _recorded(monkeypatch, base)
        a, b = base / "jsonl", base / "stream"
        a.mkdir()
        b.mkdir()
        _write_both(raw, cycles, a, b)
        path = b / "ecu_rows.npy"
        _, offset, _ = rowstream.read_header(path)
        record = 8 * sum(max(w, 1) for _, w in REALTIME_LAYOUT)
        path.write_bytes(path.read_bytes()[: offset + 70 * record + record // 2])
        rows = records.read_ecu_rows(b)
        want = [json.loads(line) for line in (a / "ecu_rows.jsonl").read_text().splitlines()]
        assert len(rows) == 70 and list(rows) == want[:70]
