"""The ``[sensors]`` section of a preset: each sensor part's error model, validated.

What a preset TOML says about the car's sensors (the analogue channel groups' noise, bias,
drift and resolution, the wheel-speed sensor's tone wheel and capture timer), converted to
SI and checked key by key, so a bad file fails with its file and key before a run starts.
The model that uses these numbers is ``plant.sensors``; the error model is described there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

#: Analogue channel groups: TOML table -> (unit suffix, the Sensors fields it covers).
#: "imu" groups are specified by noise density and bandwidth, the others by white sigma.
_GROUPS: dict[str, tuple[str, tuple[str, ...], bool]] = {
    "accel": ("mps2", ("ax_mps2", "ay_mps2", "az_mps2"), True),
    "gyro": ("rad_s", ("yaw_rate_rad_s", "roll_rate_rad_s", "pitch_rate_rad_s"), True),
    "ins_roll_pitch": ("rad", ("roll_rad", "pitch_rad"), False),
    "ins_heading": ("rad", ("heading_rad",), False),
    "ins_velocity": ("mps", ("vx_mps", "vy_mps"), False),
    "ins_position": ("m", ("x_m", "y_m"), False),
    "susp_travel": ("m", ("susp_travel_m",), False),
    "steer": ("rad", ("steer_rad",), False),
    "torque": ("nm", ("torque_nm",), False),
    "wheel_load": ("n", ("wheel_load_n",), False),
}
class SensorConfigError(ValueError):
    """A bad ``[sensors]`` section: the message names the file and the key."""


@dataclass(frozen=True)
class ChannelSpec:
    """Error model of one group of analogue channels, SI units (see the module docstring)."""

    part: str = ""
    white_sigma: float = 0.0
    bias_sigma: float = 0.0
    drift_sigma: float = 0.0
    drift_tau_s: float = 0.0
    resolution: float = 0.0
    noise_density: float = 0.0  # IMU groups: per sqrt(Hz)
    bandwidth_hz: float = 0.0  # IMU groups: output filter bandwidth

    @property
    def sample_sigma(self) -> float:
        """White-noise sigma of one output sample."""
        if self.noise_density > 0.0:
            return self.noise_density * math.sqrt(0.5 * math.pi * self.bandwidth_hz)
        return self.white_sigma


@dataclass(frozen=True)
class WheelSpeedSpec:
    """Active wheel-speed sensor over a tone wheel, read by the ECU's capture timer."""

    part: str = ""
    teeth: int = 48
    method: str = "period"
    window_s: float = 0.010
    timer_resolution_s: float = 0.0
    tooth_pitch_error_sigma_rad: float = 0.0

    @property
    def pitch_rad(self) -> float:
        return 2.0 * math.pi / self.teeth


@dataclass(frozen=True)
class SensorSpec:
    """Every sensor of the car: the ``[sensors]`` section of a preset TOML."""

    accel: ChannelSpec = field(default_factory=ChannelSpec)
    gyro: ChannelSpec = field(default_factory=ChannelSpec)
    ins_roll_pitch: ChannelSpec = field(default_factory=ChannelSpec)
    ins_heading: ChannelSpec = field(default_factory=ChannelSpec)
    ins_velocity: ChannelSpec = field(default_factory=ChannelSpec)
    ins_position: ChannelSpec = field(default_factory=ChannelSpec)
    susp_travel: ChannelSpec = field(default_factory=ChannelSpec)
    steer: ChannelSpec = field(default_factory=ChannelSpec)
    torque: ChannelSpec = field(default_factory=ChannelSpec)
    wheel_load: ChannelSpec = field(default_factory=ChannelSpec)
    wheel_speed: WheelSpeedSpec = field(default_factory=WheelSpeedSpec)

    @classmethod
    def from_toml(cls, table: Any, source: str | Path = "<sensors>") -> SensorSpec:
        """Validate and convert a parsed ``[sensors]`` table (keys carry their SI unit)."""
        where = str(source)

        def fail(key: str, what: str) -> SensorConfigError:
            return SensorConfigError(f"{where}: sensors.{key}: {what}")

        if not isinstance(table, dict):
            raise fail("", "must be a table")
        unknown = set(table) - set(_GROUPS) - {"wheel_speed"}
        if unknown:
            raise fail(sorted(unknown)[0], f"unknown sensor group (known: "
                       f"{', '.join(sorted([*_GROUPS, 'wheel_speed']))})")
        kw: dict[str, Any] = {}
        for group, (unit, _, imu) in _GROUPS.items():
            sub = table.get(group, {})
            if not isinstance(sub, dict):
                raise fail(group, "must be a table")
            keys = {f"bias_sigma_{unit}": "bias_sigma", f"drift_sigma_{unit}": "drift_sigma",
                    "drift_tau_s": "drift_tau_s", f"resolution_{unit}": "resolution"}
            if imu:
                keys[f"noise_density_{unit}_per_rthz"] = "noise_density"
                keys["bandwidth_hz"] = "bandwidth_hz"
            else:
                keys[f"white_sigma_{unit}"] = "white_sigma"
            vals: dict[str, Any] = {"part": _part(sub, f"{group}.part", fail)}
            for key, value in sub.items():
                if key == "part":
                    continue
                if key not in keys:
                    raise fail(f"{group}.{key}", f"unknown key (known: part, "
                               f"{', '.join(sorted(keys))})")
                vals[keys[key]] = _nonneg(value, f"{group}.{key}", fail)
            spec = ChannelSpec(**vals)
            if spec.drift_sigma > 0.0 and spec.drift_tau_s <= 0.0:
                raise fail(f"{group}.drift_tau_s", "must be > 0 when a drift sigma is given")
            if spec.noise_density > 0.0 and spec.bandwidth_hz <= 0.0:
                raise fail(f"{group}.bandwidth_hz", "must be > 0 when a noise density is given")
            kw[group] = spec
        kw["wheel_speed"] = _wheel_speed(table.get("wheel_speed", {}), fail)
        return cls(**kw)


def _part(sub: dict, key: str, fail) -> str:
    v = sub.get("part", "")
    if not isinstance(v, str):
        raise fail(key, f"must be a string, got {v!r}")
    return v


def _nonneg(value: Any, key: str, fail) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(key, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise fail(key, f"must be a finite number >= 0, got {value!r}")
    return v


def _wheel_speed(sub: Any, fail) -> WheelSpeedSpec:
    if not isinstance(sub, dict):
        raise fail("wheel_speed", "must be a table")
    known = {f.name for f in fields(WheelSpeedSpec)}
    vals: dict[str, Any] = {}
    for key, value in sub.items():
        k = f"wheel_speed.{key}"
        if key not in known:
            raise fail(k, f"unknown key (known: {', '.join(sorted(known))})")
        if key == "part":
            vals[key] = _part(sub, k, fail)
        elif key == "teeth":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise fail(k, f"must be an integer >= 1, got {value!r}")
            vals[key] = value
        elif key == "method":
            if value not in ("period", "count"):
                raise fail(k, f"must be \"period\" or \"count\", got {value!r}")
            vals[key] = value
        else:
            vals[key] = _nonneg(value, k, fail)
    spec = WheelSpeedSpec(**vals)
    if spec.window_s <= 0.0:
        raise fail("wheel_speed.window_s", "must be > 0")
    return spec
