"""Benchmark of sweep throughput: N lockstep DLC points on the Dask engine vs one after another.

The anchor is what a user would otherwise do: the same N lockstep runs in one process, one
after another (the engine's own runner in a loop). Each figure is a ratio of points per
second to that anchor, timed in the same repeat, adjacent to it (on a shared machine the
speed drifts within minutes). Every phase starts from an empty cache.

- warm: imports done and numba kernels loaded before timing, in both (the loop's process
  ran one point first; the engine's workers did one run each): the steady-state rate.
- cold: from the command to the result, each in a fresh Python process (interpreter
  start, imports, for the engine also the LocalCluster start and its workers' imports):
  what a user waits for with ``sil sweep`` against a script that loops.
- plain: the same points on W plain ``multiprocessing`` processes (no Dask, warm): what
  the machine itself gives in parallel, the ceiling of any engine.

CPU per point is split into the runs' own thread CPU (the lockstep run itself, the same
code everywhere), the workers' other CPU (Dask's threads, result handling, the cache
write) and the client's (scheduler, nannies, client): where an engine's extra cost goes.

Run: .venv/bin/python bench/bench_sweep.py [--workers 2] [--points 16] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

START = time.perf_counter()


def _points(maneuver: str, n: int) -> list:
    from sil.batch.params import point_config

    constraints = ("box", "afv")
    speeds = [60.0 + 40.0 * i / max(1, n // 2 - 1) for i in range(n // 2)]
    return [point_config({"maneuver": maneuver, "speed": s, "constraint": c})
            for s in speeds for c in constraints][:n]


def _cpu_s() -> float:
    t = os.times()
    return t.user + t.system


def _tree_cpu_s() -> float:
    """CPU time of this process and its live children (a worker and its run process)."""
    import psutil

    me = psutil.Process()
    total = 0.0
    for proc in [me, *me.children(recursive=True)]:
        try:
            t = proc.cpu_times()
        except psutil.Error:
            continue
        total += t.user + t.system
    return total


def _run_into_tmp(cfg) -> float:
    """One lockstep run into a fresh temporary folder; its thread CPU time [s]."""
    from sil.batch.engine import lockstep_runner

    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        t = time.thread_time()
        lockstep_runner(cfg, Path(tmp) / "run")
        return time.thread_time() - t


def timed_runner(cfg, out: Path) -> dict:
    """The engine's runner, with the thread CPU time of the run in its summary."""
    from sil.batch.engine import lockstep_runner

    t = time.thread_time()
    summary = lockstep_runner(cfg, out)
    summary["bench_run_thread_cpu_s"] = time.thread_time() - t
    return summary


def _warm_run() -> None:
    from sil.batch.params import point_config

    _run_into_tmp(point_config({"maneuver": "step-yaw"}))


def _warm_worker() -> float:
    """On a worker: one short lockstep run where its runs go (imports, numba cache);
    the CPU time of the worker and its run process after."""
    import importlib

    from sil.batch.worker_setup import in_run_process

    # by module name: a function of __main__ would reach the run process as a copy
    in_run_process(importlib.import_module(Path(__file__).stem)._warm_run)
    return _tree_cpu_s()


#: Engine variants to compare (``--variants``): Engine keyword arguments and a function
#: run on every worker before timing.
VARIANTS = {
    "process": ({"run_process": True}, None),
    "thread": ({"run_process": False}, None),
    "thread+switch50ms": ({"run_process": False}, "switch"),
    "thread+slow-ticks": ({"run_process": False, "worker_config": {
        "distributed.admin.tick.interval": "2s",
        "distributed.admin.system-monitor.interval": "10s",
        "distributed.worker.memory.monitor-interval": "10s"}}, None),
}


def _switch_interval() -> float:
    sys.setswitchinterval(0.05)
    return sys.getswitchinterval()


def seq_phase(cfgs) -> dict:
    t0, c0 = time.perf_counter(), _cpu_s()
    runs = sum(_run_into_tmp(cfg) for cfg in cfgs)
    return {"wall": time.perf_counter() - t0, "cpu": _cpu_s() - c0, "run_cpu": runs}


def plain_phase(cfgs, workers: int) -> dict:
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        pool.map(_run_into_tmp, cfgs[:workers], chunksize=1)  # warm every process
        t0 = time.perf_counter()
        thread_cpu = pool.map(_run_into_tmp, cfgs, chunksize=1)
        wall = time.perf_counter() - t0
    return {"wall": wall, "cpu": sum(thread_cpu), "run_cpu": sum(thread_cpu)}


def engine_phase(cfgs, cache: Path, workers: int, warm: bool,
                 variant: str = "process") -> dict:
    from sil.batch.engine import Engine

    kwargs, prep = VARIANTS[variant]
    t0 = time.perf_counter()
    # the worker processes are spawned with this script's folder on their path
    with Engine(cache, workers=workers, progress=False,
                runner=f"{Path(__file__).stem}:timed_runner", **kwargs) as eng:
        eng._ensure_client(workers)
        if prep == "switch":
            eng.client.run(_switch_interval)
        cpu0 = eng.client.run(_warm_worker) if warm else eng.client.run(_tree_cpu_s)
        if warm:
            t0 = time.perf_counter()
        client0 = _cpu_s()
        records = eng.run(cfgs)
        wall = time.perf_counter() - t0
        client = _cpu_s() - client0
        cpu1 = eng.client.run(_tree_cpu_s)
        workers_up = eng.info()["workers"]
    worker = sum(cpu1[w] - cpu0.get(w, 0.0) for w in cpu1)
    runs = sum(r["summary"]["bench_run_thread_cpu_s"] for r in records.values()
               if "summary" in r)
    return {"wall": wall, "cpu": worker + client, "worker_cpu": worker, "client_cpu": client,
            "run_cpu": runs,
            "workers": workers_up, "failed": sum(1 for r in records.values() if "error" in r)}


def cold_phase(kind: str, args: argparse.Namespace, tmp: str) -> dict:
    """``kind`` (seq or engine) in a fresh Python process, timed from its start."""
    cmd = [sys.executable, __file__, "--phase", kind, "--workers", str(args.workers),
           "--points", str(args.points), "--maneuver", args.maneuver, "--tmp", tmp]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"bench_sweep: the cold {kind} phase failed:\n{proc.stderr}")
    return {"wall": wall, **json.loads(proc.stdout.strip().splitlines()[-1])}


def _child(args: argparse.Namespace) -> None:
    """A cold phase inside its fresh process: prints its figures as one JSON line."""
    cfgs = _points(args.maneuver, args.points)
    if args.phase == "seq":
        res = seq_phase(cfgs)
    else:
        res = engine_phase(cfgs, Path(tempfile.mkdtemp(dir=args.tmp)), args.workers, False)
    res["import_to_end"] = time.perf_counter() - START
    print(json.dumps(res))


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--maneuver", default="dlc")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--no-cold", action="store_true", help="leave out the cold phases")
    ap.add_argument("--variants", default="process,thread",
                    help="comma-separated engine variants, timed warm in each repeat: "
                         + ", ".join(VARIANTS) + " (the engine runs 'process', the "
                         "default of sil sweep)")
    ap.add_argument("--phase", choices=["seq", "engine"], help=argparse.SUPPRESS)
    ap.add_argument("--tmp", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.phase:
        _child(args)
        return
    cfgs = _points(args.maneuver, args.points)
    n = len(cfgs)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        ap.error(f"unknown variant(s) {unknown}; choose from {', '.join(VARIANTS)}")
    print(f"{n} {args.maneuver} points, {args.workers} workers, {os.cpu_count()} cores, "
          f"nice {os.nice(0)}, load average {_load()}")
    ratios: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        _run_into_tmp(cfgs[0])  # imports and numba cache of this process
        for rep in range(args.repeats):
            phases = [("one after another, warm", lambda: seq_phase(cfgs)),
                      ("plain processes, warm", lambda: plain_phase(cfgs, args.workers))]
            # the variants' order rotates from repeat to repeat: none always runs first
            for v in variants[rep % len(variants):] + variants[:rep % len(variants)]:
                phases.append((f"engine {v}, warm" if len(variants) > 1
                               else "engine, warm workers",
                               lambda v=v: engine_phase(cfgs, Path(tempfile.mkdtemp(dir=tmp)),
                                                        args.workers, True, v)))
            if not args.no_cold:
                phases += [("one after another, cold process", lambda: cold_phase(
                                "seq", args, tmp)),
                           ("engine, cold (sil sweep-like)", lambda: cold_phase(
                               "engine", args, tmp))]
            print(f"repeat {rep + 1}/{args.repeats}")
            anchors: dict[str, float] = {}
            for name, fn in phases:
                load0 = _load()
                res = fn()
                anchor_name = ("one after another, cold process" if "cold" in name
                               else "one after another, warm")
                if name.startswith("one after another"):
                    anchors[name] = res["wall"]
                ratio = anchors[anchor_name] / res["wall"]
                ratios.setdefault(name, []).append(ratio)
                split = (f" = runs {res['run_cpu'] / n:.2f} + worker housekeeping "
                         f"{(res['worker_cpu'] - res['run_cpu']) / n:.2f} + client "
                         f"{res['client_cpu'] / n:.2f}" if "worker_cpu" in res else
                         f" (runs {res['run_cpu'] / n:.2f})")
                print(f"  {name:33s} {res['wall']:6.1f} s  {n / res['wall']:.3f} points/s  "
                      f"ratio {ratio:.2f}x  [load {load0} -> {_load()}]\n"
                      f"  {'':33s} CPU per point {res['cpu'] / n:.2f} s{split}")
    print(f"summary over {args.repeats} repeat(s), points/s relative to one after another "
          "(median [min-max]):")
    for name, r in ratios.items():
        if not name.startswith("one after another"):
            print(f"  {name:33s} {statistics.median(r):.2f}x [{min(r):.2f}-{max(r):.2f}]")
    ceiling = statistics.median(ratios["plain processes, warm"])
    engine = [k for k in ratios if k.startswith("engine") and "cold" not in k]
    shipped = next((k for k in engine if "process" in k or len(engine) == 1), engine[0])
    print(f"ENGINE VS ONE AFTER ANOTHER: {statistics.median(ratios[shipped]):.2f}x "
          f"({shipped}); "
          f"plain-process ceiling {ceiling:.2f}x; goal >= 1.7x on 2 cores "
          f"(load average now {_load()})")


if __name__ == "__main__":
    main()
