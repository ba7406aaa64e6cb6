"""Runners that stand in for a lockstep run in engine tests (importable by Dask workers)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from sil.rig.config import RunConfig

#: The known envelope of the synthetic car: it passes up to this speed [km/h] at mu = 1,
#: and up to mu times this speed on lower friction.
THRESHOLD_KMH = {"box": 83.3, "octagon": 91.7, "circle": 94.2, "afv": 101.9}


def threshold_runner(cfg: RunConfig, out: Path) -> dict:
    """A summary whose cones and sideslip change at a known speed."""
    limit = THRESHOLD_KMH[cfg.constraint] * cfg.mu
    ok = cfg.speed_kmh <= limit
    summary = {"cones_struck": 0 if ok else 3, "peak_sideslip_deg": 2.5 if ok else 14.0,
               "max_lateral_error_m": 0.1 if ok else 2.0, "config": cfg.as_dict()}
    (out / "summary.json").write_text(json.dumps(summary))
    (out / "note.txt").write_text(f"{cfg.speed_kmh}\n")
    return summary


def box_raises_runner(cfg: RunConfig, out: Path) -> dict:
    """A run that raises for the box constraint set, a synthetic summary otherwise."""
    if cfg.constraint == "box":
        raise RuntimeError(f"synthetic failure at {cfg.speed_kmh:g} km/h")
    return threshold_runner(cfg, out)


def dies_once_runner(cfg: RunConfig, out: Path) -> dict:
    """Kills its worker process the first time (marker file in SIL_TEST_MARKER_DIR)."""
    marker = Path(os.environ["SIL_TEST_MARKER_DIR"]) / f"died-{cfg.speed_kmh:g}"
    if not marker.exists():
        marker.write_text("x")
        os._exit(17)
    return threshold_runner(cfg, out)


def where_runner(cfg: RunConfig, out: Path) -> dict:
    """The synthetic summary plus the folder the run was made in (``ran_in``)."""
    summary = threshold_runner(cfg, out)
    summary["ran_in"] = str(out.resolve().parent)
    return summary


def slow_runner(cfg: RunConfig, out: Path) -> dict:
    """The synthetic summary; from 100 km/h up only after ``cfg.speed_kmh / 10`` s of real
    lockstep step-yaw runs back to back (a worker busy in the run code, to be interrupted)."""
    import dataclasses
    import time

    from sil.batch.engine import lockstep_runner

    end = time.monotonic() + (cfg.speed_kmh / 10.0 if cfg.speed_kmh >= 100.0 else 0.0)
    n = 0
    while time.monotonic() < end:
        lockstep_runner(dataclasses.replace(cfg, maneuver="step-yaw", speed_kmh=80.0),
                        out / f"busy{n}")
        n += 1
    return threshold_runner(cfg, out)


def pids_runner(cfg: RunConfig, out: Path) -> dict:
    """The synthetic summary plus the pid of the process that ran it and of its parent."""
    summary = threshold_runner(cfg, out)
    summary["run_pid"], summary["run_ppid"] = os.getpid(), os.getppid()
    return summary


def kills_worker_once_runner(cfg: RunConfig, out: Path) -> dict:
    """Kills the worker that runs it (its parent, when in a run process) outright the
    first time; marker file in SIL_TEST_MARKER_DIR, with the pid of the run's process."""
    import signal

    marker = Path(os.environ["SIL_TEST_MARKER_DIR"]) / f"killed-{cfg.speed_kmh:g}"
    if not marker.exists():
        marker.write_text(f"{os.getpid()} {os.getppid()}")
        os.kill(os.getppid(), signal.SIGKILL)
        import time

        time.sleep(60)  # the run process ends with its worker, well before this
    return pids_runner(cfg, out)
