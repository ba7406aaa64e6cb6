"""Benchmark Controller.step over a recorded closed-loop lane-change trace.

1. Record: the default Controller (ltrpz, jd, afv, ff) drives the in-process plant
   (default preset, "hardware" actuators) through the ISO 3888-1 double lane change at
   80 km/h; every period's Sensors and the reference are kept.
2. Replay: a fresh Controller steps over the recorded sensors (the same inputs a real run
   gives, without the plant's cost in the loop), timed with perf_counter per step, and
   per stage from the step's diagnostics. Prints p50 / p99 / max in microseconds.

Goal: p99 <= 1 ms for the whole step. Run: .venv/bin/python bench/bench_ecu_step.py
"""

from __future__ import annotations

import argparse
import copy
import gc
import os
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from ecu import Calibration, Controller, Options
from plant import Plant, VehicleParams
from sil.scenario.maneuvers import build_dlc


def record(speed_mps: float, duration_s: float) -> tuple[list, object, float]:
    """Closed-loop run; returns the sensor trace, the reference and the max |e_y|."""
    man = build_dlc(speed_mps=speed_mps)
    ref = man.reference
    plant = Plant(VehicleParams.load("default"), vx0=speed_mps, actuators="hardware")
    ctl = Controller(Calibration.load("default"), Options())
    trace = []
    e_max = 0.0
    for _ in range(round(min(duration_s, man.duration_s) / 0.01)):
        s = plant.sensors()
        trace.append(copy.deepcopy(s))
        out = ctl.step(s, ref)
        e_max = max(e_max, abs(out.diagnostics.e_y_m))
        plant.command(torque_nm=out.commands.torque_nm, steer_rad=out.commands.steer_rad)
        plant.advance(0.01)
    return trace, ref, e_max


def replay(trace: list, ref: object, passes: int) -> Iterator[tuple[float, Any]]:
    """A fresh default Controller stepping over the trace, ``passes`` times: per step its
    wall time (us, perf_counter around ``step`` alone) and its output."""
    for _ in range(passes):
        ctl = Controller(Calibration.load("default"), Options())
        gc.collect()
        for s in trace:
            t0 = time.perf_counter()
            out = ctl.step(s, ref)
            yield (time.perf_counter() - t0) * 1e6, out


def pct(values: list[float]) -> str:
    a = np.asarray(values)
    return f"p50 {np.percentile(a, 50):7.1f}  p99 {np.percentile(a, 99):7.1f}  max {a.max():7.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed-kmh", type=float, default=80.0)
    ap.add_argument("--duration-s", type=float, default=8.0)
    ap.add_argument("--passes", type=int, default=3, help="replays of the trace")
    args = ap.parse_args()
    trace, ref, e_max = record(args.speed_kmh / 3.6, args.duration_s)
    print(f"recorded {len(trace)} periods of the DLC at {args.speed_kmh:g} km/h, "
          f"max |e_y| {e_max:.3f} m")
    total: list[float] = []
    stages: dict[str, list[float]] = {}
    interior: list[bool] = []
    for us, out in replay(trace, ref, args.passes):
        total.append(us)
        for k, v in out.diagnostics.timing_us.items():
            stages.setdefault(k, []).append(v)
        # 0 iterations: the QP's interior optimum, no piqp (ecu.allocation.solver)
        interior.append(out.diagnostics.solver_iterations == 0)
    print(f"Controller.step over {len(total)} steps (us):")
    print(f"  {'step (outside)':16s} {pct(total)}")
    for k, v in stages.items():
        print(f"  {k:16s} {pct(v)}")
    inner = np.asarray(interior)
    alloc = np.asarray(stages.get("allocation", []))
    if len(alloc) == len(inner) and inner.any() and (~inner).any():
        print(f"  allocation by path: interior optimum (no piqp) in {inner.mean():.0%} of "
              f"steps, p50 {np.percentile(alloc[inner], 50):.1f} us; piqp "
              f"p50 {np.percentile(alloc[~inner], 50):.1f} us")
    load1, _, _ = os.getloadavg()
    print(f"machine load average (1 min) {load1:.2f} on {os.cpu_count()} CPUs: other processes "
          "on these cores show up in p99/max")
    p99 = float(np.percentile(total, 99))
    print(f"goal p99 <= 1000 us: {'met' if p99 <= 1000.0 else 'NOT met'} ({p99:.0f} us)")


if __name__ == "__main__":
    main()
