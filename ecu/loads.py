"""Vertical-load estimation, paper section III.A: ST (16), LTXY (17), LTRPZ (18) and "true".

Frame ISO 8855 (x forward, y left, z up). Positive a_y (left turn) moves load to the right
wheels; positive a_x moves load to the rear; positive roll (right side down, as in a left
turn) loads the right wheels through the springs; positive pitch is nose down. Wheel order
FL, FR, RL, RR. All estimators clip each load to >= FZ_MIN_N so the QP weights
1/(mu Fz) of eq. (20) and the inverse tire table always see a positive load.

Reading of eq. (18) used here (per axle, per side +-):
  longitudinal: [m g l_o + m_s cos(theta) (l_o a_z -+ a_x,b h)] / (2 L), with l_o the
      opposite axle's CG distance (b for the front, a for the rear). a_x,b is the paper's
      body-fixed accelerometer reading; our sensors give the horizontal a_x (gravity
      removed), so a_x,b h = a_x h - g h sin(theta) is made explicit: the pitch term
      +- m_s g h sin(theta) / (2 L) is the sprung CG moving forward by h sin(theta) when
      the body pitches nose down about the ground line. By symmetry with the m_u a_y r
      lateral term the unsprung masses' transfer m_u,tot a_x r / (2 L) is included too.
  lateral: [m_s a_y (l_o / L) h_r,axle + m_u,axle a_y r + K_axle gamma_axle] / B: the
      geometric transfer through that axle's roll centre (its share of the sprung mass at
      its roll-centre height), the unsprung transfer (m_u read as the axle's two unsprung
      masses, Table III "both sides", CG at the rolling radius r) and the elastic transfer
      through that axle's roll stiffness (springs + anti-roll bar). Together these three
      give the whole moment balance m_s a_y h + m_s g h' gamma + m_u a_y r.
  gamma_axle is the SUSPENSION roll angle of that axle, from the measured jounce,
      (travel_right - travel_left) / B (positive right side down). The body roll angle
      from the IMU (sensors.roll_rad) also contains the roll of the tires' vertical
      compliance, which the springs do not see: with it the elastic transfer comes out
      about 15 % too large in steady cornering (0.5 deg of a 3 deg roll on the default
      car), worse than LTXY. ``roll_source="imu"`` keeps the sensor's roll angle.
"""

from __future__ import annotations

import math

import numpy as np

from dbc.types import Sensors
from ecu import _step_kernel as k
from ecu.calibration import G_MPS2, Calibration

FZ_MIN_N = 50.0


def _clip4(fl: float, fr: float, rl: float, rr: float) -> np.ndarray:
    lo = FZ_MIN_N
    return np.array(
        [fl if fl > lo else lo, fr if fr > lo else lo, rl if rl > lo else lo, rr if rr > lo else lo]
    )


def static_loads(cal: Calibration) -> np.ndarray:
    """Eq. (16): static axle loads split evenly left/right."""
    m, L = cal.mass_kg, cal.wheelbase_m
    front = m * G_MPS2 * cal.b_m / (2.0 * L)
    rear = m * G_MPS2 * cal.a_m / (2.0 * L)
    return _clip4(front, front, rear, rear)


def ltxy_loads(cal: Calibration, ax: float, ay: float) -> np.ndarray:
    """Eq. (17): static loads plus rigid transfer from a_x and a_y at the CG height."""
    m, L, a, b, h, B = cal.mass_kg, cal.wheelbase_m, cal.a_m, cal.b_m, cal.cg_height_m, cal.track_m
    kf = m * b / (2.0 * L)
    kr = m * a / (2.0 * L)
    lat = 2.0 * ay * h / B
    return _clip4(
        kf * (G_MPS2 - ax * h / b - lat),
        kf * (G_MPS2 - ax * h / b + lat),
        kr * (G_MPS2 + ax * h / a - lat),
        kr * (G_MPS2 + ax * h / a + lat),
    )


def ltrpz_loads(
    cal: Calibration,
    ax: float,
    ay: float,
    az: float,
    roll_front: float,
    roll_rear: float,
    pitch: float,
) -> np.ndarray:
    """Eq. (18): transfer through roll centres, roll stiffness (per-axle roll angle), pitch
    and heave; see the module docstring for the reading of each term."""
    m, ms, L = cal.mass_kg, cal.sprung_mass_kg, cal.wheelbase_m
    a, b, h, B, r = cal.a_m, cal.b_m, cal.cg_height_m, cal.track_m, cal.wheel_radius_m
    mu_axle = 2.0 * cal.unsprung_mass_per_wheel_kg
    c = math.cos(pitch)
    ax_h = ms * c * ax * h - ms * G_MPS2 * h * math.sin(pitch) + 2.0 * mu_axle * ax * r
    front = (m * b * G_MPS2 + ms * c * b * az - ax_h) / (2.0 * L)
    rear = (m * a * G_MPS2 + ms * c * a * az + ax_h) / (2.0 * L)
    d_front = (
        ms * ay * b * cal.roll_centre_height_front_m / L
        + mu_axle * ay * r
        + cal.roll_stiffness_front_nm_per_rad * roll_front
    ) / B
    d_rear = (
        ms * ay * a * cal.roll_centre_height_rear_m / L
        + mu_axle * ay * r
        + cal.roll_stiffness_rear_nm_per_rad * roll_rear
    ) / B
    return _clip4(front - d_front, front + d_front, rear - d_rear, rear + d_rear)


def true_loads(sensors: Sensors) -> np.ndarray:
    """The wheel-force transducers' loads (the paper's reference), clipped like the rest."""
    w = sensors.wheel_load_n
    return _clip4(float(w[0]), float(w[1]), float(w[2]), float(w[3]))


def suspension_roll(cal: Calibration, travel_m: np.ndarray) -> tuple[float, float]:
    """Per-axle suspension roll (front, rear), rad, positive right side down, from jounce."""
    B = cal.track_m
    return (float(travel_m[1]) - float(travel_m[0])) / B, (
        float(travel_m[3]) - float(travel_m[2])
    ) / B


def estimate_loads(
    kind: str, cal: Calibration, sensors: Sensors, roll_source: str = "suspension"
) -> np.ndarray:
    """Dispatch on Options.load; sensors must already be sanitised (finite).

    roll_source (LTRPZ only): "suspension" (per-axle roll from jounce, default) or "imu"
    (the body roll angle sensors.roll_rad for both axles).
    """
    if kind == "ltrpz":
        s = sensors
        if roll_source == "imu":
            rf = rr = s.roll_rad
        else:
            rf, rr = suspension_roll(cal, s.susp_travel_m)
        return ltrpz_loads(cal, s.ax_mps2, s.ay_mps2, s.az_mps2, rf, rr, s.pitch_rad)
    if kind == "ltxy":
        return ltxy_loads(cal, sensors.ax_mps2, sensors.ay_mps2)
    if kind == "st":
        return static_loads(cal)
    if kind == "true":
        return true_loads(sensors)
    raise ValueError(f"unknown load estimator {kind!r}")


def _c4(x: object) -> np.ndarray:
    """A contiguous float64 copy of a 4-wheel array (ValueError for any other size)."""
    return np.array(x, dtype=np.float64).reshape(4)


class LoadLowPass:
    """First-order low-pass of a (4,) signal sampled every period (exact discretisation).

    Used on the wheel-load estimate: a load estimated from accelerations (or measured by
    transducers) answers the allocation of the previous period within that period, so
    with saturated tires (bounds that scale with the load) the allocation and the load
    estimate can form a loop that oscillates at the Nyquist frequency. tau = 0: no filter.
    """

    def __init__(self, tau_s: float, period_s: float) -> None:
        self.beta = 1.0 - math.exp(-period_s / tau_s) if tau_s > 0.0 else 1.0
        self.reset()

    def reset(self) -> None:
        self.y: np.ndarray | None = None

    def apply(self, x: np.ndarray) -> np.ndarray:
        """The filtered signal, a new array: y + beta (x - y)."""
        if self.y is None or self.beta >= 1.0:
            self.y = np.array(x, dtype=float)
        else:
            self.y = self.y + self.beta * (x - self.y)
        return self.y


class LoadStageReference:
    """``estimate_loads`` (roll from the jounce) through ``LoadLowPass``: the readable
    form of :class:`LoadStage` (same interface)."""

    def __init__(self, kind: str, cal: Calibration, tau_s: float, period_s: float) -> None:
        self.kind, self.cal = kind, cal
        self.filter = LoadLowPass(tau_s, period_s)

    def reset(self) -> None:
        self.filter.reset()

    def apply(self, sensors: Sensors) -> np.ndarray:
        """This period's filtered wheel loads (a new array)."""
        return self.filter.apply(estimate_loads(self.kind, self.cal, sensors))


class LoadStage:
    """:class:`LoadStageReference` in one compiled call (``ecu._step_kernel.load_stage``),
    the same results bit for bit."""

    def __init__(self, kind: str, cal: Calibration, tau_s: float, period_s: float) -> None:
        if kind not in k.LOAD_KINDS:
            raise ValueError(f"unknown load estimator {kind!r}")
        self._kernel = k.load_stage
        self.kind = kind
        self._kind = k.LOAD_KINDS[kind]
        p = np.zeros(k.N_LOAD_PARAMS)
        p[k.L_M], p[k.L_MS], p[k.L_L] = cal.mass_kg, cal.sprung_mass_kg, cal.wheelbase_m
        p[k.L_A], p[k.L_B], p[k.L_H] = cal.a_m, cal.b_m, cal.cg_height_m
        p[k.L_TRACK], p[k.L_R] = cal.track_m, cal.wheel_radius_m
        p[k.L_MU_AXLE] = 2.0 * cal.unsprung_mass_per_wheel_kg
        p[k.L_HRC_F] = cal.roll_centre_height_front_m
        p[k.L_HRC_R] = cal.roll_centre_height_rear_m
        p[k.L_K_ROLL_F] = cal.roll_stiffness_front_nm_per_rad
        p[k.L_K_ROLL_R] = cal.roll_stiffness_rear_nm_per_rad
        p[k.L_FZ_MIN] = FZ_MIN_N
        p[k.L_STATIC:k.L_STATIC + 4] = static_loads(cal)
        self._p = p
        self.beta = LoadLowPass(tau_s, period_s).beta
        self.reset()

    def reset(self) -> None:
        self._y = np.zeros(4)
        self._started = False

    def apply(self, s: Sensors) -> np.ndarray:
        """This period's filtered wheel loads (a new array, also the filter's state)."""
        try:
            y = self._kernel(self._kind, self._p, s.ax_mps2, s.ay_mps2, s.az_mps2, s.pitch_rad,
                             s.susp_travel_m, s.wheel_load_n, self._y, self._started, self.beta)
        except TypeError:
            y = self._kernel(
                self._kind, self._p, float(s.ax_mps2), float(s.ay_mps2), float(s.az_mps2),
                float(s.pitch_rad), _c4(s.susp_travel_m), _c4(s.wheel_load_n), self._y,
                self._started, self.beta,
            )
        self._y = y
        self._started = True
        return y
