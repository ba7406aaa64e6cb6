"""Run outcomes: exit codes, validity, strict JSON, stale records, bus-log completeness.

Oracles: the exit-code table of sil/rig/outcome.py (each code distinct, the stated
precedence); RFC 8259 (no NaN/Infinity: Python's json with ``allow_nan=False`` as the
strict parser); the bus check's own rules on logs built by hand with known losses.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

import dbc
from dbc.types import Commands, EcuStatus, Sensors
from sil import cli
from sil.rig import buscheck, outcome, validate
from sil.rig.config import RunConfig
from sil.rig.records import read_jsonl
from sil.rig.run import run


def test_exit_codes_are_distinct_and_documented() -> None:
    codes = [outcome.EXIT_OK, outcome.EXIT_BAD_INPUT, outcome.EXIT_LIMIT_VIOLATION,
             outcome.EXIT_CRASHED, outcome.EXIT_INVALID_RUN, outcome.EXIT_SIGINT,
             outcome.EXIT_SIGTERM]
    assert codes == [0, 2, 3, 4, 5, 130, 143]
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    for code in codes:
        assert f"| {code} |" in readme, code


def _summary(**kw) -> dict:
    base = {"interrupted": False, "interrupted_by": None, "crashed": [], "limit_violations": 0,
            "bus_check": {"status": "ok"}, "invalid_reasons": []}
    return base | kw


@pytest.mark.parametrize(("kw", "code"), [
    ({}, 0),
    ({"invalid_reasons": ["no_traffic"]}, 5),
    ({"limit_violations": 1, "invalid_reasons": ["x"]}, 3),
    ({"bus_check": {"status": "violation"}}, 3),
    ({"bus_check": {"status": "incomplete"}}, 0),  # incompleteness alone is no violation
    ({"crashed": ["ecu"], "limit_violations": 4, "invalid_reasons": ["x"]}, 4),
    ({"interrupted": True, "interrupted_by": "SIGINT", "crashed": ["ecu"]}, 130),
    ({"interrupted": True, "interrupted_by": "SIGTERM"}, 143),
])
def test_exit_code_precedence(kw: dict, code: int) -> None:
    assert outcome.exit_code(_summary(**kw)) == code


def test_summary_is_strict_json_with_null_reasons(tmp_path: Path) -> None:
    doc = {"a": math.nan, "b": {"c": [1.0, math.inf, -math.inf]}, "d": 2.5, "e": None}
    written = outcome.write_summary(tmp_path / "s.json", doc)
    text = (tmp_path / "s.json").read_text()
    parsed = json.loads(text, parse_constant=lambda name: pytest.fail(f"{name} in the JSON"))
    assert parsed["a"] is None and parsed["b"]["c"] == [1.0, None, None] and parsed["d"] == 2.5
    assert parsed["null_reasons"] == {"a": "not finite: nan", "b.c[1]": "not finite: inf",
                                      "b.c[2]": "not finite: -inf"}
    assert written == parsed


def test_prepare_out_refuses_an_earlier_run_and_force_clears_every_record(tmp_path) -> None:
    for name in validate.RECORD_FILES:
        (tmp_path / name).write_text("old")
    (tmp_path / "mine.txt").write_text("keep")
    with pytest.raises(ValueError, match="holds an earlier run"):
        validate.prepare_out(tmp_path, force=False)
    validate.prepare_out(tmp_path, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_stale_records_of_an_earlier_run_never_reach_the_summary(tmp_path) -> None:
    """A stats file left by an earlier run (its ECU killed, say) is deleted before the new
    run starts; the summary holds this run's numbers only."""
    (tmp_path / "ecu_stats.json").write_text(json.dumps({"cycles": 99999, "overruns": 777}))
    s = run(RunConfig(maneuver="step-yaw", mode="lockstep"), tmp_path, progress=False,
            plots=False, force=True)
    assert not (tmp_path / "ecu_stats.json").exists()
    assert s["cycles"] == 500 and s["overruns"] == 0
    assert s["exit_code"] == 0 and s["valid"] and s["frames_lost_in_log"] == 0
    json.loads((tmp_path / "summary.json").read_text(),
               parse_constant=lambda name: pytest.fail(f"{name} in summary.json"))


def test_a_run_where_nothing_happened_is_invalid() -> None:
    s = {"bus_check": {"frames": 0, "sensor_frames": 0, "command_frames": 0,
                       "frames_lost_in_log": 0}}
    reasons = outcome.invalid_reasons(s, [{"mode": "startup"}] * 10)
    assert reasons[0].startswith("no_traffic") and reasons[1] == "ecu_never_left_startup"
    ok = {"bus_check": {"frames": 10, "sensor_frames": 5, "command_frames": 4,
                        "frames_lost_in_log": 0}}
    assert outcome.invalid_reasons(ok, [{"mode": "startup"}, {"mode": "normal"}]) == []
    lossy = {"bus_check": dict(ok["bus_check"], frames_lost_in_log=3)}
    assert outcome.invalid_reasons(lossy, [{"mode": "normal"}]) == ["frames_lost_in_log: 3"]


def test_a_refused_rerun_keeps_the_earlier_summary_and_its_stamps_say_so(tmp_path) -> None:
    """Re-running into the same --out without --force is refused (exit 2) and leaves the
    earlier summary as it was: its ``started_unix_s`` names the invocation that wrote it
    (before the refused one began), so a timing read from it is recognisably stale."""
    argv = ["run", "step-yaw", "--mode", "lockstep", "--duration", "1.5", "--no-plots",
            "--quiet", "--out", str(tmp_path)]
    before = time.time()
    assert cli.main(argv) == 0
    first = json.loads((tmp_path / "summary.json").read_text())
    after = time.time()
    assert before <= first["started_unix_s"] <= first["first_cycle_unix_s"] <= after
    assert first["process_started_unix_s"] <= first["started_unix_s"]
    refused_at = time.time()
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    again = json.loads((tmp_path / "summary.json").read_text())
    assert again == first and again["started_unix_s"] < refused_at
    assert cli.main([*argv, "--force"]) == 0
    forced = json.loads((tmp_path / "summary.json").read_text())
    assert forced["started_unix_s"] >= refused_at


@pytest.mark.slow
def test_the_command_exits_with_everything_written(tmp_path: Path) -> None:
    """``python -m sil run`` (the console script's entry) skips the interpreter teardown:
    its exit code, printed summary, records and plots are all there, and bad input is
    still one line and exit 2."""
    out = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "sil", "run", "step-yaw", "--mode", "lockstep",
                          "--duration", "1.5", "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"written to {out}" in res.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == 0
    assert len((out / "trace.csv").read_text().splitlines()) == summary["cycles"] + 2
    for name in ("path.png", "yaw_rate.png", "friction_plane.png", "commands.png"):
        assert (out / name).stat().st_size > 0, name
    bad = subprocess.run([sys.executable, "-m", "sil", "run", "dlc", "--speed", "500"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("sil: error: ")
    assert bad.stderr.strip().count("\n") == 0


def test_truncated_last_jsonl_line_is_left_out(tmp_path: Path) -> None:
    path = tmp_path / "rows.jsonl"
    path.write_text('{"a": 1}\n{"a": 2}\n{"a": ')
    assert read_jsonl(path) == [{"a": 1}, {"a": 2}]


# --- bus-log completeness ----------------------------------------------------------------

def _cycles(n: int, double_at: int | None = None) -> list[can.Message]:
    """n ECU cycles as on the wire: 4 command frames, then the status frame (10 ms apart);
    cycle ``double_at`` sends its command frames twice (a catch-up burst)."""
    cmd, st = dbc.CommandEncoder(), dbc.StatusEncoder()
    frames = []
    for k in range(n):
        t = k * 0.01
        for m in cmd.encode(Commands()) + (cmd.encode(Commands()) if k == double_at else []):
            m.timestamp = t
            frames.append(m)
        for m in st.encode(EcuStatus(cycle_counter=k + 1)):
            m.timestamp = t + 0.0001
            frames.append(m)
    return frames


def test_lost_status_frames_never_show_as_double_frames() -> None:
    """Without the status frame between them, two cycles' commands look like doubles in one
    cycle: the counter gap shows the loss, the stretch is not judged, no violation."""
    frames = _cycles(20)
    status_ids = dbc.STATUS_FRAME_IDS
    lossy = [m for i, m in enumerate(frames) if not (m.arbitration_id in status_ids
                                                     and i // 5 in (4, 9, 10))]
    check = buscheck.check_frames(lossy)
    assert check.double_frames_in_cycle == 0 and check.cycles_not_delimited == 2
    assert check.status == "ok"
    # the same log with a real double frame is still caught
    assert buscheck.check_frames(_cycles(20, double_at=3)).double_frames_in_cycle == 4


def test_sensor_to_command_counts_only_responses_to_new_sensor_frames() -> None:
    """Latency is measured from the newest sensor frame to a cycle's first command frame,
    for cycles with a sensor frame since the previous commands; the cycles after the
    plant fell silent (it stops first at the end of a run) are counted apart."""
    enc = dbc.SensorEncoder()
    frames: list[can.Message] = []
    for k, cycle in enumerate(_chunks(_cycles(10), 5)):
        t = k * 0.01
        if k < 7:  # the plant publishes 0.8 ms before the commands; silent from cycle 7
            for m in enc.encode(Sensors()):
                m.timestamp = t - 0.0008
                frames.append(m)
        frames.extend(cycle)
    check = buscheck.check_frames(frames)
    assert check.sensor_to_command_ms["max"] == pytest.approx(0.8)
    assert check.sensor_to_command_ms["p50"] == pytest.approx(0.8)
    assert check.command_cycles_without_new_sensors == 3
    assert check.as_dict()["command_cycles_without_new_sensors"] == 3


def _chunks(frames: list[can.Message], n: int) -> list[list[can.Message]]:
    return [frames[i:i + n] for i in range(0, len(frames), n)]


def test_frames_lost_in_log_make_the_check_incomplete(tmp_path: Path) -> None:
    frames = _cycles(10)
    path = tmp_path / "bus.blf"
    with can.BLFWriter(path) as blf:
        for m in frames[:-3]:
            blf.on_message_received(m)
    check = buscheck.check_blf(path, frames_sent=len(frames))
    assert check.frames_lost_in_log == 3 and check.status == "incomplete" and not check.ok
    assert check.violations == 0
    assert buscheck.check_blf(path, frames_sent=len(frames) - 3).status == "ok"
    assert buscheck.check_blf(path).frames_lost_in_log is None  # counts unknown
    missing = buscheck.check_blf(tmp_path / "none.blf", frames_sent=0)
    assert missing.frames == 0 and missing.status == "ok"


def test_a_killed_process_is_named_by_its_signal() -> None:
    """The crash reason names the signal (rc -9 is SIGKILL), an exit code stays a code."""
    from sil.rig.run import _exit_text

    assert _exit_text(-9) == "killed by SIGKILL"
    assert _exit_text(-15) == "killed by SIGTERM"
    assert _exit_text(1) == "exited with rc=1"
    assert _exit_text(-999) == "exited with rc=-999"
    assert _exit_text(None) == "exited with rc=None"
