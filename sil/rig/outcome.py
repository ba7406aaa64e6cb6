"""What a run's outcome is: exit codes, validity, interrupts, and the strict-JSON summary.

Exit codes of ``sil run`` (each distinct; when several apply, the first in this order):

====  ===================================================================================
130   interrupted by SIGINT (Ctrl-C); 143 by SIGTERM. Both processes are stopped, the
      summary is written with ``interrupted: true``
4     a process crashed (also during start-up: ``crash_reason`` says which and why)
3     a limit violation: at the plant's actuator intake, or on the bus (bus check)
5     an invalid run: nothing to judge (``invalid_reasons``: no traffic, the ECU never
      left STARTUP, frames lost in the bus log)
2     bad input (flags, files), before anything starts; no summary
0     ok
====  ===================================================================================

``summary.json`` is strict JSON (RFC 8259: no NaN or Infinity): a value that is not a
finite number is written as ``null`` and its key path listed in ``null_reasons`` with
why (``"not finite: nan"``).
"""

from __future__ import annotations

import json
import math
import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_LIMIT_VIOLATION = 3
EXIT_CRASHED = 4
EXIT_INVALID_RUN = 5
EXIT_SIGINT = 130
EXIT_SIGTERM = 143

EXIT_CODES = {
    EXIT_OK: "ok",
    EXIT_BAD_INPUT: "bad input (flag or file), nothing started",
    EXIT_LIMIT_VIOLATION: "limit violation at the actuator intake or on the bus",
    EXIT_CRASHED: "a process crashed (also during start-up)",
    EXIT_INVALID_RUN: "invalid run: no traffic, ECU never left STARTUP, or frames lost in "
                      "the bus log",
    EXIT_SIGINT: "interrupted by SIGINT",
    EXIT_SIGTERM: "interrupted by SIGTERM",
}

INTERRUPT_EXIT = {"SIGINT": EXIT_SIGINT, "SIGTERM": EXIT_SIGTERM}


def exit_code_table() -> str:
    """The table above, one line per code (for ``sil run --help``)."""
    order = (EXIT_OK, EXIT_BAD_INPUT, EXIT_LIMIT_VIOLATION, EXIT_CRASHED, EXIT_INVALID_RUN,
             EXIT_SIGINT, EXIT_SIGTERM)
    return "\n".join(f"  {code:3d}  {EXIT_CODES[code]}" for code in order)


def invalid_reasons(summary: dict, ecu_rows: Sequence[dict]) -> list[str]:
    """Why a run's results cannot be judged (empty: valid). Rows kept as columns give
    their modes as a list (``modes``): no dict per row is made."""
    reasons = []
    bus = summary["bus_check"]
    if bus["frames"] == 0 or bus["sensor_frames"] == 0 or bus["command_frames"] == 0:
        reasons.append(f"no_traffic: {bus['frames']} frames in the bus log "
                       f"({bus['sensor_frames']} sensor, {bus['command_frames']} command)")
    modes = getattr(ecu_rows, "modes", None)
    if modes is None:
        modes = [r.get("mode") for r in ecu_rows]
    if not any(m not in ("startup", None) for m in modes):
        reasons.append("ecu_never_left_startup")
    lost = bus.get("frames_lost_in_log")
    if lost:
        reasons.append(f"frames_lost_in_log: {lost}")
    return reasons


def exit_code(summary: dict) -> int:
    if summary.get("interrupted"):
        return INTERRUPT_EXIT.get(summary.get("interrupted_by") or "", EXIT_SIGINT)
    if summary.get("crashed"):
        return EXIT_CRASHED
    if summary.get("limit_violations", 0) or summary["bus_check"]["status"] == "violation":
        return EXIT_LIMIT_VIOLATION
    if summary.get("invalid_reasons"):
        return EXIT_INVALID_RUN
    return EXIT_OK


def strict(value: Any, path: str = "", nulls: dict[str, str] | None = None) -> Any:
    """``value`` with every non-finite float replaced by None; ``nulls`` collects why."""
    if nulls is None:
        nulls = {}
    if isinstance(value, float) and not math.isfinite(value):
        nulls[path or "."] = f"not finite: {value!r}"
        return None
    if isinstance(value, dict):
        return {k: strict(v, f"{path}.{k}" if path else str(k), nulls) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict(v, f"{path}[{i}]", nulls) for i, v in enumerate(value)]
    if hasattr(value, "item") and hasattr(value, "dtype"):  # numpy scalar
        return strict(value.item(), path, nulls)
    return value


def write_summary(path: Path, summary: dict) -> dict:
    """Write ``summary`` as strict JSON (NaN/Infinity -> null, listed in ``null_reasons``);
    returns what was written."""
    nulls: dict[str, str] = {}
    doc = strict(summary, nulls=nulls)
    doc["null_reasons"] = {**doc.get("null_reasons", {}), **nulls}
    path.write_text(json.dumps(doc, indent=2, sort_keys=True, allow_nan=False))
    return doc


class Interrupts:
    """SIGINT/SIGTERM noted instead of raised, so a run can stop its processes cleanly
    and still write its summary. ``which`` is the first signal's name, or None."""

    def __init__(self) -> None:
        self.which: str | None = None
        self.event = threading.Event()

    def __call__(self, signum: int, _frame: object) -> None:
        if self.which is None:
            self.which = signal.Signals(signum).name
        self.event.set()

    def __bool__(self) -> bool:
        return self.which is not None


@contextmanager
def catch_interrupts() -> Iterator[Interrupts]:
    """Install the handlers for the duration of a run (main thread only: elsewhere,
    e.g. in a worker thread, signals stay as they are)."""
    flag = Interrupts()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    old = {s: signal.signal(s, flag) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
