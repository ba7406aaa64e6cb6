"""The lockstep engine's records as columns, against the dict rows they replace.

Oracles: ``ecu.node.cycle_row`` (the ECU's own record of a cycle, captured at the moment
the engine records it), ``Plant.truth()`` for the truth rows, and the row-by-row join
``build_trace_reference`` for the trace; runs cover every constraint set and faults that
make cycles without output (safe state after a kill of the plant, overruns).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

import sil.rig.lockstep as lockstep
from ecu.node import cycle_row
from plant.core import RowTable
from sil.rig import records
from sil.rig.config import RunConfig
from sil.rig.rows import CycleRows
from sil.scenario import maneuvers


def test_row_table_across_blocks() -> None:
    t = RowTable((("a", 0), ("flag", 0), ("w", 3)), bools=("flag",), block_rows=4)
    for k in range(10):
        r = t.new_row()
        r[0], r[1], r[2:5] = k, k % 2, (k, 2 * k, 3 * k)
    assert len(t) == 10 and t.width == 5
    assert np.array_equal(t.column("a"), np.arange(10.0))
    assert t.column("w").shape == (10, 3) and t.column("w")[7].tolist() == [7, 14, 21]
    row = t[9]
    assert row["a"] == 9.0 and row["flag"] is True and row["w"].tolist() == [9, 18, 27]
    assert t[-1]["a"] == 9.0 and [r["a"] for r in t[2:4]] == [2.0, 3.0]
    assert t.values().shape == (10, 5)
    with pytest.raises(IndexError):
        t[10]


def _run(monkeypatch, cfg: RunConfig, duration_s: float):
    """A lockstep run, with every cycle's ``cycle_row`` dict captured as it is recorded."""
    want: list[dict] = []
    append = CycleRows.append

    def spy(self, result, t_release_s, t_sent_s, overran):
        want.append(cycle_row(result, t_release_s, t_sent_s, overran))
        append(self, result, t_release_s, t_sent_s, overran)

    monkeypatch.setattr(CycleRows, "append", spy)
    man = maneuvers.build(cfg.maneuver, speed_mps=cfg.speed_mps)
    with tempfile.TemporaryDirectory() as tmp:
        raw = lockstep.run_lockstep(cfg, man.reference, duration_s, Path(tmp))
    return raw, want


def _same_trace(a, b) -> None:
    assert a.columns == b.columns
    for name in a.columns:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


@pytest.mark.parametrize(("constraint", "faults"), [
    ("afv", ()), ("box", ()), ("octagon", ()), ("circle", ()),
    ("afv", ("overrun:0.5:30:3", "kill-plant:1.2")),
])
def test_cycle_rows_are_cycle_row_and_trace_is_the_row_join(monkeypatch, constraint,
                                                            faults) -> None:
    cfg = RunConfig(maneuver="dlc", mode="lockstep", constraint=constraint, faults=faults)
    raw, want = _run(monkeypatch, cfg, 1.6)
    rows = raw.ecu_rows
    assert isinstance(rows, CycleRows) and rows.column("t_mono_s") is not None
    assert len(rows) == len(want) > 100
    assert list(rows) == want
    assert rows.modes == [r["mode"] for r in want]
    assert isinstance(raw.plant_rows, RowTable)
    _same_trace(records.build_trace(raw.plant_rows, rows),
                records.build_trace_reference(list(raw.plant_rows), want))


def test_a_cycle_that_does_not_fit_turns_the_table_into_dicts(monkeypatch) -> None:
    """A cycle the layout cannot hold (``_store`` says so, as for polygons beyond the
    table's width): every row is still cycle_row's, now as dicts."""
    store = CycleRows._store
    calls = {"n": 0}

    def refuse_one(self, result, *args):
        calls["n"] += 1
        kind = store(self, result, *args)
        return None if calls["n"] == 150 else kind

    monkeypatch.setattr(CycleRows, "_store", refuse_one)
    raw, want = _run(monkeypatch, RunConfig(maneuver="dlc", mode="lockstep"), 2.0)
    assert raw.ecu_rows.column("t_mono_s") is None  # the dict form
    assert list(raw.ecu_rows) == want
    _same_trace(records.build_trace(raw.plant_rows, raw.ecu_rows),
                records.build_trace_reference(list(raw.plant_rows), want))


def test_polygons_wider_than_the_table_do_not_fit() -> None:
    from types import SimpleNamespace

    from ecu.node import Mode

    rows = CycleRows()
    diag = SimpleNamespace(demand=np.zeros(3), achieved=np.zeros(3), f_alloc=np.zeros(8),
                           fz_hat=np.zeros(4), solver_status=0, solver_iterations=1,
                           fallback="none", e_y_m=0.0, e_phi_rad=0.0, yaw_rate_ref_rad_s=0.0,
                           s_m=0.0, steer_target_rad=np.zeros(4), slip_angle_rad=np.zeros(4),
                           sensor_faults=(), errors=(), polygons=np.ones((4, 30, 2)))
    result = SimpleNamespace(mode=Mode.NORMAL, step_us=1.0, blocked=0, commands=None,
                             output=SimpleNamespace(diagnostics=diag))
    assert rows._store(result, 0.0, 0.0, False) is None


def test_truth_rows_are_plant_truth() -> None:
    import math

    from plant import Plant, VehicleParams
    from plant.core import PlantCore, truth_table_for

    plant = Plant(VehicleParams.load("default"), vx0=15.0)
    dicts: list[dict] = []
    table = truth_table_for(plant)
    assert table is not None
    core = PlantCore(plant, clock=lambda: 0.0, on_row=dicts.append, truth_table=table)
    for k in range(40):
        core.publish(k * 0.01)
        plant.command(torque_nm=[40.0, 40.0, -60.0, 10.0],
                      steer_rad=[0.03 * math.sin(k / 5.0)] * 2 + [0.0, -0.01])
        plant.advance(0.01)
    assert len(table) == len(dicts) == 40
    for got, want in zip(table, dicts, strict=True):
        assert list(got) == list(want)
        for key, value in want.items():
            assert np.array_equal(np.asarray(got[key]), np.asarray(value)), key
            assert type(got[key]) is type(value) or isinstance(value, np.floating), key
