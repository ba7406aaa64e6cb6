"""Real-time process setup: SCHED_FIFO priority (or a lower niceness where that is
denied), CPU affinity, garbage collector.

Each request is tried and its outcome reported; a denied request never stops the
process (a developer laptop or a container may not allow SCHED_FIFO).
"""

from __future__ import annotations

import gc
import os
import time
from collections.abc import Callable

FALLBACK_NICE = -10
"""Niceness asked for when SCHED_FIFO is denied (granted where RLIMIT_NICE or
CAP_SYS_NICE allow it): the ECU then still wins the CPU against the plant and the bus
logger at niceness 0 or above."""


def configure_realtime(
    priority: int | None = 50, cpu: int | None = None, gc_freeze: bool = True,
    fallback_nice: int | None = FALLBACK_NICE,
) -> dict:
    """Ask for real-time scheduling; return what was granted, for the run record.

    SCHED_FIFO at ``priority`` first; where that is denied, a lower niceness
    (``fallback_nice``) under the normal scheduler; where that is denied too, the
    process runs as it is, and the record says so (``sched_error``, ``nice_error``).
    """
    got: dict[str, object] = {
        "sched": "other", "priority": 0, "cpu_affinity": None, "gc": "enabled"
    }
    if priority is not None and hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            got.update(sched="fifo", priority=priority)
        except (PermissionError, OSError) as exc:
            got["sched_error"] = str(exc)
    denied = priority is not None and got["sched"] != "fifo"
    if denied and fallback_nice is not None and hasattr(os, "setpriority"):
        try:
            if os.getpriority(os.PRIO_PROCESS, 0) > fallback_nice:
                os.setpriority(os.PRIO_PROCESS, 0, fallback_nice)
            got["nice"] = os.getpriority(os.PRIO_PROCESS, 0)
        except (PermissionError, OSError) as exc:
            got["nice_error"] = str(exc)
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {cpu})
            got["cpu_affinity"] = cpu
        except OSError as exc:
            got["affinity_error"] = str(exc)
    if gc_freeze:
        # Move everything allocated so far out of the collector's reach, and collect
        # only at explicit, scheduled points (see collect_if_idle).
        gc.collect()
        gc.freeze()
        gc.disable()
        got["gc"] = "frozen+manual"
    return got


def collect_if_idle(slack_s: float, min_slack_s: float = 0.004) -> bool:
    """Run a young-generation collection when the cycle has enough slack left."""
    if not gc.isenabled() and slack_s >= min_slack_s:
        gc.collect(0)
        return True
    return False


class GcPauses:
    """Every pass of the cyclic garbage collector while installed: its generation, its
    pause (perf_counter around the pass) and whether it fell inside a cycle's deadline
    window (``in_window`` is set by the loop between a release and the cycle's send).

    With the collector frozen and manual (``configure_realtime``), every pass should be
    one of the loop's own young-generation collections in the slack: ``in_window`` 0.
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self._t0 = 0.0
        self.in_window = False
        self.passes = [0, 0, 0]
        self.max_pause_s = 0.0
        self.total_pause_s = 0.0
        self.passes_in_window = 0
        self.max_pause_in_window_s = 0.0

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = self._clock()
            return
        pause = self._clock() - self._t0
        gen = int(info.get("generation", 0))
        self.passes[min(max(gen, 0), 2)] += 1
        self.max_pause_s = max(self.max_pause_s, pause)
        self.total_pause_s += pause
        if self.in_window:
            self.passes_in_window += 1
            self.max_pause_in_window_s = max(self.max_pause_in_window_s, pause)

    def install(self) -> None:
        if self not in gc.callbacks:
            gc.callbacks.append(self)

    def remove(self) -> None:
        while self in gc.callbacks:
            gc.callbacks.remove(self)

    def summary(self) -> dict:
        """Counts and pauses as plain JSON values (ms)."""
        return {
            "passes": sum(self.passes),
            "passes_by_generation": list(self.passes),
            "max_pause_ms": self.max_pause_s * 1e3,
            "total_pause_ms": self.total_pause_s * 1e3,
            "passes_in_deadline_window": self.passes_in_window,
            "max_pause_in_deadline_window_ms": self.max_pause_in_window_s * 1e3,
            "frozen_objects": gc.get_freeze_count(),
            "tracked_objects": len(gc.get_objects()),
        }
