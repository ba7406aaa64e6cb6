"""The limit runs of the chatter items in one row: worst command chatter and tracking.

    .venv/bin/python scripts/chatter_runs.py [--set reference_smoothing_s=0.2] [--runs dlc,slalom]

Runs each maneuver with ``sil run M --mode lockstep --no-plots`` (realistic sensors,
``hardware`` actuators, the default vehicle) on the default calibration with the ``--set``
keys replaced (names and units as in the calibration TOML), and prints per run the worst
of the eight commands' ``command_chatter`` (worst torque / worst steer) and, for the path
maneuvers, the max lateral error, the cones struck and the max yaw-rate error, from
summary.json. The default
runs are those of docs/control.md's chatter tables: the limit dlc, slalom, step yaw,
dlc-gentle, circle, step yaw with load ``st`` and the limit dlc on seed 1; ``--runs``
also takes further seeds (``dlc-seed2``, ``slalom-seed1``, ...), ``dlc-ideal`` (the
limit dlc with ``--actuators ideal``) and ``tracking`` (seeds 0-3 of the dlc, slalom,
step yaw and dlc-gentle). For the step yaw the tracking figures are its overshoot, rise
time and steady-state yaw-rate error (its max yaw-rate error is the reference's step).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

RUNS = {
    "dlc": ["dlc"],
    "slalom": ["slalom"],
    "step-yaw": ["step-yaw"],
    "dlc-gentle": ["dlc-gentle"],
    "circle": ["circle"],
    "step-yaw-st": ["step-yaw", "--load", "st"],
    "dlc-seed1": ["dlc", "--seed", "1"],
}
DEFAULT = tuple(RUNS)
# further seeds, by name on --runs
RUNS.update({f"dlc-seed{k}": ["dlc", "--seed", str(k)] for k in (2, 3)})
for _m in ("slalom", "step-yaw", "dlc-gentle"):
    RUNS.update({f"{_m}-seed{k}": [_m, "--seed", str(k)] for k in (1, 2, 3)})
RUNS.update({f"step-yaw-st-seed{k}": ["step-yaw", "--load", "st", "--seed", str(k)]
             for k in (1, 2, 3)})
# the tracking table of docs/control.md: seeds 0-3 of the four maneuvers
TRACKING = tuple(f"{m}{'' if k == 0 else f'-seed{k}'}"
                 for m in ("dlc", "slalom", "step-yaw", "dlc-gentle") for k in range(4))
# a plant without actuator dynamics (the ECU declares none and compensates nothing)
RUNS["dlc-ideal"] = ["dlc", "--actuators", "ideal"]
CALIBRATION = Path(__file__).resolve().parents[1] / "ecu" / "calibration" / "default.toml"


def calibration_with(sets: list[str], out: Path) -> Path:
    """The default calibration TOML with each ``key=value`` of ``sets`` replaced in place."""
    text = CALIBRATION.read_text(encoding="utf-8")
    for item in sets:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set {item!r}: expected KEY=VALUE")
        pattern = re.compile(rf"^({re.escape(key)}\s*=\s*)[^#\n]*?(\s*(#.*)?)$", re.M)
        text, n = pattern.subn(lambda m, v=value: f"{m.group(1)}{v}{m.group(2)}", text)
        if n != 1:
            raise SystemExit(f"--set {key}: found {n} times in {CALIBRATION.name}")
    out.write_text(text, encoding="utf-8")
    return out


def _num(v: float | None, digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--runs", default=",".join(DEFAULT),
                    help="comma-separated, of: " + ", ".join(RUNS)
                    + "; or 'tracking' (seeds 0-3 of dlc, slalom, step-yaw, dlc-gentle)")
    a = ap.parse_args()
    names = list(TRACKING) if a.runs == "tracking" else a.runs.split(",")
    for n in names:
        if n not in RUNS:
            raise SystemExit(f"unknown run {n!r}")
    with tempfile.TemporaryDirectory() as d:
        cal = calibration_with(a.set, Path(d) / "calibration.toml")
        cells = []
        for n in names:
            out = Path(d) / n
            cmd = [sys.executable, "-m", "sil.cli", "run", *RUNS[n], "--mode", "lockstep",
                   "--no-plots", "--quiet", "--calibration", str(cal), "--out", str(out)]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            s = json.loads((out / "summary.json").read_text())
            ch = s["command_chatter"]
            tq = max(v for k, v in ch.items() if k.startswith("torque_"))
            st = max(v for k, v in ch.items() if k.startswith("steer_"))
            cell = f"{100 * ch['worst']:.1f} % ({100 * tq:.1f} / {100 * st:.1f})"
            if s.get("max_lateral_error_m") is not None and n != "circle":
                cell += f", {s['max_lateral_error_m']:.3f} m, {s.get('cones_struck', 0)}"
            if s.get("maneuver") == "step-yaw":
                # its max yaw-rate error is the reference's step itself
                cell += (f", overshoot {_num(s['yaw_overshoot_pct'], 1)} %, rise "
                         f"{_num(s['yaw_rise_time_s'], 3)} s, steady "
                         f"{_num(s['steady_yaw_rate_error_deg_s'], 3)} deg/s")
            elif s.get("max_yaw_rate_error_deg_s") is not None:
                cell += f", {s['max_yaw_rate_error_deg_s']:.2f} deg/s"
            cells.append(cell)
            print(f"{n}: {cell}", flush=True)
        print(f"| {' '.join(a.set) or 'shipped'} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
