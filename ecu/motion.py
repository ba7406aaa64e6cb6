"""Upper layer, paper section III.B: total force/moment demand [sum Fx, sum Fy, sum Mz].

Sign conventions (ISO 8855: x forward, y left, z up, yaw CCW positive):
- e_y = (p - p_ref) . n_left: positive when the car is LEFT of the path.
- e_psi = wrap(psi - psi_ref): positive when the car points left of the path tangent.
  The paper's heading error is e_phi = phi_ref - phi = -e_psi (eq. 13); it is what the
  diagnostics report. Lateral-error rate: de_y/dt = v_x sin(e_psi) + v_y cos(e_psi)
  (eq. 14 for small angles, with the signs of this frame).
- e_vx = v_xref - v_x (eq. 12); e_w = w - w_ref (eq. 15), w_ref = v_xref kappa / cos(e_phi),
  plus an optional heading term heading_kp * e_phi (0 gives eq. 15 verbatim) that makes the
  otherwise neutral heading (crab angle) converge.

Control laws:
- Speed PI:  Fx = m dv_ref/dt - m w v_y + m g f + 1/2 rho CdA v_x^2 + kp e_vx + ki int(e_vx).
- Yaw PI:    Mz = I_z dw_ref/dt - kp e_w - ki int(e_w).
- Sliding mode on the lateral error (path): sigma = de_y/dt + lambda e_y,
             Fy = m v_x w_path - m lambda de_y/dt - K sat(sigma / Phi), w_path = s_dot kappa;
  and on the sideslip velocity (yaw-rate profile, zero-sideslip demand): sigma = v_y,
             Fy = m v_x w_ref - m lambda v_y - K sat(v_y / Phi).
Anti-windup: each demand saturates at what four tires can give (mu m g for Fx and Fy,
mu m g times the largest wheel lever arm for Mz); an integrator is frozen while its
demand is saturated, or the allocation fell short of it, in the direction the error pushes
(conditional integration), and its contribution is clamped to the saturation level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ecu.calibration import G_MPS2, Calibration
from ecu.numeric import V_MIN_MPS
from ecu.reference import PathReference, Reference, YawRateReference

from ._motion_kernel import path_demand, project_path

_COS_MIN = 0.5  # cos(e_phi) floor in eq. (15): |e_phi| beyond 60 deg is not tracked faster


def resistance_n(cal: Calibration, vx: float) -> float:
    """Rolling resistance plus aerodynamic drag of eq. (1), opposing the motion."""
    roll = cal.mass_kg * G_MPS2 * cal.rolling_resistance
    roll = roll if vx > 0.0 else (-roll if vx < 0.0 else 0.0)
    return roll + 0.5 * cal.air_density_kg_m3 * cal.drag_area_m2 * vx * abs(vx)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _sat(x: float) -> float:
    return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)


class _Table:
    """Piecewise-linear table over an increasing axis with a cached segment index.

    Lookups near the previous one cost O(1): the index walks from the last segment.
    Outside the axis values are held (slope 0), as ecu.reference documents.
    """

    def __init__(self, axis: np.ndarray, columns: list[np.ndarray]) -> None:
        self.axis = [float(v) for v in axis]
        self.cols = [[float(v) for v in c] for c in columns]
        self.i = 0

    def locate(self, u: float) -> tuple[int, float, bool]:
        """Segment index, fraction in it, and whether u is inside the axis."""
        ax = self.axis
        n = len(ax)
        i = self.i
        while i < n - 2 and u > ax[i + 1]:
            i += 1
        while i > 0 and u < ax[i]:
            i -= 1
        self.i = i
        span = ax[i + 1] - ax[i]
        w = (u - ax[i]) / span
        inside = 0.0 <= w <= 1.0
        return i, (0.0 if w < 0.0 else (1.0 if w > 1.0 else w)), inside

    def value_slope(self, k: int, i: int, w: float, inside: bool) -> tuple[float, float]:
        c = self.cols[k]
        v = c[i] + w * (c[i + 1] - c[i])
        slope = (c[i + 1] - c[i]) / (self.axis[i + 1] - self.axis[i]) if inside else 0.0
        return v, slope


@dataclass
class PathPoint:
    """The projection of the car on a path: arc length and the reference there."""

    s_m: float
    e_y_m: float
    heading_rad: float
    curvature_1pm: float
    dcurvature_ds: float
    speed_mps: float
    dspeed_ds: float


def smoothed_curvature(
    s_m: np.ndarray, curvature_1pm: np.ndarray, speed_mps: np.ndarray, window_s: float,
    passes: int = 1,
) -> np.ndarray:
    """Centred moving average of the curvature over the arc length driven in ``window_s``,
    applied ``passes`` times.

    kappa_s(s) = (1/W) int_{s-W/2}^{s+W/2} kappa ds', W = v_ref(s) window_s, the window cut
    at the path's ends (the reference is held outside). A path made of clothoids has a
    continuous curvature but a curvature RATE that steps at every joint; the yaw-moment
    feed-forward I_z v dkappa/ds of eq. (15) then steps too (about 2 kN m in one period on
    the DLC at 80 km/h), which the wheel torques can only follow as a jump. The average
    turns each step of dkappa/ds into a ramp over ``window_s`` (kappa becomes C1) without
    lag, as the window is centred; the path itself (position, heading) is unchanged.
    Each further pass raises the curvature's smoothness by one order (two passes: a
    triangular kernel, C2 curvature, so the curvature rate has no kinks either); the
    kernel's variance is ``passes`` times one window's, W^2 / 12.
    """
    s = np.asarray(s_m, dtype=float)
    k = np.asarray(curvature_1pm, dtype=float)
    if window_s <= 0.0 or s.size < 3:
        return k.copy()
    if passes < 1:
        raise ValueError("passes must be at least 1")
    for _ in range(passes - 1):
        k = smoothed_curvature(s, k, speed_mps, window_s)
    # cumulative integral of the piecewise-linear curvature (exact at the nodes)
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * np.diff(s))))
    half = 0.5 * np.maximum(np.asarray(speed_mps, dtype=float), 0.0) * window_s
    lo = np.maximum(s - half, s[0])
    hi = np.minimum(s + half, s[-1])
    width = hi - lo
    out = k.copy()
    ok = width > 1e-9
    out[ok] = (np.interp(hi[ok], s, cum) - np.interp(lo[ok], s, cum)) / width[ok]
    return out


def curvature_rate(s_m: np.ndarray, curvature_1pm: np.ndarray) -> np.ndarray:
    """dkappa/ds at the samples (second-order differences, one-sided at the ends).

    The tracker interpolates this column linearly instead of taking the slope of the
    linearly interpolated curvature: that slope is constant over each sample interval
    (0.1 m) and steps at every sample, and read every 0.22 m (80 km/h, 10 ms) it is a
    sawtooth in the reading's position inside the interval, a step of the yaw-moment
    feed-forward I_z v^2 dkappa/ds about once per metre. Interpolated, the rate is
    continuous in s, and exact wherever the curvature is a quadratic.
    """
    s = np.asarray(s_m, dtype=float)
    k = np.asarray(curvature_1pm, dtype=float)
    if s.size < 3:
        return np.full_like(k, (k[-1] - k[0]) / (s[-1] - s[0]) if s.size == 2 else 0.0)
    return np.gradient(k, s, edge_order=2)


class PathTracker:
    """Projects (x, y) on a PathReference polyline, searching locally from the last s."""

    WINDOW_BACK = 3
    WINDOW_AHEAD = 12

    def __init__(self, ref: PathReference, smoothing_s: float = 0.0,
                 smoothing_passes: int = 1) -> None:
        self.ref = ref
        self.x = [float(v) for v in ref.x_m]
        self.y = [float(v) for v in ref.y_m]
        self.s = [float(v) for v in ref.s_m]
        # per-segment direction and squared length, computed once (the search's hot loop)
        self._dx = [self.x[i + 1] - self.x[i] for i in range(len(self.x) - 1)]
        self._dy = [self.y[i + 1] - self.y[i] for i in range(len(self.y) - 1)]
        self._ll = [dx * dx + dy * dy for dx, dy in zip(self._dx, self._dy, strict=True)]
        self._x0, self._y0 = np.asarray(self.x[:-1]), np.asarray(self.y[:-1])
        self._dx_a, self._dy_a, self._ll_a = (np.asarray(v) for v in (self._dx, self._dy, self._ll))
        heading = np.unwrap(np.asarray(ref.heading_rad, dtype=float))
        kappa = smoothed_curvature(ref.s_m, ref.curvature_1pm, ref.speed_mps, smoothing_s,
                                   smoothing_passes)
        # columns: heading, curvature, speed, curvature rate (see curvature_rate)
        self.table = _Table(ref.s_m, [heading, kappa, ref.speed_mps,
                                      curvature_rate(ref.s_m, kappa)])
        # the same data as float64 arrays for the compiled projection (project_path)
        self._x_all, self._y_all, self._s_all = (np.array(v, dtype=float)
                                                 for v in (self.x, self.y, self.s))
        self._seg_len = np.array([math.hypot(dx, dy) for dx, dy in
                                  zip(self._dx, self._dy, strict=True)], dtype=float)
        self._axis = np.array(self.table.axis, dtype=float)
        self._cols = np.array(self.table.cols, dtype=float)
        self._state = np.zeros(2, dtype=np.int64)
        self._out = np.zeros(7)
        self.seg = 0
        self.first = True

    def _project(self, px: float, py: float, lo: int, hi: int) -> tuple[int, float, float]:
        """Best segment in [lo, hi): index, clamped fraction, squared distance."""
        x, y, sdx, sdy, sll = self.x, self.y, self._dx, self._dy, self._ll
        last = len(x) - 2
        best_i, best_w, best_d2 = lo, 0.0, math.inf
        for i in range(lo, hi):
            dx, dy, ll = sdx[i], sdy[i], sll[i]
            rx, ry = px - x[i], py - y[i]
            w = (rx * dx + ry * dy) / ll if ll > 0.0 else 0.0
            # the first and last segments extend beyond the ends (held reference)
            if w < 0.0 and i > 0:
                w = 0.0
            elif w > 1.0 and i < last:
                w = 1.0
            ex, ey = rx - w * dx, ry - w * dy
            d2 = ex * ex + ey * ey
            if d2 < best_d2:
                best_i, best_w, best_d2 = i, w, d2
        return best_i, best_w, best_d2

    def _nearest_segment(self, px: float, py: float) -> int:
        x0, y0 = self._x0, self._y0
        dx, dy, ll = self._dx_a, self._dy_a, self._ll_a
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(ll > 0.0, ((px - x0) * dx + (py - y0) * dy) / ll, 0.0)
        w = np.clip(w, 0.0, 1.0)
        d2 = (px - x0 - w * dx) ** 2 + (py - y0 - w * dy) ** 2
        return int(np.argmin(d2))

    def _window(self, px: float, py: float) -> tuple[int, int]:
        """Segments to search: around the last one, or globally on the first call."""
        nseg = len(self.x) - 1
        if self.first:
            # Global search, vectorised (a Python loop over a long path costs milliseconds
            # in the first cycle after a restart); then the exact scalar projection around it.
            k = self._nearest_segment(px, py)
            self.first = False
            return max(0, k - 1), min(nseg, k + 2)
        return max(0, self.seg - self.WINDOW_BACK), min(nseg, self.seg + self.WINDOW_AHEAD)

    def project(self, px: float, py: float) -> PathPoint:
        """Reference at the car's projection on the path (global search on the first call);
        compiled (``project_path``), the same result as ``project_reference``."""
        return PathPoint(*self.project_fields(px, py).tolist())

    def project_fields(self, px: float, py: float) -> np.ndarray:
        """``project``'s PathPoint fields in order, as the tracker's (7,) work array."""
        px, py = float(px), float(py)
        lo, hi = self._window(px, py)
        st = self._state
        st[1] = self.table.i
        project_path(self._x_all, self._y_all, self._s_all, self._dx_a, self._dy_a,
                     self._ll_a, self._seg_len, self._axis, self._cols, st, px, py, lo, hi,
                     self._out)
        self.seg = int(st[0])
        self.table.i = int(st[1])
        return self._out

    def project_reference(self, px: float, py: float) -> PathPoint:
        """``project`` in plain Python (readable; the compiled kernel's oracle)."""
        lo, hi = self._window(px, py)
        i, w, _ = self._project(px, py, lo, hi)
        self.seg = i
        x, y, s = self.x, self.y, self.s
        dx, dy = x[i + 1] - x[i], y[i + 1] - y[i]
        seg_len = math.hypot(dx, dy)
        s_here = s[i] + w * (s[i + 1] - s[i])
        # lateral error against the segment's left normal
        e_y = (-(px - x[i]) * dy + (py - y[i]) * dx) / seg_len if seg_len > 0.0 else 0.0
        t = self.table
        j, wj, inside = t.locate(s_here)
        heading, _ = t.value_slope(0, j, wj, inside)
        kappa, _ = t.value_slope(1, j, wj, inside)
        dkappa = t.value_slope(3, j, wj, inside)[0] if inside else 0.0
        speed, dspeed = t.value_slope(2, j, wj, inside)
        return PathPoint(s_here, e_y, heading, kappa, dkappa, speed, dspeed)

    def reset(self) -> None:
        self.seg = 0
        self.first = True
        self.table.i = 0


@dataclass
class MotionOutput:
    """The demand and the tracking errors behind it."""

    fx_n: float
    fy_n: float
    mz_nm: float
    e_y_m: float
    e_phi_rad: float  # paper sign: phi_ref - phi
    e_vx_mps: float
    yaw_rate_ref_rad_s: float
    s_m: float


class MotionController:
    """Speed PI, yaw-rate PI and lateral sliding-mode control (eqs. 12-15)."""

    def __init__(self, cal: Calibration) -> None:
        self.cal = cal
        m = cal.mass_kg
        self.m = m
        self.fx_max = cal.mu_nominal * m * G_MPS2
        self.fy_max = self.fx_max
        lever = max(math.hypot(cal.a_m, 0.5 * cal.track_m), math.hypot(cal.b_m, 0.5 * cal.track_m))
        self.mz_max = self.fx_max * lever
        self._tracker: PathTracker | None = None
        self._tracked: Reference | None = None
        self._yaw_table: _Table | None = None
        self._params = np.array([
            m, cal.period_s, V_MIN_MPS, _COS_MIN, cal.heading_kp, cal.smc_lambda, cal.smc_gain,
            cal.smc_boundary, cal.mass_kg * G_MPS2 * cal.rolling_resistance,
            0.5 * cal.air_density_kg_m3 * cal.drag_area_m2, cal.speed_kp, cal.speed_ki,
            self.fx_max, cal.yaw_inertia_kgm2, cal.yaw_kp, cal.yaw_ki, self.mz_max, self.fy_max,
        ], dtype=float)
        self._integ = np.zeros(2)
        self._prev = np.zeros(6)
        self._demand = np.zeros(8)
        self.reset()

    def reset(self) -> None:
        """Integrators and search state back to zero. The lookup tables built from the
        reference are kept (rebuilding them costs milliseconds in the first cycle)."""
        self.int_speed = 0.0
        self.int_yaw = 0.0
        if self._tracker is not None:
            self._tracker.reset()
        if self._yaw_table is not None:
            self._yaw_table.i = 0

    def _path(self, ref: PathReference) -> PathTracker:
        if self._tracked is not ref:
            self._tracker = PathTracker(ref, self.cal.reference_smoothing_s,
                                        self.cal.reference_smoothing_passes)
            self._tracked = ref
        assert self._tracker is not None
        return self._tracker

    def _yaw(self, ref: YawRateReference) -> _Table:
        if self._tracked is not ref or self._yaw_table is None:
            self._yaw_table = _Table(ref.t_s, [ref.yaw_rate_rad_s, ref.speed_mps])
            self._tracked = ref
        return self._yaw_table

    def step(
        self,
        reference: Reference,
        t_s: float,
        x_m: float,
        y_m: float,
        heading_rad: float,
        vx: float,
        vy: float,
        yaw_rate: float,
        mu: float,
        achieved: tuple[float, float, float] | None = None,
        last_demand: tuple[float, float, float] | None = None,
    ) -> MotionOutput:
        """One control period. achieved/last_demand: M f of the previous allocation and the
        demand it was asked for, used to freeze integrators the tires could not follow.

        A path is followed by the compiled laws (``path_demand``, the same arithmetic as
        ``step_reference``); a yaw-rate profile by ``step_reference`` itself."""
        if not isinstance(reference, PathReference):
            return self.step_reference(reference, t_s, x_m, y_m, heading_rad, vx, vy,
                                       yaw_rate, mu, achieved, last_demand)
        point = self._path(reference).project_fields(x_m, y_m)
        integ = self._integ
        integ[0] = self.int_speed
        integ[1] = self.int_yaw
        prev = self._prev
        has_prev = False
        if achieved is not None and last_demand is not None:
            has_prev = True
            prev[0], prev[1], prev[2] = achieved
            prev[3], prev[4], prev[5] = last_demand
        out = self._demand
        path_demand(point, float(heading_rad), float(vx), float(vy), float(yaw_rate),
                    float(mu), self._params, integ, prev, has_prev, out)
        self.int_speed = float(integ[0])
        self.int_yaw = float(integ[1])
        return MotionOutput(*out.tolist())

    def step_reference(
        self,
        reference: Reference,
        t_s: float,
        x_m: float,
        y_m: float,
        heading_rad: float,
        vx: float,
        vy: float,
        yaw_rate: float,
        mu: float,
        achieved: tuple[float, float, float] | None = None,
        last_demand: tuple[float, float, float] | None = None,
    ) -> MotionOutput:
        """``step`` in plain Python (readable; the compiled path laws' oracle)."""
        cal, m = self.cal, self.m
        dt = cal.period_s
        v = vx if vx > V_MIN_MPS else V_MIN_MPS
        if isinstance(reference, PathReference):
            p = self._path(reference).project(x_m, y_m)
            e_psi = _wrap(heading_rad - p.heading_rad)
            e_phi = -e_psi
            c = math.cos(e_phi)
            c = c if c > _COS_MIN else _COS_MIN
            v_ref = p.speed_mps
            dv_ref = p.dspeed_ds * v
            w_ref = v_ref * p.curvature_1pm / c + cal.heading_kp * e_phi
            dw_ref = v_ref * p.dcurvature_ds * v / c + p.dspeed_ds * v * p.curvature_1pm / c
            s_dot = vx * math.cos(e_psi) - vy * math.sin(e_psi)
            w_path = s_dot * p.curvature_1pm
            e_y = p.e_y_m
            de_y = vx * math.sin(e_psi) + vy * math.cos(e_psi)
            sigma = de_y + cal.smc_lambda * e_y
            fy = m * v * w_path - m * cal.smc_lambda * de_y
            s_m = p.s_m
        else:
            tab = self._yaw(reference)
            i, w, inside = tab.locate(t_s)
            w_ref, dw_ref = tab.value_slope(0, i, w, inside)
            v_ref, dv_ref = tab.value_slope(1, i, w, inside)
            e_y, e_phi, s_m = 0.0, 0.0, 0.0
            sigma = vy
            fy = m * v * w_ref - m * cal.smc_lambda * vy
        fy -= cal.smc_gain * _sat(sigma / cal.smc_boundary)

        # speed PI with resistance feed-forward
        e_vx = v_ref - vx
        fx_ff = m * dv_ref - m * yaw_rate * vy + resistance_n(cal, vx)
        fx_lim = mu * self.fx_max
        self.int_speed = self._integrate(
            self.int_speed, e_vx, fx_ff + cal.speed_kp * e_vx, cal.speed_ki, fx_lim, dt, 0,
            achieved, last_demand,
        )
        fx = fx_ff + cal.speed_kp * e_vx + cal.speed_ki * self.int_speed

        # yaw-rate PI (eq. 15) with inertia feed-forward; Mz = ... - ki int(e_w)
        e_w = yaw_rate - w_ref
        mz_ff = cal.yaw_inertia_kgm2 * dw_ref
        mz_lim = mu * self.mz_max
        self.int_yaw = self._integrate(
            self.int_yaw, -e_w, mz_ff - cal.yaw_kp * e_w, cal.yaw_ki, mz_lim, dt, 2,
            achieved, last_demand,
        )
        mz = mz_ff - cal.yaw_kp * e_w + cal.yaw_ki * self.int_yaw

        fy_lim = mu * self.fy_max
        return MotionOutput(
            fx_n=min(max(fx, -fx_lim), fx_lim),
            fy_n=min(max(fy, -fy_lim), fy_lim),
            mz_nm=min(max(mz, -mz_lim), mz_lim),
            e_y_m=e_y,
            e_phi_rad=e_phi,
            e_vx_mps=e_vx,
            yaw_rate_ref_rad_s=w_ref,
            s_m=s_m,
        )

    @staticmethod
    def _integrate(
        state: float,
        err: float,
        pre: float,
        ki: float,
        limit: float,
        dt: float,
        axis: int,
        achieved: tuple[float, float, float] | None,
        last_demand: tuple[float, float, float] | None,
    ) -> float:
        """Conditional integration of `err` (whose integral enters the output with +ki).

        pre is the output without the integral term. The integral is frozen when the
        output is already saturated in the direction err pushes, or when the allocation
        last delivered less than demanded in that direction; its contribution is
        clamped to +-limit.
        """
        if ki <= 0.0:
            return 0.0
        out = pre + ki * state
        push = err * dt
        if (out >= limit and push > 0.0) or (out <= -limit and push < 0.0):
            push = 0.0
        elif achieved is not None and last_demand is not None:
            short = last_demand[axis] - achieved[axis]
            tol = 0.02 * limit
            if (short > tol and push > 0.0) or (short < -tol and push < 0.0):
                push = 0.0
        new = state + push
        cap = limit / ki
        return min(max(new, -cap), cap)
