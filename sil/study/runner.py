"""The paper's section IV as a study: which runs, run them (in parallel, cached), collect results.

The study definition is data: :func:`paper_study` returns a list of :class:`StudyRun`,
one per (vehicle, group, variant, maneuver), each holding the full :class:`RunConfig`.
Groups and baselines follow section IV:

- single-factor baseline (section IV intro): feed-forward steering, true vertical load,
  ``ideal`` plant actuators (no dynamics, no plant rate limits), with the paper's
  allocation (``jd`` objective, ``afv`` constraint); one factor changed at a time:
  A load estimator (st / ltxy / ltrpz / true), B ``lag-only`` actuators with the objective
  and eq. (24) separated (jz, jz + eq. 24, jd, jd + eq. 24; the paper's jd is jd + eq. 24),
  C ``rate-only`` actuators with box / circle / octagon / afv, D normal vs ff steering;
- combined baseline (section IV.E): ``hardware`` actuators (lag and rate limits) with
  ``jd``; scenarios 1 all factors, 2 normal steering, 3 LTXY, 4 normal + LTXY + octagon.

Every cell runs at 80 km/h; the cells the claims read (``sil.study.claims``) also run at
75 and 85 km/h, so that each claim is judged at three speeds (``--quick``: 80 only).
Identical configurations (the baseline appears in A, B, C and D) run once. Each run's
results are cached under ``<cache>/<key>/`` where the key hashes the run's full config
and a hash of the code that determines a run's outcome, so a study re-run only runs
what changed (``force=True`` re-runs everything).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

from sil.batch.keys import cache_key, code_version
from sil.rig.config import RunConfig
from sil.rig.validate import unwritable
from sil.scenario.maneuvers import Maneuver
from sil.study.claims import (
    CLAIM_SPEEDS_KMH,
    QUICK_CLAIM_SPEEDS_KMH,
    TABLE_SPEED_KMH,
    claim_cells,
)

#: The limit maneuvers are the main cases (docs/maneuvers.md): "dlc" asks for 0.935 mu g at
#: its peak (feasible, at the handling limit), "slalom" for 0.925 mu g; "dlc-limit" confines
#: each lane change to its ISO gap (1.14 / 1.56 g, beyond mu = 1). The gentle 0.5 g DLC
#: ("dlc-gentle") is not part of the study.
MANEUVERS: tuple[str, ...] = ("step-yaw", "dlc", "dlc-limit", "slalom")
VEHICLES: tuple[str, ...] = ("default", "paper")

#: Section IV: "wheel steering angle control with feedforward compensation, based on the
#: real value of vertical load, and without actuator dynamic characteristics or rate
#: constraints"; the controller (objective, constraint) is the paper's method throughout.
SINGLE_BASELINE = {"load": "true", "steering": "ff", "actuators": "ideal",
                   "objective": "jd", "constraint": "afv", "sensors": "realistic"}
#: Section IV.E: "a baseline model incorporating actuator dynamic characteristics and rate
#: constraints", "the comparison includes actuator dynamics in the control algorithm".
COMBINED_BASELINE = {"actuators": "hardware", "objective": "jd", "sensors": "realistic"}

#: group -> variant -> the options that differ from the group's baseline.
GROUPS: dict[str, dict[str, dict[str, str]]] = {
    "A": {"st": {"load": "st"}, "ltxy": {"load": "ltxy"}, "ltrpz": {"load": "ltrpz"},
          "true": {}},
    "B": {"jz": {"actuators": "lag-only", "objective": "jz", "compensation": "off"},
          "jz + eq. 24": {"actuators": "lag-only", "objective": "jz", "compensation": "on"},
          "jd": {"actuators": "lag-only", "objective": "jd", "compensation": "off"},
          "jd + eq. 24": {"actuators": "lag-only", "objective": "jd", "compensation": "on"},
          "no dynamics": {}},
    "C": {"box": {"actuators": "rate-only", "constraint": "box"},
          "circle": {"actuators": "rate-only", "constraint": "circle"},
          "octagon": {"actuators": "rate-only", "constraint": "octagon"},
          "afv": {"actuators": "rate-only", "constraint": "afv"},
          "no rate limits": {}},
    "D": {"normal": {"steering": "normal"}, "ff": {}},
    "combined": {
        "1": {"load": "ltrpz", "steering": "ff", "constraint": "afv"},
        "2": {"load": "ltrpz", "steering": "normal", "constraint": "afv"},
        "3": {"load": "ltxy", "steering": "ff", "constraint": "afv"},
        "4": {"load": "ltxy", "steering": "normal", "constraint": "octagon"},
    },
}
GROUP_TITLES = {
    "A": "A. Vertical load estimation",
    "B": "B. Actuator dynamic characteristics (plant: lag-only; objective and eq. 24 separated)",
    "C": "C. Tire force constraints (plant: rate-only)",
    "D": "D. Wheel steering precision",
    "combined": "E. Combined scenarios 1-4 (plant: hardware, objective jd)",
}
#: The reduced set of ``--quick`` (CI): every variant in step yaw (so every step-yaw claim is
#: judged, at 80 km/h), the DLC for the baseline, jz and scenario 1, and the beyond-limit
#: DLC for box and scenario 1 (group -> variant -> maneuvers).
_STEP = ("step-yaw",)
QUICK_CELLS: dict[str, dict[str, tuple[str, ...]]] = {
    "A": {"st": _STEP, "ltxy": _STEP, "ltrpz": _STEP, "true": ("step-yaw", "dlc")},
    "B": {"jz": ("step-yaw", "dlc"), "jz + eq. 24": _STEP, "jd": _STEP, "jd + eq. 24": _STEP,
          "no dynamics": _STEP},
    "C": {"box": ("step-yaw", "dlc-limit"), "circle": _STEP, "octagon": _STEP, "afv": _STEP,
          "no rate limits": _STEP},
    "D": {"normal": _STEP, "ff": _STEP},
    "combined": {"1": ("step-yaw", "dlc", "dlc-limit"), "2": _STEP, "3": _STEP, "4": _STEP},
}

@dataclass(frozen=True)
class StudyRun:
    """One cell of the study: a group's variant on one maneuver with one vehicle preset."""

    group: str
    variant: str
    cfg: RunConfig

    @property
    def run_id(self) -> str:
        return (f"{self.cfg.vehicle}/{self.group}/{self.variant}/{self.cfg.maneuver}/"
                f"{self.cfg.speed_kmh:g}kmh")


def group_config(group: str, variant: str, maneuver: str, vehicle: str,
                 mode: str = "lockstep", speed_kmh: float = TABLE_SPEED_KMH) -> RunConfig:
    """The full RunConfig of one study cell (baseline of the group plus the variant's changes)."""
    base: dict[str, Any] = dict(COMBINED_BASELINE if group == "combined" else SINGLE_BASELINE)
    if group == "combined":
        base.update(load="ltrpz", steering="ff", constraint="afv")
    base.update(GROUPS[group][variant])
    return RunConfig(maneuver=maneuver, vehicle=vehicle, mode=mode, speed_kmh=speed_kmh, **base)


def claim_speeds(quick: bool) -> tuple[float, ...]:
    """The speeds every claim is judged at [km/h] (``quick``: the middle one only)."""
    return QUICK_CLAIM_SPEEDS_KMH if quick else CLAIM_SPEEDS_KMH


def paper_study(vehicles: Sequence[str] = ("default",), quick: bool = False,
                mode: str = "lockstep", groups: Iterable[str] | None = None) -> list[StudyRun]:
    """All cells of section IV (or the ``quick`` subset) for the given vehicle presets.

    Every cell at 80 km/h, then the cells the claims read at the other claim speeds.
    """
    wanted = list(groups) if groups is not None else list(GROUPS)
    runs: list[StudyRun] = []
    needed = claim_cells()
    for vehicle in vehicles:
        for speed in (TABLE_SPEED_KMH, *(s for s in claim_speeds(quick) if s != TABLE_SPEED_KMH)):
            for group in wanted:
                variants = tuple(QUICK_CELLS[group]) if quick else tuple(GROUPS[group])
                for variant in variants:
                    for maneuver in QUICK_CELLS[group][variant] if quick else MANEUVERS:
                        if speed != TABLE_SPEED_KMH and (group, variant, maneuver) not in needed:
                            continue
                        cfg = group_config(group, variant, maneuver, vehicle, mode, speed)
                        runs.append(StudyRun(group, variant, cfg))
    return runs


# ---------------------------------------------------------------------------
# execution: the batch engine (sil.batch), which owns the cache keys

#: Extra study metrics of a run, computed on the worker from the run's folder.
STUDY_POST = "sil.study.metrics:extra_from_run_dir"


@cache
def _built(maneuver: str) -> Maneuver:
    """A maneuver at its default speed, from the maneuver cache (a DLC checks its cone
    clearance when built)."""
    from sil.scenario import cache as maneuver_cache


    return maneuver_cache.build(maneuver)


def _duration_s(maneuver: str) -> float:
    return _built(maneuver).duration_s


def execute(configs: Sequence[RunConfig], cache_dir: Path, jobs: int | None = None,
            force: bool = False, progress: bool = True, version: str | None = None,
            scheduler: str | None = None,
            on_done: Callable[[str, dict], None] | None = None) -> dict[str, dict]:
    """Run every distinct config (in parallel, longest first) unless cached; key -> record.

    A record is ``{"key", "config", "summary" | "error", "cached", "wall_s", "run_dir"}``
    with the study's extra metrics in ``summary["study_extra"]``. Runs go through the
    batch engine (a LocalCluster of ``jobs`` workers, default all cores, or the Dask
    ``scheduler``). Real-time runs go one at a time on one local worker (parallel
    real-time runs would share the cores the deadline depends on). ``on_done(key,
    record)`` is called in this process as each record is ready (cached ones first), so
    that work on finished runs (the study's figures) overlaps with the rest.
    """
    from sil.batch.engine import Engine

    version = version or code_version()
    distinct = {cache_key(c, version): c for c in configs}
    realtime = any(c.mode == "realtime" for c in distinct.values())
    cfgs = list(distinct.values())
    records: dict[str, dict] = {}
    with Engine(cache_dir, scheduler=None if realtime else scheduler,
                workers=1 if realtime else jobs, force=force, post=STUDY_POST,
                progress=progress, desc="sil study", version=version) as engine:
        engine.expect(cfgs)
        for cfg in cfgs:
            engine.add(cfg, priority=round(1000 * _duration_s(cfg.maneuver)))
        for key, rec in engine.completed():
            extra = rec.pop("extra", None)
            if "summary" in rec:
                rec["summary"]["study_extra"] = extra or {}
            records[key] = rec
            if on_done is not None:
                on_done(key, rec)
    return records


# ---------------------------------------------------------------------------
# the study end to end


def _vehicles(choice: str) -> tuple[str, ...]:
    return VEHICLES if choice == "both" else (choice,)


def _json_safe(value: object) -> object:
    """Replace NaN/inf by None recursively (results.json must be strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def cpu_s() -> float:
    """CPU seconds (user + system) of this process and its finished children (the workers)."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def reference_loop_s() -> float:
    """Seconds for a plain Python loop of 1M ``s += i``: the machine-speed anchor of a study."""
    t = time.perf_counter()
    s = 0
    for i in range(1_000_000):
        s += i
    return time.perf_counter() - t


def _entry(cell: StudyRun, rec: dict) -> dict:
    """One results.json ``runs`` entry: the cell and its run record."""
    return {"id": cell.run_id, "group": cell.group, "variant": cell.variant,
            "maneuver": cell.cfg.maneuver, "vehicle": cell.cfg.vehicle,
            "speed_kmh": cell.cfg.speed_kmh, **rec}


def run_study(out: Path, vehicle: str = "default", quick: bool = False, force: bool = False,
              jobs: int | None = None, mode: str = "lockstep", progress: bool = True,
              cache_dir: Path | None = None, groups: Iterable[str] | None = None,
              figures: bool = True, scheduler: str | None = None) -> dict:
    """Run the paper study and write ``out``/results.json, report.md and the figures.

    Figures are drawn in worker processes as soon as the runs they show are done, so they
    overlap with the remaining runs. Returns the results dict (as written to results.json).
    """
    from sil.study import claims as study_claims
    from sil.study import report
    from sil.study.plots import FigureRenderer

    out.mkdir(parents=True, exist_ok=True)
    cache_dir = cache_dir or out / "runs"
    t0 = time.perf_counter()
    cpu0 = cpu_s()
    ref_before = reference_loop_s()
    version = code_version()
    vehicles = list(_vehicles(vehicle))
    cells = paper_study(vehicles, quick=quick, mode=mode, groups=groups)
    by_key: dict[str, list[StudyRun]] = {}
    for cell in cells:
        by_key.setdefault(cache_key(cell.cfg, version), []).append(cell)
    renderer = None
    if figures:
        study_cells = {(c.cfg.vehicle, c.group, c.variant, c.cfg.maneuver) for c in cells
                       if c.cfg.speed_kmh == TABLE_SPEED_KMH}
        renderer = FigureRenderer(vehicles, study_cells, out, workers=1)

    def on_done(key: str, rec: dict) -> None:
        if renderer is not None:
            renderer.add([_entry(c, rec) for c in by_key.get(key, [])])

    try:
        records = execute([c.cfg for c in cells], cache_dir, jobs=jobs, force=force,
                          progress=progress, version=version, scheduler=scheduler,
                          on_done=on_done)
        t_runs = time.perf_counter() - t0
        figs = renderer.finish() if renderer is not None else None
    finally:
        if renderer is not None:
            renderer.pool.shutdown(wait=False, cancel_futures=True)
    t_figs = time.perf_counter() - t0
    runs = [_entry(cell, records[cache_key(cell.cfg, version)]) for cell in cells]
    results: dict[str, Any] = {
        "study": "paper",
        "quick": quick,
        "mode": mode,
        "vehicles": vehicles,
        "code_version": version,
        "cpu_count": os.cpu_count(),
        "workers": 1 if mode == "realtime" else (jobs or os.cpu_count()),
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "python": platform.python_version(), "cpu_count": os.cpu_count(),
                    "reference_loop_s": None, "reference_loop_note":
                    "seconds for 1M `s += i` in plain Python, timed before and after the runs "
                    "in the same study (mean of the two): the machine-speed anchor"},
        "baselines": {"single_factor": SINGLE_BASELINE,
                      "combined": {**COMBINED_BASELINE, "load": "ltrpz", "steering": "ff",
                                   "constraint": "afv"}},
        "groups": {g: {v: dict(o) for v, o in GROUPS[g].items()} for g in GROUPS},
        "claim_speeds_kmh": list(claim_speeds(quick)),
        "maneuvers": {m: _built(m).description for m in MANEUVERS},
        "table_speed_kmh": TABLE_SPEED_KMH,
        "distinct_runs": len(records),
        "executed_runs": sum(1 for r in records.values() if not r["cached"]),
        "failed_runs": sum(1 for r in records.values() if "error" in r),
        "runs_wall_s": t_runs,
        "figures_done_s": t_figs,
        "runs": runs,
    }
    if figs is not None:
        results["figures"] = figs
    results["derived"] = report.derived_metrics(results)
    results["claims"] = [j.as_dict() for j in study_claims.judge_all(results)]
    ref_after = reference_loop_s()
    results["machine"]["reference_loop_s"] = 0.5 * (ref_before + ref_after)
    results["machine"]["reference_loop_before_after_s"] = [ref_before, ref_after]
    results["cpu_s"] = cpu_s() - cpu0
    results["cpu_note"] = ("CPU seconds of the study and its worker processes; cpu_s / cores "
                           "is the wall time on an otherwise idle machine, less the serial parts")
    results["total_wall_s"] = time.perf_counter() - t0
    report.write_report(results, out)
    results["total_wall_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(
        json.dumps(_json_safe(results), indent=1, sort_keys=False, allow_nan=False))
    return results


# ---------------------------------------------------------------------------
# CLI


def add_study_parser(sub: argparse._SubParsersAction) -> None:
    """The ``sil study`` subcommand (hooked into sil/cli.py's subparsers)."""
    from dbc.validate import Range, path_arg, ranged
    from sil.batch.cli import _scheduler

    p = sub.add_parser("study", help="run a study of many runs and write a report")
    p.add_argument("name", choices=["paper"], help="which study (paper: section IV)")
    p.add_argument("--out", type=path_arg, default=Path("runs/study-paper"),
                   help="output folder (report.md, results.json, figures, runs/ cache)")
    p.add_argument("--quick", action="store_true",
                   help="reduced set for CI, claims judged at 80 km/h only")
    p.add_argument("--vehicle", default="default", choices=["default", "paper", "both"],
                   help="vehicle preset(s) to run (default: default, the realistic car; both "
                        "adds Table III verbatim and doubles the runtime)")
    p.add_argument("--mode", default="lockstep", choices=["lockstep", "realtime"],
                   help="lockstep (default, parallel) or realtime (one run at a time)")
    p.add_argument("--jobs", type=ranged(Range(1.0, 1e9), integer=True), default=None,
                   metavar="N", help="parallel workers (default: all cores)")
    p.add_argument("--scheduler", type=_scheduler, default=None, metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler instead of a local cluster (lockstep only)")
    p.add_argument("--force", action="store_true", help="re-run cached runs")
    p.add_argument("--cache", type=path_arg, default=None,
                   help="cache folder (default: OUT/runs); share it between studies")
    p.add_argument("--groups", default=None,
                   help="comma-separated subset of A,B,C,D,combined (default: all)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=cmd_study)


def cmd_study(args: argparse.Namespace) -> int:
    """Handler of ``sil study``: run, report, print where; non-zero if a run failed."""
    from dbc.validate import fail
    from sil.batch.engine import EngineError

    groups = None
    if args.groups is not None:
        groups = [g.strip() for g in args.groups.split(",") if g.strip()]
        unknown = [g for g in groups if g not in GROUPS]
        if unknown or not groups:
            fail("sil study", f"--groups: unknown groups {unknown}; choose from {list(GROUPS)}")
    if args.scheduler is not None and args.mode != "lockstep":
        fail("sil study", "--scheduler applies to --mode lockstep only")
    for flag, folder in (("--out", args.out), ("--cache", args.cache)):
        if folder is not None and (why := unwritable(folder)):
            fail("sil study", f"{flag} {folder}: {why}")
    try:
        results = run_study(args.out, vehicle=args.vehicle, quick=args.quick, force=args.force,
                            jobs=args.jobs, mode=args.mode, progress=not args.quiet,
                            cache_dir=args.cache, groups=groups, scheduler=args.scheduler)
    except EngineError as exc:  # e.g. an unreachable scheduler: nothing ran
        fail("sil study", str(exc))
    except KeyboardInterrupt:
        print("sil study: interrupted; the runs that finished are in the cache, run the "
              "same command to go on", file=sys.stderr)
        return 130
    print(f"sil study: {results['distinct_runs']} distinct runs "
          f"({results['executed_runs']} executed, {results['failed_runs']} failed) in "
          f"{results['total_wall_s']:.1f} s; report {args.out / 'report.md'}")
    return 1 if results["failed_runs"] else 0

