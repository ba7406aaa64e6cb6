"""Every speed figure side by side with an anchor timed in the same run, the ratio and the goal.

Absolute times on a shared VM drift 2-4x between hours, so each figure is quoted against
an anchor measured minutes apart in the same process:

- ``ref loop``: a plain Python loop of 1M ``s += i`` (best of 3), the machine's speed;
- ``CommonRoad MB``: commonroad-vehicle-models' multi-body model (``init_mb``,
  ``vehicle_dynamics_mb``, BMW 320i parameters) integrated with classic RK4 at 1 ms in
  plain Python, as its users run it; its real-time factor;
- ``piqp``: a bare piqp ``update`` + ``solve`` of an 8-variable, 32-row QP of the ECU's
  shape (scaled forces, octagon friction rows, one row set per wheel).

Figures: the plant (advance + sensors every 10 ms), the lockstep DLC loop, ``Controller.step``
over a recorded DLC, the ``sil run dlc --mode lockstep`` command (time to its first cycle,
whole command with and without plots), a real-time run (ECU step and sensor-to-command p99
from bus.blf, overruns), and the paper study. One dated line goes to ``bench/results.md``.

Usage:
    .venv/bin/python bench/bench_compare.py            # everything (the full study: minutes)
    .venv/bin/python bench/bench_compare.py --short    # a quick pass (CI runs it once)
    .venv/bin/python bench/bench_compare.py --soak     # adds the 10 min real-time soak
                                                       # (sil run circle --duration 600)
    .venv/bin/python bench/bench_compare.py --short --soak --soak-s 60   # check the soak
    .venv/bin/python bench/bench_compare.py --lockstep # the lockstep figure and its stages

The real-time figures come with the ECU's side of the sensor-to-command path (its record:
newest sensor frame received -> computation starts, the computation, -> last frame sent).

The anchors are timed in ``bench/anchors.py``, the figures in ``bench/figures.py``; this
script puts them side by side, judges the goals and keeps the record.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.anchors import commonroad_mb_rtf, piqp_solve_us, ref_loop_s  # noqa: E402
from bench.figures import (  # noqa: E402
    _breakdown_note,
    _stall_note,
    controller_step_us,
    lockstep_loop_rtf,
    plant_rtf,
    realtime_figures,
    startup_figures,
    study_s,
)

__all__ = ["Figure", "commonroad_mb_rtf", "main"]  # bench_lockstep times the same anchor

RESULTS = ROOT / "bench" / "results.md"


@dataclass
class Figure:
    """One row: a measured value, the anchor it is quoted against, and the goal."""

    name: str
    value: float | None
    unit: str
    anchor: str = ""
    anchor_value: float | None = None
    ratio: float | None = None
    goal: str = ""
    met: bool | None = None
    note: str = ""

    def line(self) -> str:
        val = "n/a" if self.value is None else f"{self.value:.4g} {self.unit}"
        anc = ""
        if self.anchor:
            a = "n/a" if self.anchor_value is None else f"{self.anchor_value:.4g}"
            anc = f"{self.anchor} {a}"
        ratio = "" if self.ratio is None else f"{self.ratio:.2f}x"
        verdict = {True: "met", False: "NOT met", None: "-"}[self.met]
        return (f"{self.name:34s} {val:>16s}  {anc:28s} {ratio:>8s}  {self.goal:26s} "
                f"{verdict:7s} {self.note}")


# --------------------------------------------------------------------------- main
def _try(fn, *args):
    try:
        return fn(*args), ""
    except Exception as exc:  # a failed figure is reported, the others still run
        return None, f"failed: {type(exc).__name__}: {exc}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", action="store_true",
                    help="short pass: fewer repeats, a 2 s real-time circle, no study")
    ap.add_argument("--soak", action="store_true",
                    help="add the 10 min real-time soak (sil run circle --duration 600)")
    ap.add_argument("--soak-s", type=float, default=600.0, metavar="S",
                    help="length of the soak in simulated (= real) seconds (default 600; a "
                         "shorter one only checks that it works)")
    ap.add_argument("--study", choices=["full", "quick", "none"], default=None,
                    help="which paper study to time (default: full; none with --short)")
    ap.add_argument("--no-record", action="store_true", help="do not append to bench/results.md")
    ap.add_argument("--lockstep", action="store_true",
                    help="only the lockstep loop against CommonRoad (timed before and after "
                         "it), with the loop's per-stage breakdown (bench/bench_lockstep.py); "
                         "nothing recorded")
    args = ap.parse_args(argv)
    if args.lockstep:
        return lockstep_only()
    short = args.short
    study = args.study or ("none" if short else "full")

    load1 = os.getloadavg()[0]
    ref_s = ref_loop_s()
    ref = f"ref {ref_s:.3f}s"
    now = dt.datetime.now().isoformat(timespec="seconds")
    print(f"bench_compare {'(short) ' if short else ''}{now}"
          f"  {platform.node()}  {os.cpu_count()} CPUs  load {load1:.2f}")
    print(f"machine speed: plain Python loop of 1M s += i in {ref_s:.3f} s "
          "(best of 3, local variables)")
    cr_rtf, note = _try(commonroad_mb_rtf, 0.5 if short else 2.0)
    pq, pq_note = _try(piqp_solve_us, 300 if short else 3000)
    pq50, pq99 = pq if pq is not None else (None, None)
    # context: the default ECU's QP has 24 AFV half-planes per wheel (96 rows), three times
    # the goal's anchor; the step is also quoted against a piqp solve of that size
    pq_afv, _ = _try(piqp_solve_us, 300 if short else 3000, 24)
    pq_afv50 = pq_afv[0] if pq_afv is not None else None
    figs: list[Figure] = [
        Figure("CommonRoad MB, RK4 1 ms [anchor]", cr_rtf, "x RT", ref, ref_s, note=note),
        Figure("bare piqp update+solve p50 [anchor]", pq50, "us", ref, ref_s, note=pq_note),
        Figure("bare piqp update+solve p99 [anchor]", pq99, "us", ref, ref_s, note=pq_note),
    ]

    def rel(name, value, unit, anchor, anchor_value, goal_ratio, higher_better, note="",
            goal_txt=None):
        ratio = None
        met = None
        if value is not None and anchor_value:
            ratio = value / anchor_value
            met = ratio >= goal_ratio if higher_better else ratio <= goal_ratio
        goal = goal_txt or f"{'>=' if higher_better else '<='} {goal_ratio:g}x {anchor}"
        figs.append(Figure(name, value, unit, f"{anchor} ({ref})", anchor_value, ratio, goal, met,
                           note))

    def absolute(name, value, unit, limit, note="", anchor_txt=ref, anchor_value=ref_s):
        met = None if value is None else value <= limit
        figs.append(Figure(name, value, unit, anchor_txt, anchor_value,
                           None if value is None or not anchor_value else value / anchor_value,
                           f"<= {limit:g} {unit} (absolute)", met, note))

    p_rtf, note = _try(plant_rtf, 2.0 if short else 10.0, 1 if short else 5)
    rel("plant, advance + sensors /10 ms", p_rtf, "x RT", "CommonRoad MB", cr_rtf, 1.0, True,
        note, goal_txt="(context: no goal)")
    figs[-1].met = None
    ls, note = _try(lockstep_loop_rtf, 1 if short else 3)
    rel("lockstep DLC loop", None if ls is None else ls[0], "x RT", "CommonRoad MB", cr_rtf,
        10.0, True, note)
    # the step's anchor is timed again right before and after it: this VM's speed drifts
    # by up to 1.7x within minutes, more than the goal's margin
    pq_before, _ = _try(piqp_solve_us, 300 if short else 3000)
    st, note = _try(controller_step_us, 2.0 if short else 8.0, 1 if short else 3)
    pq_after, _ = _try(piqp_solve_us, 300 if short else 3000)
    s50, s99, a50 = st if st is not None else (None, None, None)
    near50, near99 = pq50, pq99
    if pq_before is not None and pq_after is not None:
        near50 = 0.5 * (pq_before[0] + pq_after[0])
        near99 = 0.5 * (pq_before[1] + pq_after[1])
        note = (f"piqp timed beside it: p50 {pq_before[0]:.1f} before, {pq_after[0]:.1f} "
                f"after (us); {note}").rstrip("; ")
    rel("Controller.step p50", s50, "us", "piqp p50 beside it", near50, 2.5, False, note)
    rel("Controller.step p99", s99, "us", "piqp p99 beside it", near99, 6.0, False, note)
    rel("  step p50 vs 96-row piqp", s50, "us", "piqp 8x96 p50", pq_afv50, math.inf, False,
        note, goal_txt="(context: AFV-size QP)")
    figs[-1].met = None
    rel("  allocation p50", a50, "us", "piqp p50", pq50, math.inf, False, note,
        goal_txt="(context: no goal)")
    figs[-1].met = None
    su, note = _try(startup_figures)
    first_s, wall_np, outside_s, wall_plots = su if su is not None else (None,) * 4
    absolute("sil run dlc lockstep: 1st cycle", first_s, "s", 1.0, note)
    figs.append(Figure("  whole command, --no-plots", wall_np, "s", ref, ref_s,
                       None if wall_np is None else wall_np / ref_s, "(context)", note=note))
    figs.append(Figure("  of it outside the loop", outside_s, "s", ref, ref_s,
                       None if outside_s is None else outside_s / ref_s, "(context)", note=note))
    figs.append(Figure("  whole command, with plots", wall_plots, "s", ref, ref_s,
                       None if wall_plots is None else wall_plots / ref_s, "(context)",
                       note=note))
    rt_man, rt_dur = ("circle", 2.0) if short else ("dlc", None)
    rt, note = _try(realtime_figures, rt_man, rt_dur)
    label = f"real-time {rt_man}{f' {rt_dur:g} s' if rt_dur else ''}"
    s2c_note = note
    if rt is not None:
        note = f"overruns {rt['overruns']}; {rt['transport']}; {_stall_note(rt)}"
        s2c_note = f"p50 {rt['s2c_p50_ms']:.3f} ms; goal 1 ms; {_breakdown_note(rt)}"
    absolute(f"{label}: ECU step p99", None if rt is None else rt["step_p99_ms"], "ms", 1.0,
             note)
    absolute(f"{label}: sensor->cmd p99", None if rt is None else rt["s2c_p99_ms"], "ms", 2.0,
             s2c_note)
    if args.soak:
        soak_label = f"soak circle {args.soak_s:g} s"
        soak, note = _try(realtime_figures, "circle", args.soak_s)
        s2c_note = note
        if soak is not None:
            note = (f"overruns {soak['overruns']}, missed periods {soak['missed']} (goal 0); "
                    f"{soak['transport']}; {_stall_note(soak)}")
            s2c_note = f"p50 {soak['s2c_p50_ms']:.3f} ms; {_breakdown_note(soak)}"
        absolute(f"{soak_label}: ECU step p99", None if soak is None else soak["step_p99_ms"],
                 "ms", 1.0, note)
        absolute(f"{soak_label}: sensor->cmd p99",
                 None if soak is None else soak["s2c_p99_ms"], "ms", 2.0, s2c_note)
        figs.append(Figure(f"{soak_label}: overruns",
                           None if soak is None else float(soak["overruns"]), "", goal="0",
                           met=None if soak is None else soak["overruns"] == 0, note=note))
    if study == "none":
        figs.append(Figure("paper study", None, "s", ref, ref_s, goal="<= 300 s (absolute)",
                           note="not run (--short or --study none)"))
    else:
        wall, note = _try(study_s, study == "quick")
        name = "paper study" + (" --quick" if study == "quick" else ", both presets")
        absolute(name, wall, "s", 300.0 if study == "full" else 120.0, note)

    print(f"{'figure':34s} {'value':>16s}  {'anchor':28s} {'ratio':>8s}  {'goal':26s} verdict")
    for f in figs:
        print(f.line())
    if not args.no_record:
        _append_results(figs, ref_s, load1, short)
    return 0


def lockstep_only(repeats: int = 3) -> int:
    """The lockstep figure alone: CommonRoad, the loop, CommonRoad again, then where a
    period goes (the stage timers run the loop again; their figure is context)."""
    from bench.bench_lockstep import stage_times

    ref_s = ref_loop_s()
    print(f"bench_compare --lockstep {dt.datetime.now().isoformat(timespec='seconds')}  "
          f"load {os.getloadavg()[0]:.2f}  ref loop {ref_s:.3f} s")
    cr0 = commonroad_mb_rtf(2.0)
    ls, _ = lockstep_loop_rtf(repeats)
    cr1 = commonroad_mb_rtf(2.0)
    cr = 0.5 * (cr0 + cr1)
    ratio = ls / cr
    print(f"CommonRoad MB {cr0:.2f}x / {cr1:.2f}x RT (before / after); lockstep DLC loop "
          f"{ls:.2f}x RT: {ratio:.2f}x CommonRoad (goal >= 10x: "
          f"{'met' if ratio >= 10.0 else 'NOT met'})")
    _, stages = stage_times("dlc", repeats)
    for label, us in stages.items():
        print(f"  {label:46s} {us:8.1f} us / period")
    return 0


def _append_results(figs: list[Figure], ref_s: float, load1: float, short: bool) -> None:
    """One dated line per run: every figure as value (ratio to its anchor)."""
    parts = []
    for f in figs:
        if f.value is None:
            parts.append(f"{f.name.strip()}: n/a")
            continue
        r = "" if f.ratio is None or "context" in f.goal else f" ({f.ratio:.2f}x)"
        parts.append(f"{f.name.strip()}: {f.value:.4g} {f.unit}{r}")
    new = not RESULTS.exists()
    with RESULTS.open("a") as fh:
        if new:
            fh.write("# bench_compare results\n\nOne line per run of `bench/bench_compare.py`: "
                     "date, host, mode, machine speed (plain Python loop of 1M `s += i`), "
                     "1-min load, then every figure with its ratio to its anchor.\n\n")
        stamp = dt.datetime.now().isoformat(timespec="minutes")
        fh.write(f"- {stamp} {platform.node()} {'short' if short else 'full'} "
                 f"ref-loop {ref_s:.3f} s, load {load1:.1f}: " + "; ".join(parts) + "\n")


if __name__ == "__main__":
    sys.exit(main())
