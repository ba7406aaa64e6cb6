"""What the diagnostic scripts share: the run options and one lockstep run of this process.

The diagnostic scripts (``chatter_stages.py``, ``demand_sources.py``) wrap functions of
this process first and then call :func:`run`, so the lockstep engine runs the wrapped
code; each prints its headline with :func:`headline`.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

from sil.rig import records
from sil.rig.config import RunConfig
from sil.rig.lockstep import run_lockstep
from sil.rig.run import build_maneuver
from sil.scenario.metrics import command_chatter, summarize

OPTIONS = ("load", "constraint", "objective", "steering", "compensation", "actuators",
           "sensors")


def add_run_options(ap: argparse.ArgumentParser) -> None:
    """The maneuver, the factor options of ``sil run``, the seed and the window length."""
    ap.add_argument("maneuver")
    for opt in OPTIONS:
        ap.add_argument(f"--{opt}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window-s", type=float, default=0.5)


def run(a: argparse.Namespace) -> tuple[RunConfig, dict[str, Any], Any, dict, dict]:
    """One lockstep run of the parsed options: its config, the options given, the trace,
    the summary and the command chatter."""
    kw = {k: getattr(a, k) for k in OPTIONS if getattr(a, k) is not None}
    cfg = RunConfig(maneuver=a.maneuver, mode="lockstep", seed=a.seed, **kw)
    man = build_maneuver(cfg)
    with tempfile.TemporaryDirectory() as d:
        raw = run_lockstep(cfg, man.reference, man.duration_s, Path(d))
    trace = records.build_trace(raw.plant_rows, raw.ecu_rows)
    return cfg, kw, trace, summarize(man, trace), command_chatter(trace)


def headline(label: str, summ: dict, ch: dict) -> str:
    """Tracking and the worst command chatter of a run, one line."""
    return (f"{label}: max lateral error {summ.get('max_lateral_error_m')} m, cones "
            f"{summ.get('cones_struck')}, worst chatter {100 * float(ch['worst'] or 0.0):.1f} % "
            f"({ch['worst_signal']})")
