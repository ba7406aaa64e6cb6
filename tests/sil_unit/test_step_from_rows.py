"""A run whose ECU wrote no stats file (killed) still reports its step times from its rows.

Oracle: the ECU's own step percentiles (``ecu_step_ms`` of its summary), which take the
same per-cycle step times the row stream records; both row forms (columns, dicts) agree.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sil.rig.config import RunConfig
from sil.rig.lockstep import run_lockstep
from sil.rig.run import step_from_rows
from sil.scenario import maneuvers


def test_step_percentiles_from_the_rows_equal_the_ecus_own(tmp_path: Path) -> None:
    cfg = RunConfig(maneuver="step-yaw", mode="lockstep")
    man = maneuvers.build("step-yaw", speed_mps=cfg.speed_mps)
    raw = run_lockstep(cfg, man.reference, 1.5, tmp_path)
    own = raw.ecu["ecu_step_ms"]
    from_columns = step_from_rows(raw.ecu_rows)
    from_dicts = step_from_rows(list(raw.ecu_rows))
    for key in ("p50", "p99", "max"):
        assert from_columns[key] == pytest.approx(own[key], rel=1e-12)
        assert from_dicts[key] == pytest.approx(own[key], rel=1e-12)


def test_no_rows_give_no_step_figures() -> None:
    """NaN, written as null in summary.json, as before for a run without stats."""
    assert all(math.isnan(v) for v in step_from_rows([]).values())
