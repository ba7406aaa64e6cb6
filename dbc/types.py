"""Typed values that cross the bus, shared by the ECU and the plant.

These are the *decoded* contents of groups of CAN frames, in SI units. Per-wheel
arrays are numpy float64 of shape (4,), in the order FL, FR, RL, RR.

Conventions (ISO 8855 vehicle frame): x forward, y left, z up; yaw, roll, pitch
positive counter-clockwise about z, x, y; a positive steering angle turns the
wheel to the left.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

WHEELS: tuple[str, str, str, str] = ("FL", "FR", "RL", "RR")


def _zeros4() -> np.ndarray:
    return np.zeros(4)


@dataclass
class Sensors:
    """What the car's sensor units report to the ECU each 10 ms cycle.

    ``ax/ay`` are the accelerations of eq. (1)-(2) in the horizontal vehicle
    frame (gravity removed); ``az`` is the vertical (heave) acceleration of the
    body with gravity removed. ``steer_rad`` is the steering-actuator angle of
    each road wheel (what the steering unit's angle sensor measures: it does
    not include bump steer). ``susp_travel_m`` is suspension jounce, positive in
    compression, zero at static ride height. ``torque_nm`` is the actual wheel
    torque (motor plus friction brake) reported by the motor/brake units.
    ``wheel_load_n`` comes from wheel-force transducers, test instrumentation
    used only when the study feeds the true vertical load (``load="true"``).
    """

    ax_mps2: float = 0.0
    ay_mps2: float = 0.0
    az_mps2: float = 0.0
    yaw_rate_rad_s: float = 0.0
    roll_rate_rad_s: float = 0.0
    pitch_rate_rad_s: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    heading_rad: float = 0.0
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    wheel_speed_rad_s: np.ndarray = field(default_factory=_zeros4)
    steer_rad: np.ndarray = field(default_factory=_zeros4)
    susp_travel_m: np.ndarray = field(default_factory=_zeros4)
    torque_nm: np.ndarray = field(default_factory=_zeros4)
    wheel_load_n: np.ndarray = field(default_factory=_zeros4)


@dataclass
class Commands:
    """Actuator demands from the ECU: wheel torque and road-wheel steering angle."""

    torque_nm: np.ndarray = field(default_factory=_zeros4)
    steer_rad: np.ndarray = field(default_factory=_zeros4)


class EcuMode(IntEnum):
    """ECU operating mode, as sent in the status frame."""

    NORMAL = 0
    DEGRADED = 1
    SAFE = 2


@dataclass
class EcuStatus:
    """The ECU's status frame: health and timing of the control loop."""

    cycle_counter: int = 0
    mode: EcuMode = EcuMode.NORMAL
    overrun_count: int = 0
    solver_status: int = 0
    solver_iterations: int = 0
    step_time_us: float = 0.0


#: ``Sensors`` as one flat float64 vector (the plant's sensor path and the sensor
#: encoder's vector form): the scalar fields in declaration order, then the four wheels
#: of each per-wheel field, fields in declaration order.
SENSOR_SCALAR_FIELDS: tuple[str, ...] = (
    "ax_mps2", "ay_mps2", "az_mps2", "yaw_rate_rad_s", "roll_rate_rad_s", "pitch_rate_rad_s",
    "roll_rad", "pitch_rad", "heading_rad", "vx_mps", "vy_mps", "x_m", "y_m",
)
SENSOR_ARRAY_FIELDS: tuple[str, ...] = (
    "wheel_speed_rad_s", "steer_rad", "susp_travel_m", "torque_nm", "wheel_load_n",
)
N_SENSOR_CHANNELS = len(SENSOR_SCALAR_FIELDS) + 4 * len(SENSOR_ARRAY_FIELDS)


def sensor_channel(field_name: str, wheel: int | None = None) -> int:
    """Index of a ``Sensors`` field (and wheel, for a per-wheel field) in the flat vector."""
    if wheel is None:
        return SENSOR_SCALAR_FIELDS.index(field_name)
    if not 0 <= wheel < 4:
        raise ValueError(f"wheel index {wheel} not in 0..3")
    return len(SENSOR_SCALAR_FIELDS) + 4 * SENSOR_ARRAY_FIELDS.index(field_name) + wheel


def sensors_to_vector(s: Sensors) -> np.ndarray:
    """The flat vector of ``s`` (see ``SENSOR_SCALAR_FIELDS``)."""
    v = np.empty(N_SENSOR_CHANNELS)
    n = len(SENSOR_SCALAR_FIELDS)
    v[:n] = [getattr(s, f) for f in SENSOR_SCALAR_FIELDS]
    for j, f in enumerate(SENSOR_ARRAY_FIELDS):
        v[n + 4 * j : n + 4 * j + 4] = getattr(s, f)
    return v


def sensors_from_vector(v: np.ndarray) -> Sensors:
    """``Sensors`` from the flat vector: scalars as floats, per-wheel fields as copies."""
    x = v.tolist()
    return Sensors(
        ax_mps2=x[0], ay_mps2=x[1], az_mps2=x[2], yaw_rate_rad_s=x[3], roll_rate_rad_s=x[4],
        pitch_rate_rad_s=x[5], roll_rad=x[6], pitch_rad=x[7], heading_rad=x[8], vx_mps=x[9],
        vy_mps=x[10], x_m=x[11], y_m=x[12], wheel_speed_rad_s=v[13:17].copy(),
        steer_rad=v[17:21].copy(), susp_travel_m=v[21:25].copy(), torque_nm=v[25:29].copy(),
        wheel_load_n=v[29:33].copy(),
    )
