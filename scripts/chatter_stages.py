"""Where command chatter first appears: one instrumented lockstep run, stage by stage.

    .venv/bin/python scripts/chatter_stages.py step-yaw --load st [--wheel FR]
        [--set inverse_util_max=0.97] [--window-s 0.5]

Runs the maneuver in lockstep (shipped calibration unless ``--set`` overrides a field) and
logs per period: the motion demand, the load estimate, the allocation f, the inverse tire's
slip angle, the eq. (35) target, the steering target handed to eq. (24) and its
two-degree-of-freedom split, the actuator model's state, the eq. (24) output and the
limiter's output; the eq. (4) torque before and after the slip limiter, its split and
eq. (24). It
prints, per stage, the share of periods whose first difference reverses with both steps
above the chatter thresholds (steer 0.05 deg, torque 5 N m, forces 5 N m / r, demand 50 N /
50 N m), and per window the period-2 amplitude ``rms(x_k - (x_(k-1) + x_(k+1)) / 2)`` and
the reversals of the commands. The logging wraps ``Controller.step`` and
``Actuation.commands`` of this process only, with ``Actuation.step`` taking the
method-by-method path (``ActuationReference.step``, equal to the one-call kernel) so that
``commands`` is called (diagnostic tool). ``--dump`` also writes each period's constraint
polygons (``poly``, (4, K, 2) vertices in N, flattened) and each wheel's distance to its
bound (``slack``).

Probes of the AFV bound (docs/control.md, item 22), each a change of this process only:
``--afv-steer-rate-scale X`` / ``--afv-rate-scale X`` widen the AFV's steering / torque
rate window X times (the actuation's limiter unchanged); ``--afv-arc-step-deg D`` adds the
friction circle's points at the fixed directions k D between adjacent fully sliding hull
vertices (a bound whose vertices on the circle do not move with the window's sampling).
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
from lockstep_probe import add_run_options, headline, run

import ecu.actuation as actuation
import ecu.actuation._kernel as kernel
import ecu.allocation.allocator as allocator
import ecu.calibration as calibration
import ecu.controller as controller
from sil.scenario.metrics import chatter_share

WHEELS = ("FL", "FR", "RL", "RR")
LOG: dict[str, list[np.ndarray]] = {}


def _rec(key: str, value: object) -> None:
    LOG.setdefault(key, []).append(np.array(value, dtype=float).ravel().copy())


def _instrument() -> None:
    step = controller.Controller.step
    commands = actuation.Actuation.commands

    def logged_step(self, sensors, reference):  # type: ignore[no-untyped-def]
        if self.cycle == 0:
            LOG.clear()  # the node's warm-up resets the controller: keep the run only
        out = step(self, sensors, reference)
        d = out.diagnostics
        for key, val in (("demand", d.demand), ("fz_hat", d.fz_hat), ("f", d.f_alloc),
                         ("alpha", d.slip_angle_rad), ("road", d.steer_target_rad),
                         ("cmd_t", out.commands.torque_nm), ("cmd_s", out.commands.steer_rad)):
            _rec(key, val)
        _rec("slack", _bound_slack(d.polygons, d.f_alloc))
        if d.polygons is not None:
            _rec("poly", d.polygons)  # (4, K, 2) vertices in N, flattened
        return out

    def logged_commands(self, torque_nm, steer_act_rad, torque_meas, steer_meas,
                        wheel_speed=None, last_cmd=None):  # type: ignore[no-untyped-def]
        _rec("tq_in", torque_nm)
        _rec("st_in", steer_act_rad)
        slip = self.limit_slip(list(torque_nm), wheel_speed) if wheel_speed is not None \
            else torque_nm
        _rec("tq_slip", slip)
        tq, st = commands(self, torque_nm, steer_act_rad, torque_meas, steer_meas,
                          wheel_speed, last_cmd)
        _rec("tq_24", tq)
        _rec("st_24", st)
        state, flags = self._state, self._flags
        # the two-degree-of-freedom target eq. (24) aimed at (r_s + q), or the input as is
        s0 = kernel.S_SPLIT_S
        _rec("st_split", state[s0] + state[s0 + 1] if flags[kernel.F_SPLIT_S]
             else steer_act_rad)
        _rec("s_o", state[kernel.S_EST_S].copy() if flags[kernel.F_EST] else steer_meas)
        # the same for the torque targets (after the slip limiter)
        t0 = kernel.S_SPLIT_T
        _rec("tq_split", state[t0] + state[t0 + 1] if flags[kernel.F_SPLIT_T] else slip)
        return tq, st

    controller.Controller.step = logged_step
    actuation.Actuation.commands = logged_commands
    actuation.Actuation.step = actuation.ActuationReference.step  # type: ignore[method-assign]


def _bound_slack(polygons: np.ndarray | None, f: np.ndarray) -> np.ndarray:
    """Per wheel, the distance (N) from the allocated force to its polygon's nearest edge,
    negative inside (0: on the bound); NaN without polygons."""
    out = np.full(4, np.nan)
    if polygons is None:
        return out
    for w in range(4):
        v = np.asarray(polygons[w], dtype=float)
        e = np.roll(v, -1, axis=0) - v
        length = np.hypot(e[:, 0], e[:, 1])
        ok = length > 1e-9
        if not ok.any():
            continue
        n = np.stack([e[ok, 1], -e[ok, 0]], axis=1) / length[ok, None]
        d = (f[2 * w:2 * w + 2] - v[ok]) @ np.array([1.0, 0.0]) * n[:, 0] + \
            (f[2 * w:2 * w + 2] - v[ok]) @ np.array([0.0, 1.0]) * n[:, 1]
        # vertices counter-clockwise: the outward normal is (e_y, -e_x); orientation-free
        sign = 1.0 if np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]) > 0 \
            else -1.0
        out[w] = float(np.max(sign * d))
    return out


def _override(fields: dict[str, float]) -> None:
    load = calibration.Calibration.load.__func__  # type: ignore[attr-defined]

    def patched(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
        return dataclasses.replace(load(cls, *args, **kwargs), **fields)

    calibration.Calibration.load = classmethod(patched)  # type: ignore[method-assign]


def _widen_afv_rates(scale: float, steer_scale: float) -> None:
    """Probe: the AFV's torque rate window (eqs. 27-29) ``scale`` times wider and its
    steering rate window (eqs. 32-34) ``steer_scale`` times, in both the readable and the
    compiled path (the kernel reads them from ``_params``)."""
    from ecu.allocation.afv import AfvConstraint

    init = AfvConstraint.__init__

    def wide(self, cal):  # type: ignore[no-untyped-def]
        init(self, cal)
        self.torque_rate_per_s *= scale
        self.steer_rate_per_s *= steer_scale
        self._params[5] = self.torque_rate_per_s
        self._params[7] = self.steer_rate_per_s

    AfvConstraint.__init__ = wide  # type: ignore[method-assign]


ARC_STATS = {"periods": 0, "anchored": 0, "overflow": 0}


def _anchor_afv_arc(step_rad: float) -> None:
    """Probe of a time-continuous AFV bound: where two adjacent hull vertices both lie on
    the friction circle (fully sliding, |u| = 1 in scaled units), add the circle's points at
    the fixed directions k step_rad between them. Those forces are attainable (the window's
    sliding stretch between the two samples maps onto that arc), so the constraint means
    the same; its vertices on the arc no longer slide with the window's sampling. The
    readable AFV path with the extra points (the hull keeps at most K vertices: a wheel
    whose hull would exceed K keeps this period's original points)."""
    from ecu.allocation.afv import AfvConstraint, convex_hull
    from ecu.allocation.afv_constants import N_POINTS
    from ecu.tire import brush_forces

    def prepare(self, fz_hat, mu, inputs):  # type: ignore[no-untyped-def]
        k_lo, k_hi, a_lo, a_hi = self.windows(inputs)
        self.kappa_range[:, 0], self.kappa_range[:, 1] = k_lo, k_hi
        self.alpha_range[:, 0], self.alpha_range[:, 1] = a_lo, a_hi
        kap, alp = self.slip_points(k_lo, k_hi, a_lo, a_hi, mu)
        ux, uy = brush_forces(kap, alp, 1.0 / mu, mu, self.cs, self.ca)
        pts = []
        for w in range(4):
            base = list(zip(ux[w].tolist(), uy[w].tolist(), strict=True))
            hull = convex_hull(base)
            extra = []
            n = len(hull)
            for i in range(n if n >= 3 and step_rad > 0.0 else 0):
                (px, py), (qx, qy) = hull[i], hull[(i + 1) % n]
                if math.hypot(px, py) < 1.0 - 1e-9 or math.hypot(qx, qy) < 1.0 - 1e-9:
                    continue
                t0 = math.atan2(py, px)
                span = (math.atan2(qy, qx) - t0) % (2.0 * math.pi)  # counter-clockwise
                if span >= math.pi:
                    continue
                j = math.floor(t0 / step_rad) + 1
                while j * step_rad < t0 + span - 1e-9:
                    extra.append((math.cos(j * step_rad), math.sin(j * step_rad)))
                    j += 1
            ARC_STATS["periods"] += 1
            if extra:
                if len(convex_hull(base + extra)) <= N_POINTS:
                    ARC_STATS["anchored"] += 1
                    base = base + extra
                else:
                    ARC_STATS["overflow"] += 1
            pts.append(base)
        m = max(len(p) for p in pts)
        xs = np.array([[p[min(i, len(p) - 1)][0] for i in range(m)] for p in pts])
        ys = np.array([[p[min(i, len(p) - 1)][1] for i in range(m)] for p in pts])
        self.set_points(xs, ys)

    AfvConstraint.prepare = prepare  # type: ignore[method-assign]
    init = allocator.Allocator.__init__

    def init_unfused(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        init(self, *args, **kwargs)
        self._afv_rows = None  # the fused kernel would bypass ``prepare``

    allocator.Allocator.__init__ = init_unfused  # type: ignore[method-assign]


def _p2(x: np.ndarray) -> np.ndarray:
    return x[1:-1] - 0.5 * (x[:-2] + x[2:])


def _reversals(x: np.ndarray, thr: float) -> int:
    d = np.diff(x)
    big = np.abs(d) > thr
    return int(np.count_nonzero((np.sign(d[1:]) * np.sign(d[:-1]) < 0) & big[1:] & big[:-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_run_options(ap)
    ap.add_argument("--wheel", choices=WHEELS)
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a calibration field (SI units, as in Calibration)")
    ap.add_argument("--afv-arc-step-deg", type=float, default=0.0, metavar="DEG",
                    help="probe: add friction-circle points at fixed multiples of DEG between "
                         "adjacent saturated AFV hull vertices (readable AFV path; 0: off, "
                         "negative: the readable path without extra points)")
    ap.add_argument("--afv-rate-scale", type=float, default=1.0, metavar="X",
                    help="probe: the AFV's torque rate window X times wider "
                         "(the actuation's limiter unchanged; 1: as calibrated)")
    ap.add_argument("--afv-steer-rate-scale", type=float, default=1.0, metavar="X",
                    help="probe: the AFV's steering rate window X times wider")
    ap.add_argument("--dump", metavar="NPZ",
                    help="also write every logged stage, one row a period, to this .npz")
    a = ap.parse_args()
    fields = {}
    for item in a.set:
        key, _, val = item.partition("=")
        fields[key] = float(val)
    if fields:
        _override(fields)
    if a.afv_rate_scale != 1.0 or a.afv_steer_rate_scale != 1.0:
        _widen_afv_rates(a.afv_rate_scale, a.afv_steer_rate_scale)
    if a.afv_arc_step_deg != 0.0:
        _anchor_afv_arc(math.radians(a.afv_arc_step_deg))
    _instrument()
    cfg, kw, _trace, summ, ch = run(a)
    print(headline(f"{a.maneuver} {kw} {fields}", summ, ch))
    if a.afv_arc_step_deg != 0.0:
        print(f"arc anchoring: {ARC_STATS}")
    L = {k: np.array(v) for k, v in LOG.items()}
    if a.dump:
        np.savez(a.dump, **L)
    r = calibration.Calibration.load(cfg.ecu_calibration().name).wheel_radius_m
    steer_thr, tq_thr = math.radians(0.05), 5.0
    print("reversal share per stage, % (steer: slip angle, eq. 35 target, eq. 24 input, "
          "its two-degree-of-freedom split, actuator model, eq. 24 output, limiter)")
    for i, w in enumerate(WHEELS):
        row = [f"{k} {100 * chatter_share(L[k][:, i], steer_thr):5.1f}"
               for k in ("alpha", "road", "st_in", "st_split", "s_o", "st_24", "cmd_s")]
        print(f"  steer {w}: " + " | ".join(row))
    for i, w in enumerate(WHEELS):
        row = [f"fx*r {100 * chatter_share(L['f'][:, 2 * i] * r, tq_thr):5.1f}"]
        row += [f"{k} {100 * chatter_share(L[k][:, i], tq_thr):5.1f}"
                for k in ("tq_in", "tq_slip", "tq_split", "tq_24", "cmd_t")]
        row.append(f"fy {100 * chatter_share(L['f'][:, 2 * i + 1], tq_thr / r):5.1f}")
        row.append(f"fz_hat {100 * chatter_share(L['fz_hat'][:, i], tq_thr / r):5.1f}")
        print(f"  torque {w}: " + " | ".join(row))
    dem = L["demand"]
    print("  demand Fx / Fy / Mz: " + " / ".join(
        f"{100 * chatter_share(dem[:, j], 50.0):.1f}" for j in range(3)))
    n = len(L["cmd_s"])
    win = max(3, round(a.window_s / 0.01))
    mu = calibration.Calibration.load(cfg.ecu_calibration().name).mu_nominal
    print(f"per {a.window_s} s window: period-2 amplitude (deg, N, N m) and command reversals")
    for k0 in range(0, n - win + 1, win):
        seg = slice(k0, k0 + win)
        dm = dem[seg]
        parts = []
        for i, w in enumerate(WHEELS):
            if a.wheel and w != a.wheel:
                continue
            deg = np.degrees
            fx, fy, fz = L["f"][seg, 2 * i], L["f"][seg, 2 * i + 1], L["fz_hat"][seg, i]
            util = float(np.max(np.hypot(fx, fy) / (mu * np.maximum(fz, 1.0))))
            parts.append(
                f"{w}: alpha {np.std(_p2(deg(L['alpha'][seg, i]))):.3f} "
                f"in {np.std(_p2(deg(L['st_in'][seg, i]))):.3f} "
                f"cmd {np.std(_p2(deg(L['cmd_s'][seg, i]))):.3f} "
                f"rev {_reversals(L['cmd_s'][seg, i], steer_thr):2d} | "
                f"fy {np.std(_p2(fy)):4.0f} fx {np.std(_p2(fx)):4.0f} "
                f"fz {np.std(_p2(fz)):3.0f} tq {np.std(_p2(L['cmd_t'][seg, i])):4.0f} "
                f"rev {_reversals(L['cmd_t'][seg, i], tq_thr):2d} util {util:.3f}")
        print(f"{k0 * 0.01:5.2f} s demand Fy {np.std(_p2(dm[:, 1])):4.0f} "
              f"Mz {np.std(_p2(dm[:, 2])):4.0f} | " + " || ".join(parts))


if __name__ == "__main__":
    main()
