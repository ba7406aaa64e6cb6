"""Real-time runs the shared VM stalled, told from their own records, and run again.

Stalls of 15-119 ms of the whole VM were measured in the soak (both processes stopped at
once, ``bus.blf`` showing the gap). A run a stall hit cannot judge what a test asks of the
controller or an attack: the plant's command timeout and the ECU's overrun rule then do
what they must, and the car leaves the course they were meant to hold it on.

A gap the ECU made itself is not a stall: a cycle that spent more than
``ECU_OWN_WORK_MS`` of its own CPU time (a kernel compiled inside a period took 126-280 ms)
is a defect of the product, and such a run fails the test rather than being run again.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from sil.rig.config import RunConfig
from sil.rig.run import run

PLANT_TIMEOUT_MS = 50.0
ECU_OWN_WORK_MS = 5.0
"""CPU time of one ECU cycle beyond which an overrun is the ECU's own work, not the VM's
(the step's p99 is about 0.4 ms on this VM; a descheduled cycle shows wall time, not CPU)."""


def vm_stalled(s: dict) -> bool:
    """The run's own commands paused longer than the plant's command timeout, as the bus
    log shows, with no ECU cycle that computed for long on its own CPU time; or the ECU
    went SAFE on overruns that were all late wake-ups with a short computation.

    (The plant judges its command timeout at the frames' arrival, so a plant held up
    past its publication times no longer fails safe on frames that came in time.)"""
    cycles = s["ecu_overrun_cycles"] or []
    own_work = any(c.get("compute_cpu_ms", 0.0) > ECU_OWN_WORK_MS for c in cycles)
    late_wakes = all(c["compute_ms"] < 5.0 and c["wake_late_ms"] > 5.0 for c in cycles)
    return ((s["command_period_ms"]["max"] > PLANT_TIMEOUT_MS and not own_work)
            or (s["safe_state_reason"] == "overruns" and late_wakes))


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
