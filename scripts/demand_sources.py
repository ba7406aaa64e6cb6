"""Where the motion demand's period-to-period content comes from: one instrumented run.

    .venv/bin/python scripts/demand_sources.py dlc [--sensors ideal] [--seed 1]
        [--load st] [--window-s 0.5] [--dump 3.5]

Runs the maneuver in lockstep (shipped calibration), wraps ``MotionController.step`` of this
process and logs its inputs (yaw rate, v_y, v_x, heading) and outputs (demand, e_y, e_phi,
w_ref, s). Per window it prints the period-2 amplitude ``rms(x_k - (x_(k-1) + x_(k+1)) / 2)``
(half the rms second difference, as ``chatter_stages.py``) of the Fy and Mz demands, of
their feed-forward and feedback parts (path reference: Fy feedback
``-m lambda de_y/dt - K sat(sigma / Phi)``, the rest the feed-forward ``m v s_dot kappa``;
Mz feedback ``-kp_w e_w``, the rest ``I_z dw_ref/dt`` plus the slow integral) and of the
inputs. ``--dump T`` prints the second differences of the demands and of their
feed-forward parts in the window starting at T, which tells a smooth fast demand
(one-signed) from alternation (sign flipping each period). Diagnostic tool.
"""

from __future__ import annotations

import argparse

import numpy as np
from lockstep_probe import add_run_options, headline, run

import ecu.calibration as calibration
import ecu.motion as motion

LOG: list[list[float]] = []
COLS = ("t", "x", "y", "heading", "vx", "vy", "yaw_rate", "fx", "fy", "mz", "e_y", "e_phi",
        "w_ref", "s")


def _instrument() -> None:
    step = motion.MotionController.step

    def logged(self, reference, t_s, x_m, y_m, heading_rad, vx, vy, yaw_rate, mu,
               achieved=None, last_demand=None):  # type: ignore[no-untyped-def]
        if t_s == 0.0:
            LOG.clear()  # the node's warm-up resets the controller: keep the run only
        out = step(self, reference, t_s, x_m, y_m, heading_rad, vx, vy, yaw_rate, mu,
                   achieved, last_demand)
        LOG.append([t_s, x_m, y_m, heading_rad, vx, vy, yaw_rate, out.fx_n, out.fy_n,
                    out.mz_nm, out.e_y_m, out.e_phi_rad, out.yaw_rate_ref_rad_s, out.s_m])
        return out

    motion.MotionController.step = logged  # type: ignore[method-assign]


def _p2(x: np.ndarray) -> float:
    return float(np.std(x[1:-1] - 0.5 * (x[:-2] + x[2:])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_options(ap)
    ap.add_argument("--dump", type=float, metavar="T_S",
                    help="print the second differences in the window starting at T_S")
    a = ap.parse_args()
    _instrument()
    cfg, kw, _trace, summ, ch = run(a)
    print(headline(f"{a.maneuver} {kw} seed {a.seed}", summ, ch))
    L = {c: v for c, v in zip(COLS, np.array(LOG).T, strict=True)}
    cal = calibration.Calibration.load(cfg.ecu_calibration().name)
    m, lam = cal.mass_kg, cal.smc_lambda
    e_psi = -L["e_phi"]
    de_y = L["vx"] * np.sin(e_psi) + L["vy"] * np.cos(e_psi)
    sigma = de_y + lam * L["e_y"]
    if a.maneuver.startswith("step-yaw"):
        sigma = L["vy"]
        de_y = L["vy"]
    fy_fb = -m * lam * de_y - cal.smc_gain * np.clip(sigma / cal.smc_boundary, -1.0, 1.0)
    fy_ff = L["fy"] - fy_fb
    mz_fb = -cal.yaw_kp * (L["yaw_rate"] - L["w_ref"])
    mz_ff = L["mz"] - mz_fb
    t = L["t"]
    win = a.window_s
    print(f"per {win} s window, period-2 amplitude: demand (feed-forward / feedback) | inputs")
    for t0 in np.arange(0.0, t[-1] - win + 1e-9, win):
        sl = (t >= t0 - 1e-9) & (t < t0 + win - 1e-9)
        print(f"{t0:5.2f} s Fy {_p2(L['fy'][sl]):5.1f} N ({_p2(fy_ff[sl]):5.1f} / "
              f"{_p2(fy_fb[sl]):5.1f}) Mz {_p2(L['mz'][sl]):5.1f} N m ({_p2(mz_ff[sl]):5.1f} / "
              f"{_p2(mz_fb[sl]):5.1f}) | yaw rate {1e3 * _p2(L['yaw_rate'][sl]):.3f} mrad/s "
              f"v_y {1e3 * _p2(L['vy'][sl]):.3f} mm/s "
              f"v_x sin(e_psi) {1e3 * _p2(L['vx'][sl] * np.sin(e_psi[sl])):.3f} mm/s "
              f"e_y {1e3 * _p2(L['e_y'][sl]):.3f} mm w_ref {1e3 * _p2(L['w_ref'][sl]):.3f} mrad/s")
    if a.dump is not None:
        sl = (t >= a.dump - 1e-9) & (t < a.dump + win - 1e-9)
        with np.printoptions(linewidth=160, precision=0, suppress=True):
            for name, x in (("Fy demand", L["fy"]), ("Fy feed-forward", fy_ff),
                            ("Mz demand", L["mz"]), ("Mz feed-forward", mz_ff)):
                print(f"second differences of {name} from {a.dump} s:\n{np.diff(x[sl], 2)}")


if __name__ == "__main__":
    main()
