"""The product's speed figures ``bench_compare`` reports: each measured as its users meet it.

The plant (advance + sensors every 10 ms), the lockstep DLC loop, ``Controller.step`` over a
recorded DLC, the ``sil run dlc --mode lockstep`` command's start-up, a real-time run
(ECU step, sensor-to-command from bus.blf, overruns, the ECU's side of the path) and the
paper study. Each returns plain numbers; quoting them against the anchors
(``bench.anchors``), the goals and the record are ``bench_compare``'s.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def plant_rtf(sim_s: float, repeats: int) -> float:
    """Median real-time factor of the plant: command + advance(10 ms) + sensors()."""
    from plant import Plant, VehicleParams

    params = VehicleParams.load("default")
    Plant(params).advance(0.001)
    rtfs = []
    for _ in range(repeats):
        p = Plant(params, vx0=22.22, dt=0.001)
        n = round(sim_s / 0.01)
        t0 = time.perf_counter()
        for k in range(n):
            d = math.radians(2.0) * math.sin(2 * math.pi * k * 0.01 / 2.5)
            p.command(torque_nm=[60.0] * 4, steer_rad=[d, d, 0.0, 0.0])
            p.advance(0.010)
            p.sensors()
        rtfs.append(sim_s / (time.perf_counter() - t0))
    return float(np.median(rtfs))


def lockstep_loop_rtf(repeats: int) -> tuple[float, float]:
    """Median real-time factor of the lockstep DLC loop (set-up excluded), and its sim time."""
    from sil.rig.config import RunConfig
    from sil.rig.lockstep import run_lockstep
    from sil.scenario import maneuvers

    cfg = RunConfig(maneuver="dlc", mode="lockstep")
    man = maneuvers.build("dlc", speed_mps=cfg.speed_mps)
    rtfs = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            raw = run_lockstep(cfg, man.reference, man.duration_s, Path(tmp))
        rtfs.append(man.duration_s / raw.loop_wall_s)
    return float(np.median(rtfs)), man.duration_s


def controller_step_us(duration_s: float, passes: int) -> tuple[float, float, float]:
    """p50, p99 of Controller.step over a recorded DLC, and the allocation's p50 (us):
    ``bench_ecu_step``'s record and replay."""
    from bench.bench_ecu_step import record, replay

    trace, ref, _ = record(80.0 / 3.6, duration_s)
    total: list[float] = []
    alloc: list[float] = []
    for us, out in replay(trace, ref, passes):
        total.append(us)
        alloc.append(out.diagnostics.timing_us.get("allocation", math.nan))
    return (float(np.percentile(total, 50)), float(np.percentile(total, 99)),
            float(np.nanpercentile(alloc, 50)) if np.any(np.isfinite(alloc)) else math.nan)


def _sil(args: list[str], timeout_s: float) -> tuple[float, dict, float]:
    """Run ``sil ...`` as a fresh process; (wall s, summary, unix time at spawn)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        t_spawn = time.time()
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "sil", *args, "--quiet", "--out", str(out)],
                              capture_output=True, text=True, timeout=timeout_s, cwd=ROOT)
        wall = time.perf_counter() - t0
        path = out / "summary.json"
        if not path.exists():
            raise RuntimeError(f"sil {' '.join(args)} wrote no summary (rc {proc.returncode}): "
                               f"{proc.stderr.strip().splitlines()[-1:]}")
        summary = json.loads(path.read_text())
        started = summary.get("started_unix_s")
        if started is None or started < t_spawn:
            # a summary this command did not write (a refused --out keeps the earlier one)
            raise RuntimeError(f"sil {' '.join(args)}: summary.json is not from this run "
                               f"(rc {proc.returncode})")
        return wall, summary, t_spawn


def startup_figures() -> tuple[float | None, float, float, float]:
    """First-cycle delay, whole command with --no-plots, its time outside the loop, with plots.

    Timed as a second start: the maneuver cache is filled first (as the first run of a
    maneuver would), and numba's on-disk cache holds the kernels from the figures above.
    """
    from sil.rig.config import RunConfig
    from sil.rig.run import build_maneuver

    build_maneuver(RunConfig(maneuver="dlc", mode="lockstep"))
    wall_np, summ, t_spawn = _sil(["run", "dlc", "--mode", "lockstep", "--no-plots"], 300)
    first = summ.get("first_cycle_unix_s")
    first_s = None if first is None else first - t_spawn
    outside = wall_np - summ["loop_wall_s"]
    wall_plots, _, _ = _sil(["run", "dlc", "--mode", "lockstep"], 300)
    return first_s, wall_np, outside, wall_plots


def realtime_figures(maneuver: str, duration_s: float | None) -> dict:
    """ECU step p99, sensor-to-command p99 (from bus.blf) and overruns of a real-time run."""
    args = ["run", maneuver, "--no-plots"]
    if duration_s is not None:
        args += ["--duration", str(duration_s)]
    timeout = 120 + 3 * (duration_s or 20.0)
    _, s, _ = _sil(args, timeout)
    parts = s.get("ecu_latency_breakdown_ms") or {}
    return {"step_p99_ms": s["ecu_step_ms"]["p99"], "s2c_p99_ms": s["sensor_to_command_ms"]["p99"],
            "s2c_p50_ms": s["sensor_to_command_ms"]["p50"],
            "overruns": s["overruns"], "missed": s["missed_command_periods"],
            "sim_s": s["duration_s"], "transport": s["transport"],
            "breakdown": {k: v.get("p50") for k, v in parts.items()},
            "breakdown_p99": {k: v.get("p99") for k, v in parts.items()},
            "gc": s.get("ecu_gc") or {}, "overrun_cycles": s.get("ecu_overrun_cycles") or []}


def _stall_note(rt: dict) -> str:
    """The ECU's collector in the deadline window, and how many overruns were the process
    waiting for a core (compute wall time above twice its CPU time) rather than computing."""
    gc = rt.get("gc") or {}
    parts = []
    if gc:
        parts.append(f"gc passes in deadline window {gc.get('passes_in_deadline_window')}, "
                     f"max pause {gc.get('max_pause_ms', math.nan):.2f} ms")
    recs = rt.get("overrun_cycles") or []
    if recs:
        stalled = sum(r["compute_ms"] > 2.0 * r["compute_cpu_ms"] or
                      r["release_to_compute_ms"] > 2.0 for r in recs)
        parts.append(f"overruns with the ECU waiting (late start or descheduled compute): "
                     f"{stalled} of {len(recs)}")
    return "; ".join(parts)


def _breakdown_note(rt: dict) -> str:
    """The ECU's side of the sensor-to-command path, p50 (p99) per part."""
    names = {"sensor_rx_to_compute": "rx->compute", "compute": "compute",
             "compute_to_sent": "compute->sent"}
    parts = [f"{names.get(k, k)} {v:.3f} ({rt['breakdown_p99'].get(k) or math.nan:.3f})"
             for k, v in rt["breakdown"].items() if v is not None]
    return "ECU side p50 (p99) ms: " + ", ".join(parts) if parts else ""


def study_s(quick: bool) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        args = [sys.executable, "-m", "sil", "study", "paper", "--out", str(Path(tmp) / "study"),
                "--cache", str(Path(tmp) / "cache"), "--quiet"]
        if quick:
            args.append("--quick")
        t0 = time.perf_counter()
        proc = subprocess.run(args, capture_output=True, text=True, timeout=3600, cwd=ROOT)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"study failed (rc {proc.returncode})")
        return wall
