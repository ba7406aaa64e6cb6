"""The run summary printed by ``sil run``: an interrupted run says where it stopped.

Oracle: the ECU's cycle count times the fixed 10 ms period (``dbc.limits``).
"""

from __future__ import annotations

import pytest

from sil.cli import print_summary


def _summary(**extra) -> dict:
    pct = {"p50": 0.1, "p99": 0.2, "max": 0.3}
    return {
        "maneuver": "dlc", "mode": "realtime", "transport": "udp_multicast",
        "options": {}, "config": {"sensors": "realistic", "seed": 0}, "duration_s": 3.0,
        "cycles": 169, "overruns": 0, "missed_command_periods": 0, "ecu_step_ms": pct,
        "sensor_to_command_ms": pct, "limit_violations": 0, "monitor_blocks": 0,
        "e2e_rejects_total": 0, "safe_state_entered": False, "safe_state_reason": None,
        "bus_check": {"ok": True}, "command_chatter": None, "out_dir": "runs/x",
        "interrupted": False, "interrupted_by": None,
    } | extra


def test_a_complete_run_prints_the_maneuver_duration(capsys: pytest.CaptureFixture) -> None:
    print_summary(_summary())
    out = capsys.readouterr().out
    assert "duration 3.00 s  cycles 169" in out
    assert "stopped" not in out


def test_an_interrupted_run_prints_where_it_stopped(capsys: pytest.CaptureFixture) -> None:
    print_summary(_summary(interrupted=True, interrupted_by="SIGINT"))
    out = capsys.readouterr().out
    assert "duration 3.00 s (stopped by SIGINT after 169 cycles, 1.69 s)" in out
