"""The real-time launcher under hostile conditions, with real processes over the real bus
(udp_multicast inside the private network namespace the launcher makes, or vcan0).

* a process SIGKILLed before it is ready: summary with the reason, exit 4, no traceback;
* SIGINT / SIGTERM to the launcher's PID alone (its own process group, so nothing else
  gets the signal): both processes gone within 2 s, summary with ``interrupted: true``,
  exit 130 / 143, no process of the run left;
* attacks with valid E2E from a foreign node on the same bus: the over-limit spoof after
  each genuine frame changes nothing at the intake; the in-limit hijack is caught by the
  ECU's command-feedback monitor.

Oracles: the exit-code table (sil/rig/outcome.py), /proc (which processes of the run
exist), the lockstep versions of the same attacks (tests/robustness/test_attacks.py).
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from stalls import run_unstalled

from dbc import rowstream
from sil.rig import records
from sil.rig.config import RunConfig

pytestmark = pytest.mark.sil


def _procs(out: Path, module: str | None = None) -> list[int]:
    """PIDs whose command line names ``out`` (and ``-m module`` when given)."""
    pids = []
    needle = str(out).encode()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            parts = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if not any(needle in p for p in parts):
            continue
        if module is not None and not any(
            a == b"-m" and b == module.encode() for a, b in itertools.pairwise(parts)
        ):
            continue
        if int(entry.name) != os.getpid():
            pids.append(int(entry.name))
    return pids


def _launch(out: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sil.cli", "run", "step-yaw", "--out", str(out), "--quiet",
           "--no-plots", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(pred, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def _finish(proc: subprocess.Popen, out: Path) -> tuple[int, str, dict]:
    _, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"{c} in summary.json"))
    assert _procs(out) == [], "a process of the run outlived the launcher"
    return proc.returncode, err, summary


@pytest.mark.parametrize("victim", ["ecu", "plant"])
def test_process_killed_before_it_is_ready(victim: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = _launch(out)
    try:
        pid = _wait_for(lambda: _procs(out, victim), 60, f"the {victim} process")[0]
        if victim == "plant":  # the plant starts once the ECU is ready
            assert (out / "ecu.stderr").exists()
        os.kill(pid, signal.SIGKILL)
        rc, err, s = _finish(proc, out)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 4, err
    assert s["exit_code"] == 4 and victim in s["crashed"]
    assert f"{victim} during start-up" in s["crash_reason"]
    assert (out / "bus.blf").exists()
    assert err.strip().splitlines()[-1].startswith("sil: process crashed: ")


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_to_the_launcher_alone_stops_both_within_2_s(sig, code, tmp_path) -> None:
    out = tmp_path / "run"
    proc = _launch(out)
    try:
        # running: the ECU has written rows (it flushes every 50 cycles)
        _wait_for(lambda: (out / "ecu_rows.npy").exists()
                  and rowstream.read_header(out / "ecu_rows.npy")[2] > 0, 90, "ECU rows")
        assert _procs(out, "ecu") and _procs(out, "plant")
        t_sig = time.monotonic()
        os.kill(proc.pid, sig)
        _wait_for(lambda: not _procs(out, "ecu") and not _procs(out, "plant"), 2.0,
                  "both processes to stop")
        stopped_s = time.monotonic() - t_sig
        rc, err, s = _finish(proc, out)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert stopped_s < 2.0
    assert rc == code, err
    assert s["interrupted"] is True and s["interrupted_by"] == signal.Signals(sig).name
    assert s["exit_code"] == code and s["crashed"] == []
    assert s["cycles"] > 0 and (out / "bus.blf").exists()


def test_over_limit_spoof_after_each_genuine_frame_over_the_real_bus(tmp_path: Path) -> None:
    s, _ = run_unstalled(RunConfig(maneuver="step-yaw", faults=("foreign-overlimit:1.0",)),
                         tmp_path)
    sent = s["foreign_frames_sent"]["foreign-overlimit:1.0"]
    assert sent > 1000
    # every spoof rejected: as a limit violation, or, when the foreign node answered a
    # genuine frame late (after the next one), as a repeated counter
    repeats = s["e2e_rejects"]["plant"].get("counter", 0)
    assert sent - 10 <= s["limit_violations"] + repeats <= sent
    assert repeats < 0.02 * sent
    # no genuine frame lost to the spoofs: no fail-safe, no SAFE, the ECU in control
    assert s["plant_failsafe_entries"] == 0 and not s["safe_state_entered"]
    assert s["foreign_command_frames_valid_e2e"] > 1000
    assert s["feedback_mismatch_cycles"] == 0
    assert s["exit_code"] == 3  # the spoofs are limit violations on the bus


def test_in_limit_hijack_over_the_real_bus_is_caught(tmp_path: Path) -> None:
    # the takeover in the steady part of the step yaw (the step is at 1.0 s): during the
    # step the ECU itself ramps the steering at its rate limit, and a hijack ramping the
    # same way more slowly stays inside what a lagging actuator may do until the
    # commands turn (measured: caught 0.36 s after a takeover at the step)
    s, tmp_path = run_unstalled(RunConfig(maneuver="step-yaw", faults=("foreign-hijack:2.5",)),
                                tmp_path)
    assert s["safe_state_entered"] and s["safe_state_reason"] == "command_feedback"
    assert s["foreign_command_frames_valid_e2e"] > 100
    assert s["own_command_echoes"] > 0 or s["transport"].startswith("socketcan")
    rows = list(records.read_ecu_rows(tmp_path))
    t0 = rows[0]["t_mono_s"]
    first_safe = next(r["t_mono_s"] - t0 for r in rows if r["mode"] == "safe")
    taken_over = s["foreign_first_seen_s"]  # the ECU's own time, as first_safe
    assert 2.4 < taken_over < 2.6
    # SAFE on the 10th consecutive mismatch cycle, the first one the cycle that sees the
    # actuators leave what they were commanded (90 ms after it), plus bus jitter
    assert 0.08 <= first_safe - taken_over < 0.3
