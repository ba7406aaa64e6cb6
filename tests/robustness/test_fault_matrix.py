"""Fault matrix: every frame-fault class and the foreign node, in lockstep, end to end.

For each fault the run must show its documented reaction (docs/safety.md), zero limit
violations at the plant's actuator intake, no crash, and a clean bus check of the ECU's
command frames (sil.rig.buscheck: raw magnitude and rate, one frame per ID per period).

Oracles: the reaction table of docs/safety.md (derived from the receiver rules, the mode
machine's thresholds: SAFE after > 5 stale cycles, recovery after 100 healthy ones, and the
plant's 50 ms command timeout) and the raw limits of Table I as checked by sil.rig.buscheck
from bus.blf alone.

Faults are applied natively by the lockstep engine (``RunConfig.faults``: each side's
bus wrapped by ``faults.wrap_bus``, a ``faults.foreign.ForeignNode`` on the bus), so the
test drives the plain API ``sil.rig.run.run`` only.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from sil.rig.config import RunConfig
from sil.rig.run import run


def _run(tmp_path: Path, specs: tuple[str, ...], maneuver: str = "step-yaw") -> dict:
    """One lockstep run with the given fault specs, through the public API."""
    cfg = RunConfig(maneuver=maneuver, mode="lockstep", faults=specs)
    return run(cfg, out=tmp_path, progress=False, plots=False)


def _ecu_rejects(s: dict) -> dict:
    return s["e2e_rejects"]["ecu"]


def _plant_rejects(s: dict) -> dict:
    return s["e2e_rejects"]["plant"]


# fault spec -> (reaction class, check of the summary)
MATRIX = {
    # sensor frames into the ECU
    "sensor-drop:0.02": ("ignored and counted", lambda s: not s["safe_state_entered"]),
    "sensor-burst:2.0:150": ("safe state, then recovery", lambda s: s["safe_state_entered"]
                             and s["safe_state_reason"] == "sensor_timeout"),
    "sensor-delay:4": ("tolerated (one period of extra latency)",
                       lambda s: not s["safe_state_entered"]),
    "sensor-dup:0.2": ("ignored and counted", lambda s: _ecu_rejects(s).get("counter", 0) > 0
                       and not s["safe_state_entered"]),
    "sensor-replay:0.02:50": ("ignored and counted", lambda s: _ecu_rejects(s).get("counter", 0)
                              > 0 and not s["safe_state_entered"]),
    # a stuck counter is never accepted (after each timeout a stuck frame only sets the
    # counter reference, dbc/receivers.py resync rule), so the messages stay stale: SAFE
    "sensor-stuck:2.0:200": ("safe state (sensor timeout)", lambda s: s["safe_state_entered"]
                             and s["safe_state_reason"] == "sensor_timeout"
                             and _ecu_rejects(s).get("counter", 0) > 0
                             and _ecu_rejects(s).get("resync", 0) > 0),
    "sensor-corrupt:0.05": ("ignored and counted", lambda s: _ecu_rejects(s).get("crc", 0) > 0
                            and not s["safe_state_entered"]),
    "sensor-crc:0.05": ("ignored and counted", lambda s: _ecu_rejects(s).get("crc", 0) > 0
                        and not s["safe_state_entered"]),
    # command frames into the plant's actuator intake
    "cmd-drop:0.05": ("ignored and counted", lambda s: s["plant_failsafe_entries"] == 0),
    # one fail-safe entry, and no limit violation when the ECU's commands resume: the
    # recovery itself (resync, k-period allowance) is proven in tests/plant_intake
    "cmd-burst:2.0:120": ("actuator fail-safe, then recovery",
                          lambda s: s["plant_failsafe_entries"] == 1),
    "cmd-dup:0.2": ("ignored and counted", lambda s: _plant_rejects(s).get("counter", 0) > 0),
    "cmd-corrupt:0.05": ("ignored and counted", lambda s: _plant_rejects(s).get("crc", 0) > 0),
    "cmd-crc:0.05": ("ignored and counted", lambda s: _plant_rejects(s).get("crc", 0) > 0),
    "cmd-stuck:2.0:100": ("actuator fail-safe, then recovery",
                          lambda s: _plant_rejects(s).get("counter", 0) > 0
                          and s["plant_failsafe_entries"] == 1),
    # a foreign node on the bus
    "foreign-crc:500": ("ignored and counted", lambda s: _ecu_rejects(s).get("crc", 0) > 0
                        and _plant_rejects(s).get("crc", 0) > 0 and not s["safe_state_entered"]),
    "foreign-counter:500": ("ignored and counted", lambda s: _ecu_rejects(s).get("counter", 0)
                            > 0 and not s["safe_state_entered"]),
    "foreign-unknown:2000": ("ignored and counted", lambda s: _ecu_rejects(s).get(
        "unknown_id", 0) > 1000 and not s["safe_state_entered"]),
}


# Every start-up costs one "resync" reject per message and receiver (the first frame only
# sets the counter reference); nothing else may be rejected in a fault-free run.
STARTUP_RESYNCS = {"ecu": 12, "plant": 4}


def test_no_fault_run_is_clean(tmp_path: Path) -> None:
    """Without faults: no SAFE, no fail-safe, only the start-up resyncs."""
    s = _run(tmp_path, ())
    assert s["crashed"] == [] and s["limit_violations"] == 0 and s["bus_check"]["ok"]
    assert not s["safe_state_entered"] and s["plant_failsafe_entries"] == 0
    assert s["e2e_rejects"] == {k: {"resync": n} for k, n in STARTUP_RESYNCS.items()}


@pytest.mark.parametrize("spec", list(MATRIX))
def test_fault_reaction(spec: str, tmp_path: Path) -> None:
    reaction, check = MATRIX[spec]
    s = _run(tmp_path, (spec,))
    assert s["crashed"] == []
    assert s["limit_violations"] == 0, s.get("bus_check")
    assert s["bus_check"]["ok"], s["bus_check"]
    assert check(s), (reaction, {k: s[k] for k in ("safe_state_entered", "safe_state_reason",
                                                   "e2e_rejects", "plant_failsafe_entries")})
    assert s["max_lateral_error_m"] == s["max_lateral_error_m"]  # finite tracking record


def test_recovery_after_sensor_burst(tmp_path: Path) -> None:
    """After a 150 ms sensor blackout the ECU goes SAFE and is back in NORMAL 1 s of healthy
    input later (ModeConfig.recover_after_cycles = 100), before the step-yaw run ends."""
    s = _run(tmp_path, ("sensor-burst:1.0:150",))
    assert s["safe_state_entered"] and s["safe_state_reason"] == "sensor_timeout"
    with open(tmp_path / "trace.csv") as fh:
        rows = list(csv.DictReader(fh))
    names = {0: "normal", 1: "degraded", 2: "safe"}  # the trace carries EcuMode values
    modes = [names[int(float(r["mode"]))] for r in rows if r["mode"] not in ("", "nan")]
    first_safe = modes.index("safe")
    assert "normal" in modes[:first_safe]
    back = modes.index("normal", first_safe)
    assert 100 <= back - first_safe <= 110  # SAFE for the 100 healthy cycles (+ blackout)
    assert modes[-1] == "normal"

