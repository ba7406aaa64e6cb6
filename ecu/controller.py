"""The ECU control core: sensors + reference in, limited actuator commands + diagnostics out.

One call of :meth:`Controller.step` is one 10 ms period, in the order of the paper's Fig. 4:
input sanitising -> signal conditioning (ecu.estimation) -> vertical-load estimation (III.A)
-> motion control (III.B) ->
allocation (III.C-D, ecu.allocation) -> actuator control (III.E) -> limiter (ecu.safety).
Pure code, no I/O; the controller keeps its own time as cycle x period.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import numpy as np

from dbc.types import Commands, Sensors
from ecu.actuation import STATUS_ALPHA_ZEROED, STATUS_NONFINITE_COMMAND, Actuation
from ecu.allocation import Allocator, effectiveness_matrix
from ecu.allocation.constraints import ConstraintInputs
from ecu.calibration import G_MPS2, Calibration
from ecu.estimation import WheelSpeedObserver
from ecu.inputs import InputStage
from ecu.loads import LoadStage
from ecu.motion import MotionController, resistance_n
from ecu.numeric import all_finite
from ecu.options import Options
from ecu.reference import Reference
from ecu.safety.limiter import Limiter

from ._step_kernel import N_WHEEL_STATE, wheel_inputs, wheel_speed_observer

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


# the order Controller.step passes them in (positionally: cheaper than keywords)
_DIAGNOSTICS_FIELDS = (
    "cycle", "time_s", "demand", "achieved", "f_alloc", "fz_hat", "polygons", "solver_status",
    "solver_iterations", "fallback", "e_y_m", "e_phi_rad", "e_vx_mps", "yaw_rate_ref_rad_s",
    "s_m", "steer_target_rad", "slip_angle_rad", "sensor_faults", "timing_us", "errors",
)
if tuple(f.name for f in fields(Diagnostics)) != _DIAGNOSTICS_FIELDS:
    raise ImportError("Diagnostics' fields moved: update Controller.step and _DIAGNOSTICS_FIELDS")


@dataclass
class ControllerOutput:
    """Commands (already through the limiter) and the step's diagnostics."""

    commands: Commands
    diagnostics: Diagnostics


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
        # sanitise -> condition -> slow-signal means, and the load estimate through its
        # low-pass: one compiled call each (ecu.inputs, ecu.loads hold the readable forms)
        self._inputs = InputStage(cal)
        self._loads = LoadStage(self.opts.load, cal, cal.load_filter_s, cal.period_s)
        self._wheel_obs = WheelSpeedObserver(cal.alloc_afv_wheel_speed_tau_s, cal.period_s)
        self._wheel_state = np.zeros(N_WHEEL_STATE)
        self._omega = np.zeros(4)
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
        self._inputs.reset()
        self._loads.reset()
        self._wheel_state[:] = 0.0
        self._f_prev = np.zeros(8)
        self._achieved: tuple[float, float, float] | None = None
        self._last_demand: tuple[float, float, float] | None = None
        self._last_cmd = Commands()

    #: the warm-up's demand beyond every constraint set's reach, in units of the car's
    #: weight times the nominal friction: [sum Fx, sum Fy, sum Mz / 1 m]
    WARM_UP_DEMAND = (0.3, 3.0, 0.5)

    def warm_up(self, sensors: Sensors, reference: Reference, cycles: int = 5) -> ControllerOutput:
        """Run every path of a period once before the schedule, then reset.

        ``cycles`` periods on ``sensors``; one allocation of a demand three times what
        the tires can give (the allocation at its limit: piqp, the check of its result,
        the constraint polygons, the circle set's cuts and re-solves); ``cycles`` periods
        on ``sensors`` again, so the allocator ends as after a straight-ahead start.
        The first calls load compiled kernels: 5-12 ms from numba's cache, 0.1-0.3 s
        where it has to compile them, which inside the first period at the limit made a
        command gap beyond the plant's timeout. Returns the last output.
        """
        out = None
        for _ in range(cycles):
            out = self.step(sensors, reference)
        cal = self.cal
        weight_n = cal.mass_kg * G_MPS2 * cal.mu_nominal
        self.allocator.solve(weight_n * np.array(self.WARM_UP_DEMAND), self._steer_now,
                             np.asarray(cal.static_fz_n, dtype=float), cal.mu_nominal,
                             self._f_prev, self._ci)
        for _ in range(cycles):
            out = self.step(sensors, reference)
        self.reset()
        assert out is not None
        return out

    def _afv_wheel_speed(self, encoder: np.ndarray, torque: np.ndarray) -> np.ndarray:
        """The wheel speed the AFV's slip window starts from: the encoder (observer time
        constant 0) or the wheel-dynamics observer's estimate, with the wheel's angular
        acceleration (T - r Fx_hat) / I_w from the measured torque and this period's
        tire-force estimate."""
        obs = self._wheel_obs  # its gain and period; its state is self._wheel_state
        if obs.gain >= 1.0:
            return encoder
        cal = self.cal
        wheel_speed_observer(encoder, torque, self._fx_now, cal.wheel_radius_m,
                             cal.wheel_inertia_kgm2, 0.5 * obs.period_s, obs.gain,
                             self._wheel_state, self._omega)
        return self._omega

    def step(self, sensors: Sensors, reference: Reference) -> ControllerOutput:
        """One control period: sanitise, estimate loads, demand, allocate, actuate, limit."""
        clock = time.perf_counter
        cal, opts = self.cal, self.opts
        t0 = clock()
        t_s = self.cycle * cal.period_s
        s, faults = self._inputs.apply(sensors)
        errors: list[str] = []
        t1 = clock()

        fz_hat = self._loads.apply(s)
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
        a_x, a_y, a_z = achieved.tolist()
        self._achieved = (a_x, a_y, a_z)
        self._last_demand = (mo.fx_n, mo.fy_n, mo.mz_nm)
        self._last_cmd = cmds
        self.cycle += 1
        us = 1e6
        # positional, in the order of Diagnostics' fields (_DIAGNOSTICS_FIELDS guards it):
        # a 20-keyword call costs three times as much
        diag = Diagnostics(
            self.cycle - 1,  # cycle
            t_s,  # time_s
            demand,
            achieved,
            f,  # f_alloc
            fz_hat,
            res.polygons,
            int(res.status),  # solver_status
            int(res.iterations),  # solver_iterations
            str(res.fallback),
            mo.e_y_m,
            mo.e_phi_rad,
            mo.e_vx_mps,
            mo.yaw_rate_ref_rad_s,
            mo.s_m,
            np.array(road),  # steer_target_rad
            alpha,  # slip_angle_rad
            faults,  # sensor_faults
            {  # timing_us
                "sanitise": (t1 - t0) * us,
                "loads": (t2 - t1) * us,
                "motion": (t3 - t2) * us,
                "allocation": (t4 - t3) * us,
                "actuation": (t5 - t4) * us,
                "limiter": (t6 - t5) * us,
                "total": (t6 - t0) * us,
            },
            tuple(errors),
        )
        return ControllerOutput(cmds, diag)
