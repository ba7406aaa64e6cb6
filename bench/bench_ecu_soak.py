"""The real-time ECU's loop (runner, core, bookkeeping) over a long run, in one process.

The ECU runner (``ecu.runner.EcuRunner``: drain, cycle, pacing, send, per-cycle rows file,
the collection in the slack) drives the ECU core against the plant core (command intake and
sensor encoder) through an in-memory bus on an injected clock: the runner's sleeps advance
the clock instead of waiting, so a 10 min run takes minutes of CPU and no real-time
scheduling noise enters. The garbage collector is set up as ``python -m ecu`` does it
(``ecu.rt.configure_realtime``), or left at Python's default (``--gc default``) to show
what the collector costs a loop that does not manage it.

Measured: the ECU's work per cycle (everything but the plant) in wall time (perf_counter)
and in the thread's CPU time (time.thread_time: a wall-time spike without a CPU-time one is
the thread waiting for a core, not its own work),
every collector pass (generation, pause), the objects the collector tracks and the Python
heap (tracemalloc, ``--tracemalloc``) every ``--census-every`` cycles.

Run: .venv/bin/python bench/bench_ecu_soak.py --cycles 60000
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import can
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ecu.node import EcuCore  # noqa: E402
from ecu.options import Options  # noqa: E402
from ecu.rt import configure_realtime  # noqa: E402
from ecu.runner import EcuRunner  # noqa: E402

PERIOD_S = 0.010


class InjectedClock:
    """Monotonic time that only the loop's sleeps and bus waits advance."""

    def __init__(self, t0: float = 1000.0) -> None:
        self.t = t0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        if dt > 0.0:
            self.t += dt


class PlantLink(can.BusABC):
    """The ECU's bus, with the plant core behind it: sensor bursts every period (the plant
    integrated up to then), command frames into the plant's intake as they are sent.
    Real time spent in the plant is summed in ``plant_s`` (not the ECU's work)."""

    def __init__(self, plant_core, clock: InjectedClock, period_s: float = PERIOD_S) -> None:
        self.plant = plant_core
        self.clock = clock
        self.period_s = period_s
        self.t_start = clock.t
        self.next_pub = clock.t
        self.queue: list[can.Message] = []
        self.plant_s = 0.0
        self.plant_cpu_s = 0.0
        self.channel_info = "in-process plant link"
        super().__init__(channel="plant-link")

    def _sim(self, t: float) -> float:
        return t - self.t_start

    def _publish_until(self, t: float) -> None:
        while self.next_pub <= t:
            t0 = time.perf_counter()
            c0 = time.thread_time()
            self.plant.integrate_to(self._sim(self.next_pub))
            for frame in self.plant.publish(self.next_pub):
                frame.timestamp = self.next_pub
                self.queue.append(frame)
            self.plant_s += time.perf_counter() - t0
            self.plant_cpu_s += time.thread_time() - c0
            self.next_pub += self.period_s

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        horizon = self.clock.t + (timeout or 0.0)
        self._publish_until(horizon)
        if self.queue and self.queue[0].timestamp <= horizon:
            msg = self.queue.pop(0)
            self.clock.t = max(self.clock.t, msg.timestamp)
            return msg, False
        self.clock.t = horizon
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        t0 = time.perf_counter()
        c0 = time.thread_time()
        msg.timestamp = self.clock.t
        self.plant.receive(msg, self._sim(self.clock.t))
        self.plant_s += time.perf_counter() - t0
        self.plant_cpu_s += time.thread_time() - c0

    def shutdown(self) -> None:
        super().shutdown()


class GcMonitor:
    """Every collector pass: generation and pause (perf_counter around the pass)."""

    def __init__(self) -> None:
        self.events: list[tuple[int, float]] = []
        self._t = 0.0

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t = time.perf_counter()
        else:
            self.events.append((info["generation"], time.perf_counter() - self._t))


def build(duration_s: float):
    """Injected clock, plant core and ECU core of ``sil run circle`` (its defaults)."""
    from plant import Plant, VehicleParams
    from plant.core import PlantCore
    from sil.rig.config import RunConfig
    from sil.rig.run import build_maneuver

    cfg = RunConfig(maneuver="circle", mode="realtime", duration_s=duration_s)
    man = build_maneuver(cfg)
    clock = InjectedClock()
    plant = Plant(VehicleParams.load(cfg.vehicle), vx0=cfg.speed_mps, actuators=cfg.actuators)
    plant_core = PlantCore(plant, clock=clock)
    core = EcuCore(cfg.ecu_calibration(), Options(**cfg.options()), man.reference, clock=clock)
    return clock, plant_core, core


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=60000, help="ECU cycles (60000: 10 min)")
    ap.add_argument("--gc", choices=["rt", "default"], default="rt",
                    help="rt: as python -m ecu (frozen, manual); default: Python's collector")
    ap.add_argument("--census-every", type=int, default=10000, metavar="N")
    ap.add_argument("--tracemalloc", action="store_true", help="trace the Python heap too")
    ap.add_argument("--no-rows", action="store_true", help="no per-cycle rows file")
    args = ap.parse_args(argv)
    if args.cycles < 1 or args.census_every < 1:
        ap.error("--cycles and --census-every must be at least 1")

    duration_s = args.cycles * PERIOD_S
    clock, plant_core, core = build(duration_s + 1.0)
    core.warm_up()
    plant_core.warm_up()
    bus = PlantLink(plant_core, clock)
    with tempfile.TemporaryDirectory() as tmp:
        rows = None if args.no_rows else Path(tmp) / "ecu_rows.npy"
        runner = EcuRunner(core, bus, period_s=PERIOD_S, rows_path=rows, clock=clock,
                           sleep=clock.sleep)
        if args.gc == "rt":
            rt = configure_realtime(priority=None, fallback_nice=None)
        else:
            rt = {"gc": "python default"}
        mon = GcMonitor()
        gc.callbacks.append(mon)
        if args.tracemalloc:
            tracemalloc.start()
        work: list[float] = []
        cpu: list[float] = []
        census: list[tuple[int, int, int, float]] = []
        state = {"t": None, "plant": 0.0, "cpu": 0.0, "plant_cpu": 0.0}
        cycle = core.cycle

        def timed_cycle(now=None, overrun_last_cycle=False):
            # the ECU's work of the previous iteration: wall time between two cycle
            # starts, less the plant's share (its integration runs inside recv/send)
            t = time.perf_counter()
            c = time.thread_time()
            if state["t"] is not None:
                work.append(t - state["t"] - (bus.plant_s - state["plant"]))
                cpu.append(c - state["cpu"] - (bus.plant_cpu_s - state["plant_cpu"]))
            state["t"], state["plant"] = t, bus.plant_s
            state["cpu"], state["plant_cpu"] = c, bus.plant_cpu_s
            n = len(work)
            if n % args.census_every == 0:
                heap = tracemalloc.get_traced_memory()[0] / 1e6 if args.tracemalloc else math.nan
                census.append((n, len(gc.get_objects()), sum(gc.get_count()), heap))
                # the census is not the ECU's work
                state["plant"] += time.perf_counter() - t
                state["plant_cpu"] += time.thread_time() - c
            return cycle(now=now, overrun_last_cycle=overrun_last_cycle)

        core.cycle = timed_cycle  # type: ignore[method-assign]
        t_wall = time.perf_counter()
        runner.run(duration_s=duration_s, align_timeout_s=1.0)
        wall = time.perf_counter() - t_wall
        runner.close()
        bus.shutdown()
        gc.callbacks.remove(mon)
        summary = runner.summary()
        rows_mb = rows.stat().st_size / 1e6 if rows is not None else 0.0

    w = np.asarray(work) * 1e3
    wc = np.asarray(cpu) * 1e3
    print(f"{runner.stats.cycles} cycles in {wall:.1f} s wall (plant {bus.plant_s:.1f} s); "
          f"gc: {rt['gc']}; load {os.getloadavg()[0]:.2f}; rows file {rows_mb:.0f} MB")
    print(f"ECU work per cycle (ms): p50 {np.percentile(w, 50):.3f}  p99 "
          f"{np.percentile(w, 99):.3f}  p99.99 {np.percentile(w, 99.99):.3f}  max {w.max():.3f}")
    print(f"ECU CPU time per cycle (ms): p50 {np.percentile(wc, 50):.3f}  p99 "
          f"{np.percentile(wc, 99):.3f}  p99.99 {np.percentile(wc, 99.99):.3f}  max "
          f"{wc.max():.3f}  (wall - CPU = time the thread was not running)")
    top = np.argsort(wc)[-5:][::-1]
    print("  largest CPU times (cycle: CPU / wall ms): " + ", ".join(
        f"{i + 1}: {wc[i]:.2f} / {w[i]:.2f}" for i in top))
    print(f"compute (the runner's ecu_step_ms): {summary['ecu_step_ms']}")
    ev = np.asarray(mon.events) if mon.events else np.zeros((0, 2))
    for g in range(3):
        e = ev[ev[:, 0] == g, 1] * 1e3 if len(ev) else np.zeros(0)
        if len(e):
            print(f"gc generation {g}: {len(e)} passes, pause p50 {np.median(e):.3f} ms, "
                  f"max {e.max():.3f} ms, total {e.sum():.1f} ms")
        else:
            print(f"gc generation {g}: 0 passes")
    print(f"the runner's gc record (summary ecu_gc): {summary['gc']}")
    print(f"overruns {summary['overruns']} (the injected clock sees none unless the ECU's "
          "work itself passes the deadline)")
    print("census (cycle, tracked objects, gc counts, heap MB):")
    for n, objs, cnt, heap in census:
        print(f"  {n:6d} {objs:8d} {cnt:6d} {heap:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
