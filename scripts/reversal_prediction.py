"""The steering reversal rule judged against a predicted target: one lockstep run per maneuver.

    .venv/bin/python scripts/reversal_prediction.py --predict mean|quadratic|quadratic-all
        [--runs dlc,slalom,...] [--set reference_smoothing_s=0.2]

The lower layer's reversal rule (docs/control.md, item 16) holds a steering command that
would turn back unless turning back brings the declared actuator model closer to the
target over N periods, the target extrapolated at its mean rate over the last N periods
(``mean``: the shipped rule; it reproduces the shipped figures). ``quadratic``
extrapolates it with the rate and acceleration of a least-squares quadratic through the
last N + 1 targets instead, so a target that keeps its direction but changes its rate is
predicted as such (``quadratic-all``: also for the torque rule, which
``--set compensation_torque_reversal_periods=6`` switches on). The rule's simulation is
the same. The script builds the controller with the readable lower layer
(``ActuationReference``, equal to the compiled one bit for bit) with the prediction
replaced, in this process only (diagnostic tool), runs each maneuver in lockstep
(realistic sensors, ``hardware``, shipped calibration, or the default one with ``--set``
keys replaced) and prints the worst chatter (worst torque / worst steer), max lateral
error and cones.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from chatter_runs import calibration_with

import ecu.controller as controller
from ecu.actuation import ActuationReference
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


def _fit(aims: list[list[float]], i: int) -> tuple[float, float, float]:
    """Newest target, rate and acceleration of wheel i's held targets (oldest first):
    the least-squares quadratic through them, evaluated at the newest (fewer than three
    targets: the mean rate, no acceleration)."""
    col = np.array([row[i] for row in aims], dtype=float)
    m = col.size
    if m < 3:
        return float(col[-1]), (float(col[-1] - col[0]) / (m - 1) if m > 1 else 0.0), 0.0
    c2, c1, c0 = np.polyfit(np.arange(m, dtype=float) - (m - 1), col, 2)
    return float(c0), float(c1), float(2.0 * c2)


def _layer(mode: str) -> type[ActuationReference]:
    """The readable lower layer (bit-identical to the compiled one) with the reversal
    rule's target prediction replaced: the rule's own simulation (``*_policy``,
    ``predict_*``) against t_j = t_0 + j v + j^2 a / 2."""

    class Predicted(ActuationReference):
        _fitted: tuple[float, float, float] | None = None

        def aim_rate(self, aims: list[list[float]], i: int) -> float:  # type: ignore[override]
            STATS["calls"] += 1
            torque = aims is getattr(self, "_aims_t", None)
            curved = mode == "quadratic-all" or (mode == "quadratic" and not torque)
            self._fitted = _fit(aims, i) if curved else None
            return ActuationReference.aim_rate(aims, i)

        def _cost(self, u0: float, x0: float, n: int, policy, predict) -> float:  # type: ignore[no-untyped-def]
            assert self._fitted is not None
            t0, v, a = self._fitted
            x = predict(x0, u0)
            cost = (x - t0) ** 2
            prev = u0
            for j in range(1, n):
                tj = t0 + j * v + 0.5 * j * j * a
                u = policy(x, tj, prev)
                x = predict(x, u)
                cost += (x - tj) ** 2
                prev = u
            return cost

        def steer_horizon_cost(self, u0: float, x0: float, t0: float, v: float,
                               n: int) -> float:
            if self._fitted is None:
                return super().steer_horizon_cost(u0, x0, t0, v, n)
            return self._cost(u0, x0, n, self.steer_policy, self.predict_steer)

        def torque_horizon_cost(self, u0: float, x0: float, t0: float, v: float, n: int,
                                regen_nm: float) -> float:
            if self._fitted is None:
                return super().torque_horizon_cost(u0, x0, t0, v, n, regen_nm)
            return self._cost(u0, x0, n,
                              lambda x, tj, prev: self.torque_policy(x, tj, prev, regen_nm),
                              lambda x, u: self.predict_torque(x, u, regen_nm))

        @staticmethod
        def keeps_direction(u: float, prev: float, step: float, cost_turn: float,
                            cost_hold: float) -> bool:
            held = ActuationReference.keeps_direction(u, prev, step, cost_turn, cost_hold)
            STATS["held"] += int(held)
            return held

    return Predicted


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
    controller.Actuation = _layer(a.predict)  # type: ignore[misc]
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
