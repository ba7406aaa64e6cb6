"""The ECU's calibration: its own knowledge of the car, read from TOML.

Nominally equal to the plant's preset of the same name, but read separately (as a
real ECU's calibration is), so a mismatch between car and calibration can be studied.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from dbc import limits
from dbc.validate import (
    ANY_FINITE,
    NON_NEGATIVE,
    POSITIVE,
    InputError,
    Range,
    number_at,
    preset_file,
    read_toml,
)

G_MPS2 = 9.81
_HERE = Path(__file__).resolve().parent

#: Actuator models the ECU can be told to assume: name -> (first-order lag, rate limit).
ACTUATOR_MODELS: dict[str, tuple[bool, bool]] = {
    "hardware": (True, True),
    "lag-only": (True, False),
    "rate-only": (False, True),
    "ideal": (False, False),
}


@dataclass(frozen=True)
class Calibration:
    """Vehicle, tire, actuator and controller constants, in SI units."""

    name: str
    # vehicle
    sprung_mass_kg: float
    unsprung_mass_per_wheel_kg: float
    yaw_inertia_kgm2: float
    cg_height_m: float
    a_m: float
    b_m: float
    track_m: float
    roll_centre_height_front_m: float
    roll_centre_height_rear_m: float
    roll_stiffness_front_nm_per_rad: float
    roll_stiffness_rear_nm_per_rad: float
    wheel_radius_m: float
    wheel_inertia_kgm2: float
    rolling_resistance: float
    drag_area_m2: float
    air_density_kg_m3: float
    # tire
    cs_per_fz: float
    ca_per_fz: float
    mu_nominal: float
    relaxation_x_front_m: float
    relaxation_y_front_m: float
    relaxation_x_rear_m: float
    relaxation_y_rear_m: float
    # actuators
    tau_drive_s: float
    tau_brake_s: float
    tau_steer_s: float
    # suspension
    bump_steer_front_rad_per_m: float
    bump_steer_rear_rad_per_m: float
    # control
    period_s: float
    speed_kp: float
    speed_ki: float
    yaw_kp: float
    yaw_ki: float
    smc_lambda: float
    smc_gain: float
    smc_boundary: float
    k_gamma: float
    k_d: float
    demand_scale_n: float
    # actuator limits (Table I), from the CAN contract
    torque_max_nm: float = limits.TORQUE_MAX_NM
    torque_rate_nm_per_period: float = limits.TORQUE_RATE_NM_PER_PERIOD
    steer_max_rad: float = limits.STEER_MAX_RAD
    steer_rate_rad_per_period: float = limits.STEER_RATE_RAD_PER_PERIOD
    # allocation (section [allocation]; k_gamma, k_d, demand_scale_n above live there too).
    # See docs/allocation.md for the scaling and the meaning of each number.
    alloc_moment_scale_m: float = 1.3
    alloc_weight_fx: float = 1.0
    alloc_weight_fy: float = 1.0
    alloc_weight_mz: float = 1.0
    alloc_qp_max_iter: int = 50
    # piqp's absolute and relative tolerances (scaled problem)
    alloc_qp_eps_abs: float = 1e-8
    alloc_qp_eps_rel: float = 1e-9
    alloc_feas_tol: float = 1e-6
    alloc_fz_min_n: float = 50.0
    alloc_circle_initial_cuts: int = 16
    alloc_circle_max_cuts: int = 8
    alloc_circle_tol: float = 0.002
    alloc_afv_kappa_min: float = -0.9
    alloc_afv_kappa_max: float = 1.0
    alloc_afv_v_min_mps: float = 1.0
    alloc_afv_inflate: float = 0.002
    # s, time constant with which the AFV slip window's wheel-speed estimate follows the
    # encoder beyond what the wheel dynamics explain (ecu.estimation.WheelSpeedObserver;
    # 0: the encoder as it is)
    alloc_afv_wheel_speed_tau_s: float = 0.0
    # move suppression of the allocation (ecu.allocation.objectives): scaled weight of
    # ||u_w - u_prev_w||^2 on a wheel whose previous allocation uses more than
    # alloc_move_util_start of mu Fz_hat, rising linearly to the full weight at 1 (0: off)
    alloc_move_weight: float = 0.0
    alloc_move_util_start: float = 0.9
    # share of the radial direction (towards or away from the friction circle) in that term:
    # 1 = every direction alike, 0 = only the slide along the bound
    alloc_move_radial_share: float = 1.0
    # anchor of that term: the previous utilisation extrapolated by this share of the last
    # change (0: the previous one, a first-difference penalty; 1: a second difference)
    alloc_move_extrapolation: float = 0.0
    # scaled weight of the workload in the null space of the effectiveness matrix
    # (ecu.allocation.objectives.null_term; 0: the paper's objective)
    alloc_null_weight: float = 0.0
    # control core extensions (ecu-control), appended with defaults
    heading_kp: float = 1.0  # 1/s, heading term added to the yaw-rate reference of eq. (15)
    # s, residual lag the eq. (24) compensation leaves the steering / torque actuators
    # (0: the paper's one-period inverse; ecu.actuation.compensation_gain)
    compensation_steer_tau_s: float = 0.0
    compensation_torque_tau_s: float = 0.0
    # steering targets averaged before eq. (24): 1 = none, 2 = mean of this period's and the
    # last (a zero at the Nyquist frequency, half a period of delay; ecu.actuation)
    compensation_steer_taps: int = 1
    compensation_torque_taps: int = 1
    # s, time constant of the low-pass that splits the steering target before eq. (24):
    # the slow part is compensated, the rest goes through the declared lag as it would
    # uncompensated (0: the whole target compensated, the paper's eq. 24; ecu.actuation)
    compensation_steer_split_s: float = 0.0
    # the same split for the torque targets (lag of the motor or, beyond the motor's
    # regenerative capacity, of the friction brake; 0: the whole target compensated)
    compensation_torque_split_s: float = 0.0
    # periods over which a reversal of the steering / torque command is judged on the
    # declared actuator model: the command turns back only if that brings the model closer
    # to the target extrapolated at its own rate than holding the last command (0: every
    # reversal eq. 24 asks for; ecu.actuation.ActuationReference.keeps_direction)
    compensation_steer_reversal_periods: int = 0
    compensation_torque_reversal_periods: int = 0
    # how that target is extrapolated over the horizon: 0 at the held targets' mean rate,
    # 1 along the least-squares quadratic through them (rate and acceleration; a target
    # that keeps its direction but slows down is predicted as such; ecu.actuation
    # .ActuationReference.aim_prediction)
    compensation_steer_reversal_quadratic: int = 0
    compensation_torque_reversal_quadratic: int = 0
    # N, force the reversal rule does not turn a command back for: a reversal is made only
    # if it brings the declared actuator model closer to the target, over the horizon, by
    # more than the angle (torque) that costs this much tire force per period
    # (ecu.actuation ActuationReference.reversal_tolerances; 0: any improvement)
    compensation_reversal_force_n: float = 0.0
    # highest utilisation |f| / (mu Fz_hat) the inverse tire turns into a slip angle
    inverse_util_max: float = 1.0
    # s, first-order low-pass of the wheel-load estimate (ecu.controller; 0: none)
    load_filter_s: float = 0.0
    # s, centred moving-average window of a path reference's curvature (ecu.motion)
    reference_smoothing_s: float = 0.0
    # passes of that average (2: a triangular kernel, C2 curvature; ecu.motion)
    reference_smoothing_passes: int = 1
    # torque actuator split (mirrors the plant, docs/plant.md): the motor brakes down to
    # -regen = -regen_limit * min(1, |omega r| / regen_fade), the friction brake (tau_brake)
    # takes the rest; the compensation of eq. (24) uses each part's time constant
    regen_limit_nm: float = 600.0
    regen_fade_mps: float = 1.0
    # signal conditioning of the measured inputs (section [estimation], ecu/estimation.py):
    # complementary-filter time constants (0: the measurement as it is) and low-pass cut-offs
    heading_filter_tau_s: float = 0.2
    velocity_filter_tau_s: float = 0.1
    position_filter_tau_s: float = 0.2
    yaw_rate_filter_hz: float = 25.0
    accel_filter_hz: float = 0.0
    az_highpass_tau_s: float = 2.0
    # the actuator model the ECU assumes (section [actuators]; see declare_actuators):
    # rate limits of the actuators themselves (0 = none), the gain with which the
    # actuator-state observer of the eq. (24) compensation follows the measurement, and
    # the name of the declared model
    actuator_torque_rate_nm_s: float = 0.0
    actuator_steer_rate_rad_s: float = 0.0
    actuator_observer_gain: float = 0.2
    # N m per rad/s of wheel speed beyond the tire model's full-sliding slip (ecu.actuation
    # limit_slip); 0 = no slip limiter
    slip_control_gain_nm_s: float = 0.0
    actuator_model: str = "hardware"

    def declare_actuators(self, model: str) -> Calibration:
        """This calibration with the actuator model the ECU is told to assume.

        "hardware": the [actuators] section as written (lags and rate limits); "lag-only":
        its time constants, no actuator rate limits; "rate-only": its rate limits, no lag
        (zero time constants: nothing for eq. (24) to compensate); "ideal": neither. The
        output limiter's Table I limits (the CAN contract) hold in every model.
        """
        if model not in ACTUATOR_MODELS:
            raise ValueError(f"actuator model {model!r}: expected one of {tuple(ACTUATOR_MODELS)}")
        lag, rate = ACTUATOR_MODELS[model]
        changes: dict[str, Any] = {"actuator_model": model}
        if not lag:
            changes.update(tau_drive_s=0.0, tau_brake_s=0.0, tau_steer_s=0.0)
        if not rate:
            changes.update(actuator_torque_rate_nm_s=0.0, actuator_steer_rate_rad_s=0.0)
        return replace(self, **changes)

    @property
    def mass_kg(self) -> float:
        return self.sprung_mass_kg + 4.0 * self.unsprung_mass_per_wheel_kg

    @property
    def wheelbase_m(self) -> float:
        return self.a_m + self.b_m

    @property
    def wheel_x_m(self) -> np.ndarray:
        """Longitudinal wheel positions from the CG, FL FR RL RR."""
        return np.array([self.a_m, self.a_m, -self.b_m, -self.b_m])

    @property
    def wheel_y_m(self) -> np.ndarray:
        """Lateral wheel positions from the CG (left positive), FL FR RL RR."""
        half = 0.5 * self.track_m
        return np.array([half, -half, half, -half])

    @property
    def static_fz_n(self) -> np.ndarray:
        """Static wheel loads of eq. (16)."""
        m, L = self.mass_kg, self.wheelbase_m
        front = m * G_MPS2 * self.b_m / (2.0 * L)
        rear = m * G_MPS2 * self.a_m / (2.0 * L)
        return np.array([front, front, rear, rear])

    @property
    def bump_steer_rad_per_m(self) -> np.ndarray:
        """Signed bump-steer gradient per wheel: delta_bump = this * jounce."""
        f, r = self.bump_steer_front_rad_per_m, self.bump_steer_rear_rad_per_m
        return np.array([-f, f, -r, r])

    @classmethod
    def load(cls, name_or_path: str | Path = "default") -> Calibration:
        """Load a calibration by preset name ("default", "paper") or TOML path."""
        path = preset_file(name_or_path, _HERE, "calibration")
        doc = read_toml(path)
        name = doc.get("name", path.stem)
        if not isinstance(name, str):
            raise InputError(f"{path}: name: expected a string, got {name!r}")
        flat: dict[str, Any] = {"name": name}
        by_name = {f.name: f for f in fields(cls)}
        for key, value in doc.items():
            if key != "name" and (key not in _SECTIONS or not isinstance(value, dict)):
                raise InputError(f"{path}: unknown key or table {key!r} (tables: "
                                 f"{', '.join(_SECTIONS)})")
        for section in _SECTIONS:
            for key in doc.get(section, {}):
                target = key.replace("_per_deg", "_per_rad").replace("_deg_per_m", "_rad_per_m")
                if target.endswith("_deg_s"):
                    target = target.removesuffix("_deg_s") + "_rad_s"
                f = by_name.get(target)
                if f is None or target == "name":
                    raise InputError(f"{path}: [{section}] {key}: unknown calibration key")
                integer = f.type in ("int", int)
                value = number_at(doc, path, section, key, _range_of(target), integer=integer)
                if key.endswith("_per_deg"):
                    value = float(value) * 180.0 / math.pi
                elif key.endswith(("_deg_per_m", "_deg_s")):
                    value = math.radians(float(value))
                flat[target] = value
        for f in fields(cls):
            if f.default is MISSING and f.name not in flat:
                raise InputError(f"{path}: calibration key {f.name} missing (a number in "
                                 f"{_range_of(f.name)})")
        return cls(**flat)


_SECTIONS = ("vehicle", "tire", "actuators", "suspension", "control", "allocation",
             "estimation")
_SIGNED = {"bump_steer_front_rad_per_m", "bump_steer_rear_rad_per_m", "alloc_afv_kappa_min"}
_POSITIVE = {
    "sprung_mass_kg", "unsprung_mass_per_wheel_kg", "yaw_inertia_kgm2", "cg_height_m", "a_m",
    "b_m", "track_m", "roll_stiffness_front_nm_per_rad", "roll_stiffness_rear_nm_per_rad",
    "wheel_radius_m", "wheel_inertia_kgm2", "cs_per_fz", "ca_per_fz", "mu_nominal",
    "relaxation_x_front_m", "relaxation_y_front_m", "relaxation_x_rear_m",
    "relaxation_y_rear_m", "tau_drive_s", "tau_brake_s", "tau_steer_s", "period_s",
    "demand_scale_n", "torque_max_nm", "torque_rate_nm_per_period", "steer_max_rad",
    "steer_rate_rad_per_period", "alloc_moment_scale_m", "alloc_qp_max_iter",
    "alloc_qp_eps_abs", "alloc_qp_eps_rel",
    "alloc_circle_initial_cuts", "alloc_circle_max_cuts", "alloc_afv_kappa_max",
    "alloc_afv_v_min_mps", "regen_fade_mps", "compensation_steer_taps", "compensation_torque_taps",
    "reference_smoothing_passes",
}


_FRACTION_BELOW_ONE = {"alloc_move_util_start"}
_FRACTION = {"alloc_move_radial_share", "alloc_move_extrapolation",
             "compensation_steer_reversal_quadratic", "compensation_torque_reversal_quadratic"}


def _range_of(field_name: str) -> Range:
    """Admitted range of a calibration value (in the file's units): positive physical
    sizes, signed gradients, fractions below one, everything else non-negative; always
    finite."""
    if field_name in _FRACTION_BELOW_ONE:
        return Range(0.0, 1.0, hi_open=True)
    if field_name in _FRACTION:
        return Range(0.0, 1.0)
    if field_name in _SIGNED:
        return ANY_FINITE
    return POSITIVE if field_name in _POSITIVE else NON_NEGATIVE
