"""Where a lockstep period goes: per-stage wall time of the lockstep loop, per 10 ms period.

Each stage of ``sil.rig.lockstep.run_lockstep`` (the ECU cycle and, inside it,
``Controller.step``; its release through the monitor; the plant's publication, integration
and command intake; the ECU's sensor receive; the bus; the BLF log; the cycle records) is
timed by a wrapper around its method, over whole lockstep runs of a maneuver after one
warm-up run. The wrappers add a little time of their own (about 0.3 us a call), so the
loop figure here is a little below ``bench_compare``'s. The CommonRoad MB model is timed
in the same run (before and after) as the anchor of the loop's real-time factor.

The loop runs its default frame path (each period's sensor frames as one array burst);
``--messages`` times the python-can frame path too (every frame a ``can.Message`` on the
virtual bus, the path a run with frame faults takes), stage beside stage.

Usage:
    .venv/bin/python bench/bench_lockstep.py [--maneuver dlc] [--repeats 3] [--messages] [--cpu]
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# (label, module, class or None, attribute); nested stages are listed under their parent
STAGES: tuple[tuple[str, str, str | None, str], ...] = (
    ("ECU cycle (EcuCore.cycle)", "ecu.node", "EcuCore", "cycle"),
    ("  of it Controller.step", "ecu.controller", "Controller", "step"),
    ("ECU release (monitor, send bookkeeping)", "ecu.node", "EcuCore", "release"),
    ("ECU sensor receive (EcuCore.feed_all)", "ecu.node", "EcuCore", "feed_all"),
    ("ECU sensor receive, rows (feed_frames)", "ecu.node", "EcuCore", "feed_frames"),
    ("plant publish (sensors, frames, truth row)", "plant.core", "PlantCore", "publish"),
    ("plant publish, burst (publish_burst)", "plant.core", "PlantCore", "publish_burst"),
    ("plant integrate (PlantCore.integrate_to)", "plant.core", "PlantCore", "integrate_to"),
    ("plant command intake (receive_all)", "plant.core", "PlantCore", "receive_all"),
    ("bus: send bursts", "sil.rig.lockstep", None, "send_burst"),
    ("bus: drain queues", "sil.rig.lockstep", "LockstepBus", "drain"),
    ("BLF log", "sil.rig.records", "BusLogWriter", "log"),
    ("BLF log, burst (log_burst)", "sil.rig.records", "BusLogWriter", "log_burst"),
    ("ECU cycle records", "sil.rig.rows", "CycleRows", "append"),
)


def _wrap(owner: object, attr: str, label: str, acc: collections.Counter,
          clock: Callable[[], float] = time.perf_counter) -> Callable[[], None]:
    """Time every call of ``owner.attr`` into ``acc[label]`` by ``clock``; returns the undo."""
    f = getattr(owner, attr)

    def timed(*args, **kwargs):
        t0 = clock()
        try:
            return f(*args, **kwargs)
        finally:
            acc[label] += clock() - t0

    setattr(owner, attr, timed)
    return lambda: setattr(owner, attr, f)


def stage_times(maneuver: str = "dlc", repeats: int = 3, bursts: bool | None = None,
                cpu: bool = False) -> tuple[float, dict[str, float]]:
    """The loop's real-time factor (all repeats) and each stage's us per period
    (``bursts``: ``run_lockstep``'s frame path; None: its default, the array path;
    ``cpu``: the stages timed by the main thread's CPU time, which other processes' load
    does not inflate, instead of wall time). "whole run, main-thread CPU" is each
    ``run_lockstep`` call's CPU time per period, its set-up included."""
    import importlib

    from sil.rig.config import RunConfig
    from sil.rig.lockstep import run_lockstep
    from sil.scenario import maneuvers

    cfg = RunConfig(maneuver=maneuver, mode="lockstep")
    man = maneuvers.build(maneuver, speed_mps=cfg.speed_mps)
    with tempfile.TemporaryDirectory() as tmp:  # warm-up: caches, JIT loads
        run_lockstep(cfg, man.reference, man.duration_s, Path(tmp), bursts=bursts)
    acc: collections.Counter = collections.Counter()
    undo = []
    for label, module, cls, attr in STAGES:
        mod = importlib.import_module(module)
        undo.append(_wrap(getattr(mod, cls) if cls else mod, attr, label, acc,
                          time.thread_time if cpu else time.perf_counter))
    try:
        wall = run_cpu = 0.0
        periods = 0
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                c0 = time.thread_time()
                raw = run_lockstep(cfg, man.reference, man.duration_s, Path(tmp),
                                   bursts=bursts)
                run_cpu += time.thread_time() - c0
            wall += raw.loop_wall_s or 0.0
            periods += len(raw.ecu_rows)
    finally:
        for u in reversed(undo):
            u()
    stages = {label: acc[label] / periods * 1e6 for label, *_ in STAGES}
    stages["whole loop"] = wall / periods * 1e6
    stages["whole run, main-thread CPU"] = run_cpu / periods * 1e6
    return man.duration_s * repeats / wall, stages


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maneuver", default="dlc")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--messages", action="store_true",
                    help="also time the python-can frame path (the one frame faults take), "
                         "beside the array path")
    ap.add_argument("--cpu", action="store_true",
                    help="time the stages by the main thread's CPU time (steadier on a loaded "
                         "machine; each call's timer costs more) instead of wall time")
    args = ap.parse_args(argv)
    from bench.bench_compare import commonroad_mb_rtf

    cr0 = commonroad_mb_rtf(1.0)
    rtf, stages = stage_times(args.maneuver, args.repeats, cpu=args.cpu)
    rtf_msg, stages_msg = (stage_times(args.maneuver, args.repeats, bursts=False, cpu=args.cpu)
                           if args.messages else (None, {}))
    cr1 = commonroad_mb_rtf(1.0)
    cr = 0.5 * (cr0 + cr1)
    print(f"lockstep {args.maneuver}: load {os.getloadavg()[0]:.2f}; loop {rtf:.2f}x real time "
          f"(with the timers); CommonRoad MB {cr0:.2f}x / {cr1:.2f}x before / after: "
          f"ratio {rtf / cr:.2f} (goal >= 10)")
    if rtf_msg is not None:
        print(f"  python-can frame path: loop {rtf_msg:.2f}x real time, ratio {rtf_msg / cr:.2f}")
    head = ("array path" + ("   python-can path" if stages_msg else "")
            + ("  (stages: main-thread CPU)" if args.cpu else ""))
    print(f"  {'us / period':46s} {head}")
    for label, us in stages.items():
        other = f" {stages_msg[label]:17.1f}" if stages_msg else ""
        print(f"  {label:46s} {us:10.1f}{other}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
