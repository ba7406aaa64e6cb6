"""Command chatter: the metric on synthetic signals, and trace and bus log agreeing on a run.

Oracles: hand-counted sign reversals of square waves, sines and ramps; the thresholds at
their exact boundaries in raw CAN units (5 Nm = 50 LSB, 0.05 deg = 5 LSB); and the bus
check's figure from bus.blf with the DBC alone, which must equal the trace's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dbc import limits
from sil.rig import buscheck
from sil.rig.config import RunConfig
from sil.rig.run import run
from sil.scenario.metrics import CHATTER_SIGNALS, chatter_share, command_chatter
from sil.scenario.trace import WHEEL_NAMES, Trace


def _trace(torque_nm: np.ndarray, steer_rad: np.ndarray) -> Trace:
    cols = {"t_s": np.arange(torque_nm.size) * 0.01}
    for w in WHEEL_NAMES:
        cols[f"torque_cmd_nm_{w}"] = torque_nm
        cols[f"steer_cmd_rad_{w}"] = steer_rad
    return Trace.from_columns(cols)


def test_period_two_square_wave_scores_one() -> None:
    u = np.where(np.arange(300) % 2 == 0, 300.0, -300.0)
    assert chatter_share(u, 5.0) == 1.0


def test_sine_and_ramp_score_zero() -> None:
    """A 1 Hz sine of 400 Nm sampled at 100 Hz reverses only at its peaks, where the steps
    are below 5 Nm (400 (2 pi / 100)^2 / 2 ~ 0.8 Nm): no chatter; a ramp never reverses."""
    t = np.arange(1000) * 0.01
    assert chatter_share(400.0 * np.sin(2 * math.pi * t), 5.0) == 0.0
    assert chatter_share(np.arange(100.0) * 10.0, 5.0) == 0.0


def test_share_counts_testable_periods() -> None:
    """One reversal in 10 samples (8 testable periods): 1/8; NaN samples are dropped."""
    u = np.array([0, 10, 20, 30, 40, 50, 40, 30, 20, 10], dtype=float)
    assert chatter_share(u, 5.0) == pytest.approx(1 / 8)
    u_nan = np.insert(u, 3, np.nan)
    assert chatter_share(u_nan, 5.0) == pytest.approx(1 / 8)
    assert math.isnan(chatter_share(np.array([1.0, 2.0]), 5.0))


@pytest.mark.parametrize("step_raw, counts", [(50, False), (51, True)])
def test_torque_threshold_boundary_in_raw_units(step_raw: int, counts: bool) -> None:
    """Exactly 5 Nm (50 LSB) is not chatter, 5.1 Nm (one LSB more) is: the trace's commands
    are compared as the bus carries them (float noise of raw x 0.1 cannot tip it)."""
    raw = np.where(np.arange(60) % 2 == 0, 1234, 1234 + step_raw)
    torque = np.array([limits.torque_raw_to_nm(int(r)) for r in raw])
    c = command_chatter(_trace(torque, np.zeros(60)))
    assert c["torque_FL"] == (1.0 if counts else 0.0)
    assert c["steer_FL"] == 0.0


@pytest.mark.parametrize("step_raw, counts", [(5, False), (6, True)])
def test_steer_threshold_boundary_in_raw_units(step_raw: int, counts: bool) -> None:
    raw = np.where(np.arange(60) % 2 == 0, -321, -321 + step_raw)
    steer = np.array([limits.steer_raw_to_rad(int(r)) for r in raw])
    c = command_chatter(_trace(np.zeros(60), steer))
    assert c["steer_RR"] == (1.0 if counts else 0.0)
    assert c["worst"] == (1.0 if counts else 0.0)
    assert c["worst_signal"] == ("steer_FL" if counts else "torque_FL")


def test_summary_names_every_signal() -> None:
    c = command_chatter(_trace(np.zeros(10), np.zeros(10)))
    assert set(c) == {*CHATTER_SIGNALS, "worst", "worst_signal"}
    assert set(buscheck.chatter_thresholds_raw()) == {
        f"{k}_{w}" for k in ("TrqDem", "StrDem") for w in WHEEL_NAMES}
    assert set(buscheck.chatter_thresholds_raw().values()) == {50, 5}


def test_trace_and_bus_log_agree(tmp_path: Path) -> None:
    """A lockstep step-yaw whose ECU assumes hardware actuators on an ideal plant (so it
    compensates a lag that is not there and its commands chatter): the summary's figure
    from the trace and the bus check's from bus.blf are the same for every signal."""
    cfg = RunConfig(maneuver="step-yaw", mode="lockstep", actuators="ideal",
                    ecu_actuators="hardware")
    summary = run(cfg, tmp_path, progress=False, plots=False)
    from_trace = summary["command_chatter"]
    from_bus = buscheck.check_blf(tmp_path / "bus.blf").command_chatter
    assert from_trace["worst"] > 0.05  # the mismatch chatters: a non-trivial comparison
    for name in CHATTER_SIGNALS:
        assert from_bus[name] == pytest.approx(from_trace[name], abs=1e-12), name
    assert summary["bus_check"]["command_chatter"]["worst"] == pytest.approx(from_trace["worst"])
