"""Signal conditioning of the measured inputs, before any estimator or controller uses them.

Real sensors (plant/sensors.py, docs/plant.md) add white noise, bias, drift and
quantisation. The INS signals (heading, velocity, position) come at 100 Hz with a
resolution of 0.01 deg / 0.01 m/s and a few mm of jitter; used raw, their sample-to-sample
steps pass straight through the sliding-mode and speed loops into the torque and steer
commands. They are therefore fused with the IMU by **complementary filters** (kinematic
observers): the estimate is propagated with the measured rate and pulled towards the
measurement with a first-order correction of time constant T,

    x_pred = x_{k-1} + Ts (rate_{k-1} + rate_k) / 2
    x_k    = x_pred + (1 - a) (y_k - x_pred),      a = exp(-Ts / T),

    heading   rate = yaw rate (gyro)
    vx, vy    rate = ax + r vy, ay - r vx (IMU, horizontal frame: a = v_dot + w x v)
    x, y      rate = the filtered velocity turned to the ground frame with the heading.

The measurement reaches the estimate through the low-pass a/(1 - a z^-1)-type path
H_y(z) = (1 - a) / (1 - a z^-1) (cut-off 1/(2 pi T)) and the rate through the
complementary high-pass 1 - H_y, so a signal whose rate is consistent with it passes with
NO delay; only the measurement's noise is low-passed. The price is that a rate bias b
leaks in as a steady error b T (gyro 0.1 deg/s, T = 0.2 s: 0.02 deg; accelerometer 5 mg,
T = 0.1 s: 5 mm/s).

The vertical acceleration a_z (the heave term of LTRPZ) passes a DC blocker of time constant
``az_highpass_tau_s``: on a road without grade changes the body's mean heave acceleration is
zero, so its mean is the accelerometer's offset (5 mg is 16 N per front wheel in eq. 18).
The blocker has no delay (a phase lead below 1/(2 pi T)); the ride modes (1.3-1.5 Hz) pass.

Yaw rate and horizontal accelerations are used as measured by default (an optional first-order
low-pass each, cut-off in the calibration; 0 = off): the IMU's own 46 Hz output filter
already bounds their noise, and the yaw-rate loop (crossover 17 rad/s) would pay 1/(2 pi fc)
of delay. The cut-offs and what they cost are in docs/control.md.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from dbc.types import Sensors
from ecu.calibration import Calibration


def smoothing_factor(tau_s: float, period_s: float) -> float:
    """a = exp(-Ts / T) of a first-order discrete filter; 0 for T = 0 (pass-through)."""
    return math.exp(-period_s / tau_s) if tau_s > 0.0 else 0.0


def lowpass_delay_s(tau_s: float, period_s: float) -> float:
    """Low-frequency group delay of y_k = a y_{k-1} + (1 - a) u_k: a Ts / (1 - a)."""
    a = smoothing_factor(tau_s, period_s)
    return a * period_s / (1.0 - a)


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class LowPass:
    """First-order low-pass y_k = a y_{k-1} + (1 - a) u_k, starting at the first input."""

    def __init__(self, tau_s: float, period_s: float) -> None:
        self.a = smoothing_factor(tau_s, period_s)
        self.y: float | None = None

    def reset(self) -> None:
        self.y = None

    def __call__(self, u: float) -> float:
        y = self.y
        self.y = u if y is None else self.a * y + (1.0 - self.a) * u
        return self.y


class Complementary:
    """x_k = x_pred + (1 - a)(y_k - x_pred), x_pred = x_{k-1} + Ts (rate_{k-1} + rate_k) / 2.

    ``angle=True`` wraps the innovation to [-pi, pi) (the estimate itself stays continuous).
    """

    def __init__(self, tau_s: float, period_s: float, angle: bool = False) -> None:
        self.a = smoothing_factor(tau_s, period_s)
        self.period_s = period_s
        self.angle = angle
        self.x: float | None = None
        self.rate = 0.0

    def reset(self) -> None:
        self.x = None
        self.rate = 0.0

    def __call__(self, y: float, rate: float) -> float:
        x = self.x
        if x is None:
            self.x, self.rate = y, rate
            return y
        pred = x + 0.5 * self.period_s * (self.rate + rate)
        innov = y - pred
        if self.angle:
            innov = _wrap(innov)
        self.x = pred + (1.0 - self.a) * innov
        self.rate = rate
        return self.x


class HighPass:
    """First-order DC blocker y_k = u_k - l_k, l_k = a l_{k-1} + (1 - a) u_k (l starts at 0).

    Removes a constant offset with time constant T; starting l at 0 (not at the first
    input) keeps a real first sample, which on a flat road is the sensor's offset plus
    whatever the body does.
    """

    def __init__(self, tau_s: float, period_s: float) -> None:
        self.a = smoothing_factor(tau_s, period_s)
        self.enabled = tau_s > 0.0
        self.level = 0.0

    def reset(self) -> None:
        self.level = 0.0

    def __call__(self, u: float) -> float:
        if not self.enabled:
            return u
        self.level = self.a * self.level + (1.0 - self.a) * u
        return u - self.level


class SignalConditioner:
    """Conditions one sanitised Sensors frame per period (see the module docstring)."""

    def __init__(self, cal: Calibration) -> None:
        dt = cal.period_s
        self.heading = Complementary(cal.heading_filter_tau_s, dt, angle=True)
        self.vx = Complementary(cal.velocity_filter_tau_s, dt)
        self.vy = Complementary(cal.velocity_filter_tau_s, dt)
        self.px = Complementary(cal.position_filter_tau_s, dt)
        self.py = Complementary(cal.position_filter_tau_s, dt)
        tau_r = 1.0 / (2.0 * math.pi * cal.yaw_rate_filter_hz) if cal.yaw_rate_filter_hz else 0.0
        tau_a = 1.0 / (2.0 * math.pi * cal.accel_filter_hz) if cal.accel_filter_hz else 0.0
        self.yaw_rate = LowPass(tau_r, dt)
        self.ax, self.ay, self.az = (LowPass(tau_a, dt) for _ in range(3))
        self.az_dc = HighPass(cal.az_highpass_tau_s, dt)

    def reset(self) -> None:
        for f in (self.heading, self.vx, self.vy, self.px, self.py, self.yaw_rate, self.ax,
                  self.ay, self.az, self.az_dc):
            f.reset()

    def apply(self, s: Sensors) -> Sensors:
        """The conditioned frame (a new object; ``s`` is left as it is)."""
        r_raw = s.yaw_rate_rad_s
        vx_prev = self.vx.x if self.vx.x is not None else s.vx_mps
        vy_prev = self.vy.x if self.vy.x is not None else s.vy_mps
        psi = self.heading(s.heading_rad, r_raw)
        vx = self.vx(s.vx_mps, s.ax_mps2 + r_raw * vy_prev)
        vy = self.vy(s.vy_mps, s.ay_mps2 - r_raw * vx_prev)
        c, sn = math.cos(psi), math.sin(psi)
        x = self.px(s.x_m, vx * c - vy * sn)
        y = self.py(s.y_m, vx * sn + vy * c)
        changes: dict[str, Any] = dict(
            heading_rad=psi, vx_mps=vx, vy_mps=vy, x_m=x, y_m=y,
            yaw_rate_rad_s=self.yaw_rate(r_raw), ax_mps2=self.ax(s.ax_mps2),
            ay_mps2=self.ay(s.ay_mps2), az_mps2=self.az(self.az_dc(s.az_mps2)),
        )
        if type(s) is not Sensors:
            return replace(s, **changes)
        # dataclasses.replace for the plain Sensors dataclass (no __post_init__, every
        # field an init field): a shallow copy with the conditioned fields set, without
        # replace's per-field introspection
        out = object.__new__(Sensors)
        d = out.__dict__
        d.update(s.__dict__)
        d.update(changes)
        return out
