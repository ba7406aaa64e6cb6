"""The ECU control core: sensors + reference in, limited actuator commands + diagnostics out.

One call of :meth:`Controller.step` is one 10 ms period, in the order of the paper's Fig. 4:
input sanitising -> signal conditioning (ecu.estimation) -> vertical-load estimation (III.A)
-> motion control (III.B) ->
allocation (III.C-D, ecu.allocation) -> actuator control (III.E) -> limiter (ecu.safety).
Pure code, no I/O; the controller keeps its own time as cycle x period.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from dbc.codec import sensor_specs
from dbc.types import Commands, Sensors
from ecu.actuation import STATUS_ALPHA_ZEROED, STATUS_NONFINITE_COMMAND, Actuation
from ecu.allocation import Allocator, effectiveness_matrix
from ecu.allocation.constraints import ConstraintInputs
from ecu.calibration import Calibration
from ecu.estimation import SignalConditioner, WheelSpeedObserver
from ecu.loads import estimate_loads, static_loads
from ecu.motion import MotionController, resistance_n
from ecu.numeric import all_finite
from ecu.options import Options
from ecu.reference import Reference
from ecu.safety.limiter import Limiter

from ._step_kernel import lowpass_step, moving_mean, sanitise_arrays, wheel_inputs

# Plausibility windows for the sanitiser: a value outside (or non-finite) is replaced by the
# last good one and reported. Wide enough never to clip a real manoeuvre.
_SCALAR_RANGES: tuple[tuple[str, float], ...] = (
    ("ax_mps2", 50.0),
    ("ay_mps2", 50.0),
    ("az_mps2", 50.0),
    ("yaw_rate_rad_s", 10.0),
    ("roll_rate_rad_s", 10.0),
    ("pitch_rate_rad_s", 10.0),
    ("roll_rad", 0.5),
    ("pitch_rad", 0.5),
    ("heading_rad", 1.0e4),
    ("vx_mps", 100.0),
    ("vy_mps", 50.0),
    ("x_m", 1.0e7),
    ("y_m", 1.0e7),
)
_ARRAY_RANGES: tuple[tuple[str, float, float], ...] = (
    ("wheel_speed_rad_s", -500.0, 500.0),
    ("steer_rad", -1.0, 1.0),
    ("susp_travel_m", -0.5, 0.5),
    ("torque_nm", -5000.0, 5000.0),
    ("wheel_load_n", 0.0, 5.0e4),
)

_ARRAY_NAMES = tuple(name for name, _, _ in _ARRAY_RANGES)
_ARRAY_FIELDS = frozenset(_ARRAY_NAMES)
_F64 = np.dtype(np.float64)


def _is_c4(a: object) -> bool:
    """A contiguous float64 (4,) array: what the compiled helpers take as they are."""
    return (type(a) is np.ndarray and a.shape == (4,) and a.dtype == _F64
            and a.flags.c_contiguous)


@dataclass
class Diagnostics:
    """What one step computed, for logs, the status frame and the study."""

    cycle: int
    time_s: float
    demand: np.ndarray  # (3,) [sum Fx N, sum Fy N, sum Mz Nm] from the upper layer
    achieved: np.ndarray  # (3,) M f_alloc: what the allocation delivers of the demand
    f_alloc: np.ndarray  # (8,) [fx_fl, fy_fl, ...] wheel-frame tire forces, N
    fz_hat: np.ndarray  # (4,) estimated wheel loads, N
    polygons: np.ndarray | None  # (4, K, 2) constraint polygons in N, or None
    solver_status: int
    solver_iterations: int
    fallback: str
    e_y_m: float
    e_phi_rad: float
    e_vx_mps: float
    yaw_rate_ref_rad_s: float
    s_m: float
    steer_target_rad: np.ndarray  # (4,) road-wheel targets of eq. (35)
    slip_angle_rad: np.ndarray  # (4,) from the inverse tire table
    sensor_faults: tuple[str, ...]  # sensor fields replaced by their last good value
    timing_us: dict[str, float] = field(default_factory=dict)
    errors: tuple[str, ...] = ()


@dataclass
class ControllerOutput:
    """Commands (already through the limiter) and the step's diagnostics."""

    commands: Commands
    diagnostics: Diagnostics


class _Sanitiser:
    """Holds the last good value of every sensor field; replaces non-finite/implausible ones."""

    def __init__(self, cal: Calibration) -> None:
        self.cal = cal
        self._bounds = np.array([[lo, hi] for _, lo, hi in _ARRAY_RANGES])
        self.reset()

    def reset(self) -> None:
        self.good = Sensors(wheel_load_n=static_loads(self.cal))

    def apply(self, s: Sensors) -> tuple[Sensors, tuple[str, ...]]:
        """The held frame with every plausible value of s taken over, and the fields that
        were not (same result as ``apply_reference``; the wheel arrays by one kernel)."""
        sd = getattr(s, "__dict__", None)
        if sd is None:
            return self.apply_reference(s)
        good = self.good
        gd = good.__dict__
        faults: list[str] = []
        for name, lim in _SCALAR_RANGES:
            v = sd[name] if name in sd else getattr(s, name)
            if type(v) is not float:
                try:
                    v = float(v)
                except (TypeError, ValueError):
                    v = math.nan
            if -lim <= v <= lim:  # False for NaN
                gd[name] = v
            else:
                faults.append(name)
        a0, a1, a2, a3, a4 = [sd.get(name) for name in _ARRAY_NAMES]
        if _is_c4(a0) and _is_c4(a1) and _is_c4(a2) and _is_c4(a3) and _is_c4(a4):
            b0, b1, b2, b3, b4 = [gd[name] for name in _ARRAY_NAMES]
            mask = sanitise_arrays(a0, a1, a2, a3, a4, b0, b1, b2, b3, b4, self._bounds)
            if mask:
                faults.extend(n for k, n in enumerate(_ARRAY_NAMES) if mask >> k & 1)
        else:
            self._arrays_reference(s, faults)
        return good, tuple(faults)

    def apply_reference(self, s: Sensors) -> tuple[Sensors, tuple[str, ...]]:
        """``apply`` field by field in plain Python and numpy (readable; the oracle)."""
        good = self.good
        faults: list[str] = []
        for name, lim in _SCALAR_RANGES:
            v = getattr(s, name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                fv = math.nan
            if -lim <= fv <= lim:  # False for NaN
                setattr(good, name, fv)
            else:
                faults.append(name)
        self._arrays_reference(s, faults)
        return good, tuple(faults)

    def _arrays_reference(self, s: Sensors, faults: list[str]) -> None:
        good = self.good
        for name, lo, hi in _ARRAY_RANGES:
            arr = getattr(s, name)
            try:
                a = np.asarray(arr, dtype=float)
            except (TypeError, ValueError):
                faults.append(name)
                continue
            if a.shape != (4,):
                faults.append(name)
                continue
            dst = getattr(good, name)
            ok = (a >= lo) & (a <= hi)  # False for NaN
            dst[ok] = a[ok]
            if not ok.all():
                faults.append(name)


def slow_sensor_fields() -> dict[str, int]:
    """Sensor array fields carried by messages slower than the control period: field ->
    the message's cycle in control periods (from the DBC's GenMsgCycleTime)."""
    out: dict[str, int] = {}
    for spec in sensor_specs():
        if spec.period_ticks > 1:
            for sig in spec.signals:
                if sig.field in _ARRAY_FIELDS:
                    out[sig.field] = max(out.get(sig.field, 1), spec.period_ticks)
    return out


class _SlowSignals:
    """Moving average over one message cycle of the fields sent slower than every period.

    A 20 ms message read every 10 ms is a staircase: its value steps every second period,
    a period-2 component that the loads, the bump-steer feed-forward and through them
    the eq. (24) compensation (gain 20 at the Nyquist frequency) turn into command
    chatter. The mean of the last n held samples (n = the cycle in periods) has a zero at
    that frequency and makes the staircase a ramp (linear interpolation between the
    message's samples), at (n - 1)/2 periods of delay: 5 ms for the 20 ms messages.
    """

    def __init__(self, fields: dict[str, int]) -> None:
        self.fields = fields
        self.reset()

    def reset(self) -> None:
        self._hist = {name: np.zeros((n, 4)) for name, n in self.fields.items()}
        self._count = dict.fromkeys(self.fields, 0)

    def apply(self, s: Sensors) -> Sensors:
        """A shallow copy of s with each slow field replaced by its moving mean (a new
        array; same result as ``apply_reference``)."""
        if not self.fields:
            return s
        out = object.__new__(type(s))
        out.__dict__.update(s.__dict__)
        hist, count = self._hist, self._count
        for name in self.fields:
            x = getattr(s, name)
            if not _is_c4(x):
                x = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(4))
            mean = np.empty(4)
            count[name] = moving_mean(hist[name], count[name], x, mean)
            setattr(out, name, mean)
        return out

    @staticmethod
    def mean_reference(history: list[np.ndarray]) -> np.ndarray:
        """The moving mean of the held samples (oldest first), in numpy: the kernel's oracle."""
        return sum(history[1:], history[0]) / len(history)


class _LowPass:
    """First-order low-pass of a (4,) signal sampled every period (exact discretisation).

    Used on the wheel-load estimate: a load estimated from accelerations (or measured by
    transducers) answers the allocation of the previous period within that period, so
    with saturated tires (bounds that scale with the load) the allocation and the load
    estimate can form a loop that oscillates at the Nyquist frequency. tau = 0: no filter.
    """

    def __init__(self, tau_s: float, period_s: float) -> None:
        self.beta = 1.0 - math.exp(-period_s / tau_s) if tau_s > 0.0 else 1.0
        if self.beta < 1.0:
            # load the compiled step now: its first use is the second period, where loading
            # it from the cache cost a 5-7 ms step
            lowpass_step(np.zeros(4), np.zeros(4), self.beta)
        self.reset()

    def reset(self) -> None:
        self.y: np.ndarray | None = None

    def apply(self, x: np.ndarray) -> np.ndarray:
        """The filtered signal, a new array (y + beta (x - y) by the compiled step)."""
        if self.y is None or self.beta >= 1.0:
            self.y = np.array(x, dtype=float)
        elif _is_c4(x):
            self.y = lowpass_step(self.y, x, self.beta)
        else:
            self.y = self.y + self.beta * (x - self.y)
        return self.y


class Controller:
    """Hierarchical tire-force allocation controller (paper section III), one step per period."""

    def __init__(self, cal: Calibration, opts: Options | None = None) -> None:
        self.cal = cal
        self.opts = opts or Options()
        self.motion = MotionController(cal)
        self.allocator = Allocator(
            objective=self.opts.objective, constraint=self.opts.constraint, cal=cal
        )
        self.actuation = Actuation(
            cal, steering=self.opts.steering, compensate_dynamics=self.opts.compensates
        )
        self.limiter = Limiter()
        self._sanitiser = _Sanitiser(cal)
        self._conditioner = SignalConditioner(cal)
        self._slow = _SlowSignals(slow_sensor_fields())
        self._load_filter = _LowPass(cal.load_filter_s, cal.period_s)
        self._wheel_obs = WheelSpeedObserver(cal.alloc_afv_wheel_speed_tau_s, cal.period_s)
        self._ci = ConstraintInputs(period_s=cal.period_s)
        self._bump = np.asarray(cal.bump_steer_rad_per_m, dtype=float)
        self._iw_over_r = cal.wheel_inertia_kgm2 / cal.wheel_radius_m
        self._inv_r = 1.0 / cal.wheel_radius_m
        self._M = np.zeros((3, 8))
        self._steer_now = np.zeros(4)
        self._steer_window = np.zeros(4)
        self._fx_now = np.zeros(4)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: time zero, integrators and memories cleared."""
        self.cycle = 0
        self.motion.reset()
        self.actuation.reset()
        self.limiter.reset()
        self._sanitiser.reset()
        self._conditioner.reset()
        self._slow.reset()
        self._load_filter.reset()
        self._wheel_obs.reset()
        self._f_prev = np.zeros(8)
        self._achieved: tuple[float, float, float] | None = None
        self._last_demand: tuple[float, float, float] | None = None
        self._last_cmd = Commands()

    def _afv_wheel_speed(self, encoder: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """The wheel speed the AFV's slip window starts from: the encoder (observer time
        constant 0) or the wheel-dynamics observer's estimate, with the wheel's angular
        acceleration (T - r Fx_hat) / I_w from the measured torque and this period's
        tire-force estimate."""
        obs = self._wheel_obs
        if obs.gain >= 1.0:
            return encoder
        cal = self.cal
        rate = (torque - cal.wheel_radius_m * self._fx_now) / cal.wheel_inertia_kgm2
        return np.array(obs(encoder.tolist(), rate.tolist()))

    def step(self, sensors: Sensors, reference: Reference) -> ControllerOutput:
        """One control period: sanitise, estimate loads, demand, allocate, actuate, limit."""
        clock = time.perf_counter
        cal, opts = self.cal, self.opts
        t0 = clock()
        t_s = self.cycle * cal.period_s
        s, faults = self._sanitiser.apply(sensors)
        s = self._conditioner.apply(s)
        s = self._slow.apply(s)
        errors: list[str] = []
        t1 = clock()

        fz_hat = self._load_filter.apply(estimate_loads(opts.load, cal, s))
        mu = cal.mu_nominal
        t2 = clock()

        mo = self.motion.step(
            reference, t_s, s.x_m, s.y_m, s.heading_rad, s.vx_mps, s.vy_mps, s.yaw_rate_rad_s, mu,
            self._achieved, self._last_demand,
        )
        demand = np.array([mo.fx_n, mo.fy_n, mo.mz_nm])
        t3 = clock()

        # road-wheel angle as the ECU knows it: with "ff" it adds the predicted bump steer
        # (s.steer_rad + bump * s.susp_travel_m). And the tire's longitudinal force now, for
        # the wheel dynamics of the AFV slip window: quasi-static from the measured torque
        # (the wheel spinning up with the car), (torque - I_w / r a_x) / r, not the last
        # allocation, which a lagging or rate-limited actuator has not delivered (with it
        # the window jumped by the undelivered part and the allocation with it, every other
        # period). The sanitised arrays are contiguous float64 (4,), as the kernel takes them.
        # The steering window's actuator angle (ecu.actuation.Actuation.window_steer_rad)
        # goes to the AFV in road-wheel terms like steer_now: steer_now + (window - steer).
        last_out = self.limiter.output  # the limiter's current references (one read a step)
        window = self.actuation.window_steer_rad(s.steer_rad, last_out)
        if not _is_c4(window):
            window = np.ascontiguousarray(np.asarray(window, dtype=float).reshape(4))
        steer_now = self._steer_now
        wheel_inputs(s.steer_rad, self._bump, s.susp_travel_m, s.torque_nm, s.ax_mps2,
                     self._iw_over_r, self._inv_r, opts.steering == "ff", window, steer_now,
                     self._steer_window, self._fx_now)
        ci = self._ci
        ci.torque_nm = s.torque_nm
        ci.steer_rad = self._steer_window
        ci.wheel_speed_rad_s = self._afv_wheel_speed(s.wheel_speed_rad_s, s.torque_nm)
        ci.vx_mps, ci.vy_mps, ci.yaw_rate_rad_s = s.vx_mps, s.vy_mps, s.yaw_rate_rad_s
        ci.fx_prev_n = self._fx_now
        ci.fz_hat = fz_hat
        ci.mu = mu
        res = self.allocator.solve(demand, steer_now, fz_hat, mu, self._f_prev, ci)
        f = np.asarray(res.f, dtype=float)
        if f.shape == (8,) and all_finite(f.tolist()):
            # the allocator already formed M f with M of eq. (7) at these (finite, sanitised)
            # road-wheel angles: reuse it instead of building M a second time
            achieved = np.asarray(res.achieved, dtype=float)
        else:
            errors.append("allocation returned non-finite forces; previous allocation held")
            f = self._f_prev.copy()
            M = effectiveness_matrix(steer_now, cal.a_m, cal.b_m, cal.track_m, out=self._M)
            achieved = M @ f
        t4 = clock()

        a_plan = (float(achieved[0]) - resistance_n(cal, s.vx_mps)) / cal.mass_kg
        act = self.actuation
        tq_cmd, st_cmd, road, alpha, act_status = act.step(
            f, a_plan, fz_hat, mu, s.vx_mps, s.vy_mps, s.yaw_rate_rad_s, s.susp_travel_m,
            s.torque_nm, s.steer_rad, s.wheel_speed_rad_s, last_out,
        )
        if act_status & STATUS_ALPHA_ZEROED:
            errors.append("inverse tire table returned non-finite slip angles; zeroed")
        if act_status & STATUS_NONFINITE_COMMAND:
            errors.append("non-finite actuator demand; previous command held")
            tq_cmd = np.where(np.isfinite(tq_cmd), tq_cmd, self._last_cmd.torque_nm)
            st_cmd = np.where(np.isfinite(st_cmd), st_cmd, self._last_cmd.steer_rad)
        t5 = clock()

        cmds = self.limiter.apply(tq_cmd, st_cmd)
        act.commit(cmds.torque_nm, cmds.steer_rad)
        t6 = clock()

        self._f_prev = f
        self._achieved = (float(achieved[0]), float(achieved[1]), float(achieved[2]))
        self._last_demand = (mo.fx_n, mo.fy_n, mo.mz_nm)
        self._last_cmd = cmds
        self.cycle += 1
        us = 1e6
        diag = Diagnostics(
            cycle=self.cycle - 1,
            time_s=t_s,
            demand=demand,
            achieved=achieved,
            f_alloc=f,
            fz_hat=fz_hat,
            polygons=res.polygons,
            solver_status=int(res.status),
            solver_iterations=int(res.iterations),
            fallback=str(res.fallback),
            e_y_m=mo.e_y_m,
            e_phi_rad=mo.e_phi_rad,
            e_vx_mps=mo.e_vx_mps,
            yaw_rate_ref_rad_s=mo.yaw_rate_ref_rad_s,
            s_m=mo.s_m,
            steer_target_rad=np.array(road),
            slip_angle_rad=alpha,
            sensor_faults=faults,
            timing_us={
                "sanitise": (t1 - t0) * us,
                "loads": (t2 - t1) * us,
                "motion": (t3 - t2) * us,
                "allocation": (t4 - t3) * us,
                "actuation": (t5 - t4) * us,
                "limiter": (t6 - t5) * us,
                "total": (t6 - t0) * us,
            },
            errors=tuple(errors),
        )
        return ControllerOutput(commands=cmds, diagnostics=diag)
