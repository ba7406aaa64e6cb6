"""The steering reversal rule judged against a predicted target: one lockstep run per maneuver.

    .venv/bin/python scripts/reversal_prediction.py --predict mean|quadratic|reference
        [--runs dlc,slalom,...] [--set reference_smoothing_s=0.2]

The lower layer's reversal rule (docs/control.md, item 16) holds a steering command that
would turn back unless turning back brings the declared actuator model closer to the
target over N periods, the target extrapolated at its mean rate over the last N periods
(``mean``: the shipped rule, re-implemented here in Python; it reproduces the shipped
figures). ``quadratic`` extrapolates it with the rate and acceleration of a least-squares
quadratic through the last N + 1 targets instead, so a target that keeps its direction
but changes its rate is predicted as such. The rule's simulation is the same. The
script replaces ``ecu.actuation.keep_directions`` in this process only (diagnostic
tool), runs each maneuver in lockstep (realistic sensors, ``hardware``, shipped
calibration, or the default one with ``--set`` keys replaced) and prints the worst
chatter (worst torque / worst steer), max lateral error and cones.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from chatter_runs import calibration_with

import ecu.actuation as actuation
from ecu._actuation_kernel import _horizon_cost
from sil.rig.config import RunConfig
from sil.rig.run import run

RUNS = {
    "dlc": {"maneuver": "dlc"},
    "slalom": {"maneuver": "slalom"},
    "step-yaw": {"maneuver": "step-yaw"},
    "dlc-gentle": {"maneuver": "dlc-gentle"},
    "circle": {"maneuver": "circle"},
    "step-yaw-st": {"maneuver": "step-yaw", "load": "st"},
    "dlc-seed1": {"maneuver": "dlc", "seed": 1},
    "dlc-seed2": {"maneuver": "dlc", "seed": 2},
    "dlc-seed3": {"maneuver": "dlc", "seed": 3},
    "step-yaw-st-seed1": {"maneuver": "step-yaw", "load": "st", "seed": 1},
    "slalom-seed1": {"maneuver": "slalom", "seed": 1},
    "step-yaw-seed1": {"maneuver": "step-yaw", "seed": 1},
}
DEFAULT = ("dlc", "slalom", "step-yaw", "dlc-gentle", "circle", "step-yaw-st", "dlc-seed1")
STATS = {"calls": 0, "held": 0}


def _horizon_cost_quadratic(u0: float, x0: float, aims: np.ndarray, n: int, r_i: float,
                            torque: bool, params: np.ndarray) -> float:
    """``_horizon_cost`` against t_j = t0 + j v + j^2 a / 2, v and a of the least-squares
    quadratic through the held targets (oldest first), evaluated at the newest."""
    m = aims.shape[0]
    t0 = float(aims[-1])
    if m < 3:
        v = float(aims[-1] - aims[0]) / max(m - 1, 1)
        return float(_horizon_cost(u0, x0, t0, v, n, r_i, torque, params))
    k = np.arange(m, dtype=float) - (m - 1)  # 0 at the newest
    c2, c1, c0 = np.polyfit(k, aims, 2)
    t0, v, a = c0, c1, 2.0 * c2
    # the layer's own simulation (ecu._actuation_kernel._horizon_cost) with the curved target
    from ecu._actuation_kernel import _policy, _predict
    x = _predict(x0, u0, r_i, torque, params)
    cost = (x - t0) ** 2
    prev = u0
    for j in range(1, n):
        t = t0 + j * v + 0.5 * j * j * a
        u = _policy(x, t, prev, r_i, torque, params)
        x = _predict(x, u, r_i, torque, params)
        cost += (x - t) ** 2
        prev = u
    return float(cost)


def _keep_directions(mode: str):  # type: ignore[no-untyped-def]
    def keep(cmd, last, step, est, aims, n_aims, horizon, regen, torque, params):  # type: ignore[no-untyped-def]
        m = n_aims - 1
        for i in range(4):
            u = cmd[i]
            prev = last[i]
            if not ((u - prev) * step[i] < 0.0):
                continue
            STATS["calls"] += 1
            if mode == "quadratic-all" or (mode == "quadratic" and not torque):
                turn = _horizon_cost_quadratic(u, est[i], aims[:n_aims, i], horizon, regen[i],
                                               torque, params)
                hold = _horizon_cost_quadratic(prev, est[i], aims[:n_aims, i], horizon,
                                               regen[i], torque, params)
            else:
                aim = aims[m, i]
                v = (aims[m, i] - aims[0, i]) / m if m > 0 else 0.0
                turn = _horizon_cost(u, est[i], aim, v, horizon, regen[i], torque, params)
                hold = _horizon_cost(prev, est[i], aim, v, horizon, regen[i], torque, params)
            if not turn < hold:
                cmd[i] = prev
                STATS["held"] += 1
    return keep


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--predict", choices=("mean", "quadratic", "quadratic-all"), default="mean",
                    help="quadratic-all: also for the torque rule (when its horizon is set)")
    ap.add_argument("--runs", default=",".join(DEFAULT), help=", ".join(RUNS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a default-calibration key replaced (as scripts/chatter_runs.py)")
    a = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    cal = str(calibration_with(a.set, Path(tmp.name) / "calibration.toml")) if a.set else ""
    actuation.keep_directions = _keep_directions(a.predict)  # type: ignore[attr-defined]
    cells = []
    for name in a.runs.split(","):
        STATS["calls"] = STATS["held"] = 0
        cfg = RunConfig(mode="lockstep", calibration=cal, **RUNS[name])  # type: ignore[arg-type]
        with tempfile.TemporaryDirectory() as d:
            s = run(cfg, Path(d), progress=False, plots=False)
        ch = s["command_chatter"]
        tq = max(v for k, v in ch.items() if k.startswith("torque_"))
        st = max(v for k, v in ch.items() if k.startswith("steer_"))
        cell = f"{100 * ch['worst']:.1f} % ({100 * tq:.1f} / {100 * st:.1f})"
        if name.startswith(("dlc", "slalom")):
            cell += f", {s['max_lateral_error_m']:.3f} m, {s['cones_struck']}"
        cells.append(cell)
        print(f"{name}: {cell}; reversals judged {STATS['calls']}, held {STATS['held']}",
              flush=True)
    print(f"| {a.predict} {' '.join(a.set)} | " + " | ".join(cells) + " |")
    tmp.cleanup()


if __name__ == "__main__":
    main()
