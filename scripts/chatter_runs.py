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
also takes further seeds (``dlc-seed2``, ``slalom-seed1``, ...) and ``dlc-ideal`` (the
limit dlc with ``--actuators ideal``).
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
RUNS.update({f"slalom-seed{k}": ["slalom", "--seed", str(k)] for k in (1, 2)})
RUNS.update({f"step-yaw-seed{k}": ["step-yaw", "--seed", str(k)] for k in (1, 2)})
RUNS.update({f"step-yaw-st-seed{k}": ["step-yaw", "--load", "st", "--seed", str(k)]
             for k in (1, 2)})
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--runs", default=",".join(DEFAULT),
                    help="comma-separated, of: " + ", ".join(RUNS))
    a = ap.parse_args()
    names = a.runs.split(",")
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
            if s.get("max_yaw_rate_error_deg_s") is not None:
                cell += f", {s['max_yaw_rate_error_deg_s']:.2f} deg/s"
            cells.append(cell)
            print(f"{n}: {cell}", flush=True)
        print(f"| {' '.join(a.set) or 'shipped'} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
