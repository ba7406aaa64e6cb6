"""Real-time process setup: SCHED_FIFO priority (or a lower niceness where that is
denied), CPU affinity, garbage collector.

Each request is tried and its outcome reported; a denied request never stops the
process (a developer laptop or a container may not allow SCHED_FIFO).
"""

from __future__ import annotations

import gc
import os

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
