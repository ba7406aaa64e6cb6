"""Real-time runs the shared VM stalled, told from their own records, and run again.

Stalls of 15-119 ms of the whole VM were measured in the soak (both processes stopped at
once, ``bus.blf`` showing the gap). A run a stall hit cannot judge what a test asks of the
controller or an attack: the plant's command timeout and the ECU's overrun rule then do
what they must, and the car leaves the course they were meant to hold it on.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from sil.rig.config import RunConfig
from sil.rig.run import run

PLANT_TIMEOUT_MS = 50.0


def vm_stalled(s: dict) -> bool:
    """The run's own commands paused longer than the plant's command timeout, as the bus
    log shows; or the ECU went SAFE on overruns that were all late wake-ups with a short
    computation; or the plant entered its fail-safe in a run where its own process was
    held up past its publication times (it then judges the timeout before it reads the
    frames that queued up meanwhile)."""
    late_wakes = all(c["compute_ms"] < 5.0 and c["wake_late_ms"] > 5.0
                     for c in s["ecu_overrun_cycles"])
    return (s["command_period_ms"]["max"] > PLANT_TIMEOUT_MS
            or (s["safe_state_reason"] == "overruns" and late_wakes)
            or (s["plant_failsafe_entries"] > 0 and s["plant_late_publications"] > 0))


def run_unstalled(cfg: RunConfig, out: Path, attempts: int = 3, plots: bool = False
                  ) -> tuple[dict, Path]:
    """``sil.rig.run.run`` until a run the VM did not stall (at most ``attempts``; then
    the test fails): its summary and output folder."""
    for k in range(attempts):
        d = out / f"try{k}"
        s = run(cfg, d, progress=False, plots=plots)
        if not vm_stalled(s):
            return s, d
    pytest.fail(f"the VM stalled the run in {attempts} runs of {attempts}")
