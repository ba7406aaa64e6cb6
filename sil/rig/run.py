"""One SIL run end to end: reference, bus, processes (or lockstep), checks, summary, plots."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import traceback
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from dbc.validate import InputError
from ecu import reference as reference_file
from sil.rig import outcome, records, validate
from sil.rig.config import RunConfig
from sil.rig.outcome import Interrupts, catch_interrupts
from sil.rig.transport import (
    NETNS_ENV,
    Transport,
    choose,
    inside_private_netns,
    netns_prefix,
)
from sil.rig.validate import build_maneuver  # noqa: F401  (also sil.rig.run.build_maneuver)

if TYPE_CHECKING:  # the checks and metrics run after the loop: imported there, off start-up
    from collections.abc import Sequence

    from sil.rig import buscheck
    from sil.rig.plot_worker import PlotWorker
    from sil.scenario.maneuvers import Maneuver
    from sil.scenario.trace import Trace

FEEDBACK_KEYS = (
    "feedback_mismatch_cycles", "feedback_first_mismatch_s", "feedback_max_torque_excess_nm",
    "feedback_max_steer_excess_deg", "foreign_command_frames", "foreign_command_frames_valid_e2e",
    "foreign_first_seen_s", "own_command_echoes",
)
NETNS_STOP_S = 2.5  # for the namespace child to stop both processes and write its record
WALL_CLOCK_FIELDS = ("ecu_step_ms", "wall_s", "realtime_factor", "created", "out_dir",
                     "loop_wall_s", "first_cycle_unix_s", "started_unix_s",
                     "process_started_unix_s", "ecu_latency_breakdown_ms", "ecu_gc",
                     "ecu_overrun_cycles")


def process_started_unix_s() -> float | None:
    """When this process started (Unix time, to the kernel's 10 ms tick), or None where
    /proc cannot say: ``first_cycle_unix_s`` minus this is a command's start-up time."""
    try:
        with open("/proc/self/stat") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        started_since_boot_s = int(fields[19]) / os.sysconf("SC_CLK_TCK")
        return time.time() - (time.clock_gettime(time.CLOCK_BOOTTIME) - started_since_boot_s)
    except (OSError, IndexError, ValueError, AttributeError):
        return None


def default_out_dir(cfg: RunConfig, root: Path = Path("runs")) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    return root / f"{stamp}-{cfg.maneuver}-{cfg.mode}"


def _print_progress(duration_s: float):
    modes = {0: "normal", 1: "degraded", 2: "safe"}

    def show(t: float, status: dict) -> None:
        mode = modes.get(status.get("mode", -1), "-")
        print(f"\r  t = {min(t, duration_s):5.2f} / {duration_s:.2f} s   ecu {mode:8s}  "
              f"overruns {status.get('overruns', 0)}", end="", flush=True)

    return show


def run_realtime_records(cfg: RunConfig, out: Path, transport: Transport, duration_s: float,
                         progress: bool, stop: Interrupts | None = None) -> records.RunRecords:
    """Run the two processes, inside a private network namespace when the transport needs it.

    On an interrupt (``stop``) the namespace child is sent SIGTERM and given
    ``NETNS_STOP_S`` to stop both processes and write its record; whatever happens, the
    records on disk are read back (a missing one is empty)."""
    ref_path = out / "reference.json"
    raw_path = out / "realtime_raw.json"
    if transport.netns and not inside_private_netns():
        cmd = [*netns_prefix(), sys.executable, "-m", "sil.rig.netns_child",
               json.dumps(cfg.as_dict()), str(out), str(duration_s), "1" if progress else "0"]
        env = dict(os.environ, **{NETNS_ENV: "1"})
        from sil.rig.realtime import _die_with_parent

        proc = subprocess.Popen(cmd, env=env, preexec_fn=_die_with_parent)
        while proc.poll() is None:
            if stop is not None and stop.event.wait(0.05):
                proc.send_signal(signal.SIGTERM)  # the child stops both processes
                try:
                    proc.wait(timeout=NETNS_STOP_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            elif stop is None:
                time.sleep(0.05)
        raw = json.loads(raw_path.read_text()) if raw_path.exists() else {}
        if proc.returncode != 0 or not raw:
            raw.setdefault("launcher_failure",
                           f"real-time run in the namespace failed (rc={proc.returncode})"
                           + ("" if raw else ", no record"))
    else:
        from sil.rig.realtime import run_processes

        raw = run_processes(cfg, out, transport, ref_path, duration_s,
                            _print_progress(duration_s) if progress else None,
                            stop=stop.event if stop is not None else None)
    if progress:
        print()
    return records.RunRecords.from_realtime(raw, out)


def run(cfg: RunConfig, out: Path | None = None, interface: str | None = None,
        channel: str | None = None, progress: bool = True, plots: bool = True,
        force: bool = False, plot_worker: PlotWorker | None = None) -> dict:
    """Run one maneuver and write bus.blf, trace.csv, summary.json and plots into ``out``.

    Inputs are checked first (``sil.rig.validate``: an ``InputError`` means nothing
    started). ``out`` must not hold an earlier run's records unless ``force`` (then they
    are deleted first, so none can leak into this run's summary). From then on a summary
    is always written, with ``exit_code`` and the reasons (``sil.rig.outcome``): also
    for a process that died during start-up, an interrupt (SIGINT/SIGTERM), or a failure
    of the launcher itself. With a ``plot_worker`` the figures are handed to it (the
    caller joins it, e.g. after printing the summary); ``plots`` then does not apply.
    """
    started_unix_s = time.time()
    man = validate.check_config(cfg)
    validate.check_bus(cfg.mode, interface, channel)
    out = out or default_out_dir(cfg)
    validate.prepare_out(out, force)
    reference_file.save(man.reference, out / "reference.json")
    t_wall = time.perf_counter()
    transport_desc = "python-can virtual (in-process, virtual time)"
    with catch_interrupts() as stop:
        try:
            if cfg.mode == "lockstep":
                from sil.rig.lockstep import run_lockstep

                raw = run_lockstep(cfg, man.reference, man.duration_s, out,
                                   stop=lambda: bool(stop))
            else:
                try:
                    transport = choose(interface, channel)
                except (RuntimeError, ValueError) as exc:
                    raise InputError(str(exc)) from None
                transport_desc = transport.describe()
                if progress:
                    print(f"sil: {cfg.maneuver} in real time over {transport_desc}")
                raw = run_realtime_records(cfg, out, transport, man.duration_s, progress, stop)
        except InputError:
            raise
        except Exception as exc:  # the launcher itself failed: still say so in a summary
            (out / "launcher_error.txt").write_text(traceback.format_exc())
            raw = records.RunRecords(
                launcher_failure=f"{type(exc).__name__}: {exc} (launcher_error.txt)")
    raw.interrupted_by = stop.which or raw.interrupted_by
    wall_s = time.perf_counter() - t_wall
    from sil.rig import buscheck

    trace = records.build_trace(raw.plant_rows, raw.ecu_rows)
    trace.to_csv(out / "trace.csv")
    bus = buscheck.check_blf(out / "bus.blf", frames_sent=frames_sent_total(raw))
    summary = compose_summary(cfg, man, trace, raw, bus, transport_desc, wall_s, out)
    # which invocation wrote this summary, and when its process started
    summary["started_unix_s"] = started_unix_s
    summary["process_started_unix_s"] = process_started_unix_s()
    summary = outcome.write_summary(out / "summary.json", summary)
    if plot_worker is not None:
        plot_worker.submit(man, cfg.constraint, trace, out)
    elif plots and len(trace) > 1:
        from sil.rig.plot_worker import render

        render(man, cfg.constraint, trace, out)
    return summary


def frames_sent(raw: records.RunRecords) -> dict[str, int | None]:
    """Frames each sender says it put on the wire (None: its record is missing)."""
    return {
        "ecu": raw.ecu.get("frames_sent_on_wire"),
        "plant": raw.plant.get("frames_sent_on_wire"),
        "foreign": sum(v for k, v in raw.foreign_sent.items() if k != "send_error"),
    }


def frames_sent_total(raw: records.RunRecords) -> int | None:
    counts = frames_sent(raw).values()
    return None if any(n is None for n in counts) else sum(n for n in counts if n is not None)


def _exit_text(rc: int | None) -> str:
    """How a process ended, as a user reads it: a signal by its name, else the exit code."""
    if rc is not None and rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            pass
    return f"exited with rc={rc}"


def compose_summary(cfg: RunConfig, man: Maneuver, trace: Trace,
                    raw: records.RunRecords, bus: buscheck.BusCheck, transport_desc: str,
                    wall_s: float, out: Path) -> dict:
    from sil.scenario import metrics

    ecu, plant = raw.ecu, raw.plant
    rcs = raw.return_codes
    killed = raw.killed
    interrupted_by = raw.interrupted_by
    stopped = set(raw.terminated_by_launcher) if interrupted_by else set()
    crashed = [name for name in raw.crashed() if name not in stopped]
    reasons = []
    startup = raw.startup_failure
    if startup and not interrupted_by:
        crashed = sorted(set(crashed) | {startup["process"]})
        reasons.append(f"{startup['process']} during start-up: {startup['reason']}")
    if raw.launcher_failure:
        crashed.append("launcher")
        reasons.append(f"launcher: {raw.launcher_failure}")
    for name in crashed:
        if name in rcs and not (startup and startup["process"] == name):
            reasons.append(f"{name} {_exit_text(rcs[name])} (see {name}.stderr)")
    step = ecu.get("ecu_step_ms") or step_from_rows(raw.ecu_rows)
    tracking = _tracking(man, trace)
    e2e = {"ecu": ecu.get("e2e_rejects", {}), "plant": plant.get("e2e_rejects", {})}
    summary = {
        "maneuver": cfg.maneuver,
        "mode": cfg.mode,
        "transport": transport_desc,
        "options": cfg.options(),
        "config": cfg.as_dict(),
        "duration_s": man.duration_s,
        "cycles": ecu.get("cycles", len(raw.ecu_rows)),
        "overruns": ecu.get("overruns", 0),
        "missed_command_periods": ecu.get("missed_command_periods", 0),
        "deadline_budget_ms": cfg.budget_ms,
        "ecu_step_ms": step,
        "sensor_to_command_ms": bus.sensor_to_command_ms,
        # real time only, from the ECU's side: the newest sensor frame's kernel receive
        # stamp to the start of the computation, the computation, its end to the last
        # frame sent (each as p50/p99/max ms)
        "ecu_latency_breakdown_ms": ecu.get("latency_breakdown_ms"),
        # real time only: the ECU's garbage-collector passes (count, pauses, any inside a
        # deadline window) and its first overruns, each with wake-up lateness, compute
        # wall and CPU time (a compute far above its CPU time: the machine stalled it)
        "ecu_gc": ecu.get("gc"),
        "ecu_overrun_cycles": ecu.get("overrun_cycles"),
        "command_period_ms": bus.command_period_ms,
        "limit_violations": plant.get("limit_violations", 0),
        "monitor_blocks": ecu.get("monitor_blocks", 0),
        "e2e_rejects": e2e,
        # "resync": the first frame of a message after start-up or a timeout only sets the
        # alive-counter reference (dbc receivers); it is listed, but is no fault.
        "e2e_rejects_total": sum(n for v in e2e.values() for r, n in v.items() if r != "resync"),
        "safe_state_entered": bool(ecu.get("safe_state_entered", False)),
        "safe_state_reason": ecu.get("safe_state_reason"),
        "plant_failsafe_entries": plant.get("failsafe_entries", 0),
        # publications more than half a period late: the machine stalled the plant
        "plant_late_publications": plant.get("late_publications", 0),
        "bus_check": bus.as_dict(),
        "process_return_codes": rcs,
        "processes_killed_by_fault": killed,
        "processes_terminated_by_launcher": raw.terminated_by_launcher,
        "crashed": crashed,
        "crash_reason": "; ".join(reasons) or None,
        "interrupted": bool(interrupted_by),
        "interrupted_by": interrupted_by,
        "frames_logged": raw.frames_logged,
        "frames_sent_on_wire": frames_sent(raw),
        "frames_lost_in_log": bus.frames_lost_in_log,
        "faults_applied": list(cfg.faults),
        "foreign_frames_sent": raw.foreign_sent,
        "wall_s": wall_s,
        "loop_wall_s": raw.loop_wall_s,
        "first_cycle_unix_s": raw.first_cycle_unix_s,
        "realtime_factor": man.duration_s / wall_s if wall_s > 0 else None,
        "out_dir": str(out),
    }
    summary.update(tracking)
    summary["command_chatter"] = metrics.command_chatter(trace) if len(trace) >= 2 else None
    # the ECU's command-feedback monitor (ecu.safety.feedback): controls mismatch, foreign
    # senders on its command IDs
    summary.update({k: ecu.get(k) for k in FEEDBACK_KEYS})
    summary["limit_violation"] = bool(summary["limit_violations"]) or bus.status == "violation"
    summary["invalid_reasons"] = outcome.invalid_reasons(summary, raw.ecu_rows)
    summary["valid"] = not summary["invalid_reasons"]
    summary["exit_code"] = outcome.exit_code(summary)
    summary["ok"] = summary["exit_code"] == outcome.EXIT_OK
    return summary


def step_from_rows(rows: Sequence[dict]) -> dict:
    """The ECU step's percentiles (ms) from its cycle rows: what a killed ECU, which wrote
    no stats file, still recorded in its row stream as it ran (its stats take the same
    per-cycle step times)."""
    import numpy as np

    from sil.scenario import metrics

    column = getattr(rows, "column", None)
    us = column("step_us") if column is not None else None
    if us is None:
        us = np.array([r["step_us"] for r in rows if r.get("step_us") is not None], dtype=float)
    return metrics.percentiles(us * 1e-3)


def _tracking(man: Maneuver, trace: Trace) -> dict:
    """Tracking metrics, or None for each with the reason when the run recorded too little
    (a process died during start-up, an early interrupt)."""
    from sil.scenario import metrics

    if len(trace) >= 2:
        try:
            return metrics.summarize(man, trace)
        except (KeyError, ValueError, IndexError) as exc:
            reason = f"tracking metrics failed: {type(exc).__name__}: {exc}"
    else:
        reason = f"{len(trace)} trace rows"
    keys = ("max_lateral_error_m", "mean_lateral_error_m", "max_yaw_rate_error_deg_s",
            "peak_sideslip_deg")
    return {"maneuver": man.name, "rows": len(trace), "tracking_unavailable": reason,
            **dict.fromkeys(keys)}


def deterministic_view(summary: dict) -> dict:
    """The summary without its wall-clock fields (lockstep repeats must match exactly)."""
    view = {k: v for k, v in summary.items() if k not in WALL_CLOCK_FIELDS}
    return view
