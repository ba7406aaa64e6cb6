"""SIL integration over the real cross-process bus (never skipped: CI runs them).

Two processes (python -m ecu, python -m plant) on vcan0 where the kernel has it, else
udp_multicast inside a private network namespace made by the launcher. Oracles:
the DBC-only bus check of bus.blf (an observer independent of both processes), the
plant's own intake counters, and the lockstep engine for agreement.
"""

from __future__ import annotations

import itertools
import json

import pytest
from stalls import run_unstalled

from sil.rig import buscheck, records
from sil.rig.config import RunConfig
from sil.rig.run import deterministic_view, run

pytestmark = pytest.mark.sil


#: The rig's own properties (real time completes, bus log, real time agrees with lockstep)
#: are probed on the gentle DLC: at the handling limit ("dlc") the outcome is sensitive to
#: timing by itself (in lockstep a 2 ms sensor delay or 1 % dropped command frames spin the
#: car), so a real-time/lockstep difference there would not isolate the rig.
RIG_DLC = "dlc-gentle"


@pytest.fixture(scope="module")
def dlc_realtime(tmp_path_factory):
    return run_unstalled(RunConfig(maneuver=RIG_DLC, mode="realtime"),
                         tmp_path_factory.mktemp("dlc_rt"), plots=True)


@pytest.fixture(scope="module")
def dlc_lockstep(tmp_path_factory):
    out = tmp_path_factory.mktemp("dlc_ls")
    return run(RunConfig(maneuver=RIG_DLC, mode="lockstep"), out, progress=False,
               plots=False), out


def _assert_no_unexplained_safe_state(s: dict) -> None:
    """SAFE is only acceptable as the documented reaction to a timing fault the run itself
    recorded: the shared VM stalling the plant (late publications) or the ECU (overruns)."""
    if s["safe_state_entered"]:
        assert s["plant_late_publications"] > 0 or s["overruns"] > 0, s["safe_state_reason"]


def test_dlc_realtime_completes_on_course(dlc_realtime) -> None:
    summary, out = dlc_realtime
    assert summary["crashed"] == []
    assert summary["process_return_codes"] == {"plant": 0, "ecu": 0}
    assert summary["ok"], summary["bus_check"]
    assert summary["limit_violations"] == 0
    assert summary["monitor_blocks"] == 0
    _assert_no_unexplained_safe_state(summary)
    assert summary["cycles"] >= 0.95 * summary["duration_s"] / 0.01
    assert summary["max_lateral_error_m"] < 0.5
    for name in ("bus.blf", "summary.json", "trace.csv", "path.png", "yaw_rate.png",
                 "friction_plane.png"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["maneuver"] == RIG_DLC


def test_bus_log_alone_shows_limits_and_one_frame_per_period(dlc_realtime) -> None:
    """Oracle: bus.blf + the DBC only; raw-unit limits and period rule hold for every frame."""
    _, out = dlc_realtime
    check = buscheck.check_blf(out / "bus.blf")
    assert check.command_frames > 1000
    assert check.magnitude_or_rate_violations == 0, check.violation_examples
    assert check.double_frames_in_cycle == 0
    assert check.window_violations == 0


def test_realtime_and_lockstep_agree(dlc_realtime, dlc_lockstep) -> None:
    rt, _ = dlc_realtime
    ls, _ = dlc_lockstep
    assert abs(rt["max_lateral_error_m"] - ls["max_lateral_error_m"]) < 0.05


def test_lockstep_repeats_are_identical(dlc_lockstep, tmp_path) -> None:
    first, _ = dlc_lockstep
    again = run(RunConfig(maneuver=RIG_DLC, mode="lockstep"), tmp_path, progress=False,
                plots=False)
    assert deterministic_view(again) | {"out_dir": None} == deterministic_view(first) | {
        "out_dir": None
    }


def _rows(out) -> list[dict]:
    """The ECU's cycle rows with ``t_rel``: release time since its first cycle."""
    rows = list(records.read_ecu_rows(out))
    t0 = rows[0]["t_mono_s"]
    return [r | {"t_rel": r["t_mono_s"] - t0} for r in rows]


def _injected(rows: list[dict]) -> list[int]:
    """Indices of the cycles the overrun fault delayed, found by their own mark (the ECU
    records the delay it injected), never by guessing which cycle came at what time."""
    return [i for i, r in enumerate(rows) if r.get("injected_delay_ms")]


def _first_release_at_or_after(rows: list[dict], i: int, t_s: float) -> None:
    """Cycle i is the first released at or after ``t_s`` on the ECU's own schedule clock
    (``injected_at_s``: seconds since its first slot, which a loaded start may skip, so
    rows[0] is no anchor); the cycle before it was released earlier."""
    at = rows[i]["injected_at_s"]
    before = at - (rows[i]["t_mono_s"] - rows[i - 1]["t_mono_s"])
    assert before < t_s - 1e-6 <= at, (before, at)


def _whole_periods_later(a: dict, b: dict, at_least: int) -> None:
    """No catch-up: the next release is the next future slot, a whole number of periods on."""
    periods = (b["t_rel"] - a["t_rel"]) / 0.01
    assert periods == pytest.approx(round(periods), abs=1e-4), periods
    assert round(periods) >= at_least, periods


def test_injected_overruns_are_counted_without_burst_and_k_give_safe(tmp_path) -> None:
    """Three 15 ms compute delays in a row at t = 2 s: K = 3 consecutive overruns -> safe.

    Each delayed cycle misses its deadline (15 ms > the 10 ms budget by itself), so the
    next release is the slot after next: 2.00, 2.02, 2.04 s on an idle machine (a loaded
    one may push a wake-up past a further slot; never earlier). A shared VM can add an
    overrun of its own elsewhere in the run; the summary counts those too, so the count
    is checked as at least 3."""
    s = run(RunConfig(maneuver="dlc", faults=("overrun:2.0:15:3",)), tmp_path, progress=False,
            plots=False)
    rows = _rows(tmp_path)
    idx = _injected(rows)
    assert len(idx) == 3 and idx == list(range(idx[0], idx[0] + 3))  # consecutive cycles
    _first_release_at_or_after(rows, idx[0], 2.0)
    injected = [rows[i] for i in idx]
    assert all(c["overrun"] and c["injected_delay_ms"] == 15.0 for c in injected)
    for a, b in itertools.pairwise(injected):
        _whole_periods_later(a, b, at_least=2)
    assert s["overruns"] >= 3
    assert s["missed_command_periods"] >= 3
    assert s["safe_state_entered"] and s["safe_state_reason"] == "overruns"
    check = buscheck.check_blf(tmp_path / "bus.blf")
    assert check.ok, check.as_dict()
    assert s["limit_violations"] == 0


def test_single_overrun_is_counted_and_no_burst_follows(tmp_path) -> None:
    """One 15 ms delay at t = 2 s: that cycle (found by its mark) overruns, the next release
    is a whole number of periods later, at least the slot after next (no catch-up burst),
    the next cycle is DEGRADED and, K = 3 being far, no SAFE follows unless the machine
    itself added overruns or stalled the plant (recorded in the summary)."""
    s = run(RunConfig(maneuver="dlc", faults=("overrun:2.0:15:1",)), tmp_path, progress=False,
            plots=False)
    rows = _rows(tmp_path)
    idx = _injected(rows)
    assert len(idx) == 1
    i = idx[0]
    first, after = rows[i], rows[i + 1]
    _first_release_at_or_after(rows, i, 2.0)
    assert first["overrun"] and first["injected_delay_ms"] == 15.0
    _whole_periods_later(first, after, at_least=2)
    assert s["overruns"] >= 1
    modes = [c["mode"] for c in rows[i:i + 8]]
    if modes[0] == "startup":
        # a machine so loaded that the plant was not publishing yet 2 s after the ECU's
        # first release (STARTUP ignores overruns): recorded, nothing more to judge here
        assert sum(r["mode"] == "startup" for r in rows) >= 200, modes
    else:
        assert modes[1] in ("degraded", "safe"), modes
        if "safe" in modes:  # only with overruns the machine added (K = 3 in a row)
            assert s["overruns"] >= 3 or s["plant_late_publications"] > 0, modes
    _assert_no_unexplained_safe_state(s)
    assert buscheck.check_blf(tmp_path / "bus.blf").ok
    assert s["limit_violations"] == 0


def test_killed_plant_drives_ecu_to_safe_state(tmp_path) -> None:
    s = run(RunConfig(maneuver="dlc", faults=("kill-plant:2.0",)), tmp_path, progress=False,
            plots=False)
    assert "plant" in s["processes_killed_by_fault"]
    assert s["crashed"] == []
    assert s["safe_state_entered"] and s["safe_state_reason"] == "sensor_timeout"


def test_killed_ecu_makes_plant_actuators_fail_safe(tmp_path) -> None:
    s = run(RunConfig(maneuver="dlc", faults=("kill-ecu:2.0",)), tmp_path, progress=False,
            plots=False)
    assert "ecu" in s["processes_killed_by_fault"]
    assert s["plant_failsafe_entries"] >= 1
    assert s["limit_violations"] == 0
