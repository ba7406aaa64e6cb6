"""Virtual tire test rig and the fit of the ECU's brush model to the plant's tire.

What a tire engineer does with flat-track data, done on the plant's own tire function:
steady-state sweeps (pure slip ratio, pure slip angle, combined) at three loads, then a
least-squares fit of the three numbers the ECU's brush model has (calibration ``[tire]``:
``cs_per_fz``, ``ca_per_fz``, ``mu_nominal``) to the measured forces, in newtons. The
fitted model is the ECU's own (``ecu.tire.brush_forces``), so what is fitted is what runs.

``sil fit-tire --vehicle default|paper|PATH [--calibration NAME|PATH] [--write]``
prints the residuals and, with ``--write``, puts the three numbers into the calibration
TOML in place (every other line and comment kept).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import ecu.calibration
from dbc.validate import MU, fail, ranged
from ecu.tire import brush_forces
from plant.params import VehicleParams
from plant.tire import TIRE_MODELS, tire_forces_grid

LOAD_FACTORS = (0.5, 1.0, 2.0)
"""Rig loads as multiples of the car's mean static wheel load. At the friction limit the
wheel loads of this car span about 0.4-6 kN (inner rear to outer front, mean static 3 kN):
the rig tests from half the static load to the loaded outer front wheel."""
KAPPA_RANGE = 0.3  # pure and combined slip-ratio sweep, +-
ALPHA_RANGE_DEG = 15.0  # pure slip-angle sweep, +-
COMBINED_ALPHA_DEG = (-8.0, -4.0, -2.0, 2.0, 4.0, 8.0)
FITTED_KEYS = ("cs_per_fz", "ca_per_fz", "mu_nominal")
CALIBRATION_DIR = Path(ecu.calibration.__file__).resolve().parent
WRITE_DECIMALS = 4


@dataclass(frozen=True)
class RigData:
    """One sweep of the rig: per point slip ratio, slip angle [rad], load and forces [N]."""

    test: np.ndarray  # "pure-x", "pure-y", "combined"
    kappa: np.ndarray
    alpha_rad: np.ndarray
    fz_n: np.ndarray
    fx_n: np.ndarray
    fy_n: np.ndarray


def rig_loads_n(car: VehicleParams) -> np.ndarray:
    """The three rig loads [N] for this car."""
    mean_static = 0.5 * (car.static_wheel_load_n(0) + car.static_wheel_load_n(1))
    return mean_static * np.asarray(LOAD_FACTORS)


def run_rig(car: VehicleParams, mu: float = 1.0) -> RigData:
    """Sweep the plant's tire (the preset's selected model) in steady state."""
    kap_pure = np.linspace(-KAPPA_RANGE, KAPPA_RANGE, 61)
    alp_pure = np.radians(np.linspace(-ALPHA_RANGE_DEG, ALPHA_RANGE_DEG, 61))
    kap_comb = np.linspace(-KAPPA_RANGE, KAPPA_RANGE, 31)
    tests, kap, alp, fz = [], [], [], []
    for load in rig_loads_n(car):
        pts = ([("pure-x", k, 0.0) for k in kap_pure] + [("pure-y", 0.0, a) for a in alp_pure]
               + [("combined", k, math.radians(a)) for a in COMBINED_ALPHA_DEG for k in kap_comb])
        for name, k, a in pts:
            tests.append(name)
            kap.append(k)
            alp.append(a)
            fz.append(load)
    kap_a, alp_a, fz_a = np.array(kap), np.array(alp), np.array(fz)
    mf = car.magic_formula.vector() if car.magic_formula is not None else np.zeros(1)
    fx, fy = tire_forces_grid(TIRE_MODELS.index(car.tire_model), kap_a, np.tan(alp_a), fz_a,
                              float(mu), car.cs_per_fz, car.ca_per_fz, mf)
    return RigData(np.array(tests), kap_a, alp_a, fz_a, fx, fy)


def brush_residual(theta: np.ndarray, data: RigData) -> np.ndarray:
    """Brush force minus measured force at every rig point, [fx..., fy...] in newtons."""
    cs, ca, mu = theta
    fx, fy = brush_forces(data.kappa, data.alpha_rad, data.fz_n, mu, cs, ca)
    return np.concatenate([fx - data.fx_n, fy - data.fy_n])


def least_squares_lm(fun, x0: np.ndarray, max_iter: int = 100, tol: float = 1e-12) -> np.ndarray:
    """Levenberg-Marquardt with a central-difference Jacobian (a few parameters)."""
    x = np.asarray(x0, dtype=float).copy()
    r = fun(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(max_iter):
        h = 1e-6 * np.maximum(np.abs(x), 1e-3)
        jac = np.empty((r.size, x.size))
        for j in range(x.size):
            e = np.zeros_like(x)
            e[j] = h[j]
            jac[:, j] = (fun(x + e) - fun(x - e)) / (2.0 * h[j])
        jtj, jtr = jac.T @ jac, jac.T @ r
        improved = False
        while lam < 1e12:
            step = np.linalg.solve(jtj + lam * np.diag(np.diag(jtj)), -jtr)
            r_new = fun(x + step)
            cost_new = float(r_new @ r_new)
            if cost_new < cost:
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
        rel = (cost - cost_new) / max(cost, 1e-300)
        x, r, cost = x + step, r_new, cost_new
        lam = max(lam / 10.0, 1e-12)
        if rel < tol or np.all(np.abs(step) <= 1e-12 * np.maximum(np.abs(x), 1.0)):
            break
    return x


@dataclass(frozen=True)
class FitResult:
    cs_per_fz: float
    ca_per_fz: float
    mu_nominal: float
    rows: list[dict]  # residual statistics per load and test, then "all"
    rig_mu: float = 1.0

    def values(self) -> dict[str, float]:
        return {key: float(getattr(self, key)) for key in FITTED_KEYS}


def fit_brush(car: VehicleParams, mu: float = 1.0) -> FitResult:
    """Fit the ECU's brush model to the rig sweep of the car's tire."""
    data = run_rig(car, mu)
    # start from the small-slip slopes and the peak, as read off the curves
    theta0 = np.array([20.0, 17.0, 1.0])
    theta = least_squares_lm(lambda t: brush_residual(t, data), theta0)
    return FitResult(float(theta[0]), float(theta[1]), float(theta[2]),
                     residual_rows(theta, data), float(mu))


def residual_rows(theta: np.ndarray, data: RigData) -> list[dict]:
    """RMS and max force error (vector |dF|, N and % of the load's measured peak)."""
    res = brush_residual(theta, data)
    n = data.kappa.size
    err = np.hypot(res[:n], res[n:])
    mag = np.hypot(data.fx_n, data.fy_n)
    rows = []
    for load in np.unique(data.fz_n):
        at = data.fz_n == load
        peak = float(mag[at].max())
        for test in ("pure-x", "pure-y", "combined", "all"):
            sel = at & ((data.test == test) if test != "all" else True)
            rows.append(_stats(f"{load:.0f}", test, err[sel], peak))
    rows.append(_stats("all", "all", err, float(mag.max()), err / _peak_per_point(data, mag)))
    return rows


def _peak_per_point(data: RigData, mag: np.ndarray) -> np.ndarray:
    peak = np.empty_like(mag)
    for load in np.unique(data.fz_n):
        at = data.fz_n == load
        peak[at] = mag[at].max()
    return peak


def _stats(load: str, test: str, err: np.ndarray, peak: float,
           rel: np.ndarray | None = None) -> dict:
    rel = err / peak if rel is None else rel
    return {"load_n": load, "test": test, "rms_n": float(np.sqrt(np.mean(err**2))),
            "max_n": float(err.max()), "rms_pct": 100.0 * float(np.sqrt(np.mean(rel**2))),
            "max_pct": 100.0 * float(rel.max())}


def write_calibration(path: Path, values: dict[str, float]) -> None:
    """Set the ``[tire]`` keys of a calibration TOML in place, keeping every other line."""
    lines = path.read_text().splitlines(keepends=True)
    section = None
    done: set[str] = set()
    pat = re.compile(r"^([ \t]*)([A-Za-z0-9_]+)([ \t]*=[ \t]*)([^#\r\n]*?)([ \t]*)(#.*)?(\r?\n)?$")
    for i, line in enumerate(lines):
        head = re.match(r"^\s*\[([^\]]+)\]", line)
        if head:
            section = head.group(1).strip()
            continue
        m = pat.match(line)
        if section == "tire" and m and m.group(2) in values:
            key = m.group(2)
            new_val = f"{values[key]:.{WRITE_DECIMALS}f}"
            old_len = len(m.group(4)) + len(m.group(5))
            pad = " " * max(1, old_len - len(new_val)) if m.group(6) else ""
            lines[i] = (m.group(1) + key + m.group(3) + new_val + pad + (m.group(6) or "")
                        + (m.group(7) or ""))
            done.add(key)
    missing = set(values) - done
    if missing:
        raise ValueError(f"{path}: [tire] has no {sorted(missing)} to set")
    text = "".join(lines)
    parsed = tomllib.loads(text)["tire"]
    for key, v in values.items():
        if abs(parsed[key] - v) > 0.6 * 10.0**-WRITE_DECIMALS:
            raise ValueError(f"{path}: [tire] {key} did not take the value {v}")
    path.write_text(text)


def calibration_path(name_or_path: str) -> Path:
    path = Path(name_or_path)
    return path if path.suffix else CALIBRATION_DIR / f"{name_or_path}.toml"


def curve_summary(data: RigData) -> list[dict]:
    """Per rig load, what the curves show: peak friction coefficients (pure slip) and the
    secant stiffness per load over the two sweep points either side of zero slip."""
    rows = []
    for load in np.unique(data.fz_n):
        px = (data.fz_n == load) & (data.test == "pure-x")
        py = (data.fz_n == load) & (data.test == "pure-y")
        k, fx = data.kappa[px], data.fx_n[px]
        a, fy = data.alpha_rad[py], data.fy_n[py]
        ik, ia = np.argsort(np.abs(k))[1:3], np.argsort(np.abs(a))[1:3]
        rows.append({"load_n": float(load), "mu_x": float(np.max(np.abs(fx)) / load),
                     "mu_y": float(np.max(np.abs(fy)) / load),
                     "kx_per_fz": float(np.ptp(fx[ik]) / np.ptp(k[ik]) / load),
                     "ky_per_fz": float(np.ptp(fy[ia]) / np.ptp(a[ia]) / load)})
    return rows


def format_report(car: VehicleParams, fit: FitResult) -> str:
    out = [f"plant tire: {car.tire_model} ({car.name}); rig loads "
           + ", ".join(f"{f:.0f}" for f in rig_loads_n(car)) + " N; "
           f"pure kappa +-{KAPPA_RANGE}, pure alpha +-{ALPHA_RANGE_DEG:g} deg, combined alpha "
           + "/".join(f"{a:g}" for a in COMBINED_ALPHA_DEG) + " deg x kappa",
           f"fitted brush: cs_per_fz {fit.cs_per_fz:.4f}  ca_per_fz {fit.ca_per_fz:.4f}  "
           f"mu_nominal {fit.mu_nominal:.4f}",
           "measured (rig): load N, peak mu_x, peak mu_y, Kx/Fz, Ky/Fz [1/rad] (secant +-1 step)"]
    for c in curve_summary(run_rig(car, fit.rig_mu)):
        out.append(f"{c['load_n']:8.0f} {c['mu_x']:8.3f} {c['mu_y']:8.3f} {c['kx_per_fz']:8.2f} "
                   f"{c['ky_per_fz']:8.2f}")
    out.append("residual |F_brush - F_rig| (vector), per load and test, N and % of the load's peak")
    out.append(f"{'load N':>8} {'test':>9} {'rms N':>8} {'max N':>8} {'rms %pk':>8} "
               f"{'max %pk':>8}")
    for r in fit.rows:
        out.append(f"{r['load_n']:>8} {r['test']:>9} {r['rms_n']:8.1f} {r['max_n']:8.1f} "
                   f"{r['rms_pct']:8.2f} {r['max_pct']:8.2f}")
    return "\n".join(out)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fit-tire", help="fit the ECU's brush tire to the plant's tire on a "
                                        "virtual test rig")
    p.add_argument("--vehicle", default="default", help="default | paper | PATH to a preset")
    p.add_argument("--calibration", help="calibration to write (with --write): default | paper "
                                         "| PATH (default: the vehicle's name)")
    p.add_argument("--mu", type=ranged(MU), default=1.0,
                   help=f"rig road friction, in {MU} (default 1)")
    p.add_argument("--write", action="store_true", help="write the fit into the calibration")


def _target(args: argparse.Namespace) -> Path | None:
    """The calibration file ``--write`` writes, checked before the fit runs (loads, has
    the keys the fit sets, may be written), or None without ``--write``."""
    if not args.write:
        if args.calibration is not None:
            fail("sil fit-tire", "--calibration names the file --write writes; add --write")
        return None
    cal = args.calibration or (args.vehicle if args.vehicle in ("default", "paper") else None)
    if cal is None:
        fail("sil fit-tire", "--write with a vehicle file needs --calibration")
    path = calibration_path(cal)
    if not path.is_file():
        fail("sil fit-tire", f"--calibration: no calibration file {path}")
    try:
        ecu.calibration.Calibration.load(str(path))
    except ValueError as exc:
        fail("sil fit-tire", f"--calibration: {exc}")
    if not os.access(path, os.W_OK):
        fail("sil fit-tire", f"--calibration {path}: cannot write")
    return path


def cmd_fit_tire(args: argparse.Namespace) -> int:
    try:
        car = VehicleParams.load(args.vehicle)
    except ValueError as exc:  # PresetError, SensorConfigError: one line naming file and key
        fail("sil fit-tire", f"--vehicle: {exc}")
    path = _target(args)
    fit = fit_brush(car, args.mu)
    print(format_report(car, fit))
    if path is not None:
        try:
            write_calibration(path, fit.values())
        except (OSError, ValueError) as exc:
            fail("sil fit-tire", f"--calibration: {exc}")
        print(f"written to {path}")
    return 0
