"""Vehicle parameters: TOML presets, derived quantities and the flat kernel vector."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dbc import limits
from dbc.validate import (
    NON_NEGATIVE,
    POSITIVE,
    InputError,
    Range,
    number_at,
    preset_file,
    read_toml,
    unknown_keys,
)
from plant import layout as L  # noqa: N812
from plant.sensors import SensorSpec
from plant.tire import TIRE_MODELS, MagicFormulaCoefficients

PRESET_DIR = Path(__file__).with_name("presets")
GRAVITY_MPS2 = 9.81

_LENGTH = Range(0.0, 10.0, lo_open=True, unit="m")
_HEIGHT = Range(0.0, 5.0, unit="m")
_TAU = Range(0.0, 10.0, lo_open=True, unit="s")
SCHEMA: dict[str, dict[str, Range]] = {
    "mass": {"sprung_kg": Range(0.0, 1e5, lo_open=True, unit="kg"),
             "unsprung_per_wheel_kg": Range(0.0, 1e4, lo_open=True, unit="kg"),
             "yaw_inertia_kgm2": POSITIVE, "roll_inertia_sprung_kgm2": POSITIVE,
             "pitch_inertia_sprung_kgm2": POSITIVE, "wheel_inertia_kgm2": POSITIVE},
    "geometry": {"a_m": _LENGTH, "b_m": _LENGTH, "track_m": _LENGTH, "cg_height_m": _LENGTH,
                 "roll_centre_height_front_m": _HEIGHT, "roll_centre_height_rear_m": _HEIGHT,
                 "wheel_radius_m": Range(0.0, 2.0, lo_open=True, unit="m")},
    "suspension": {"roll_stiffness_front_nm_per_deg": POSITIVE,
                   "roll_stiffness_rear_nm_per_deg": POSITIVE,
                   "spring_rate_front_n_per_m": POSITIVE, "spring_rate_rear_n_per_m": POSITIVE,
                   "damper_front_ns_per_m": NON_NEGATIVE, "damper_rear_ns_per_m": NON_NEGATIVE,
                   "bump_steer_front_deg_per_m": Range(-90.0, 90.0, unit="deg/m"),
                   "bump_steer_rear_deg_per_m": Range(-90.0, 90.0, unit="deg/m")},
    "tire": {"vertical_stiffness_n_per_m": POSITIVE, "vertical_damping_ns_per_m": NON_NEGATIVE,
             "cs_per_fz": POSITIVE, "ca_per_fz": POSITIVE,
             "relaxation_x_front_m": _LENGTH, "relaxation_y_front_m": _LENGTH,
             "relaxation_x_rear_m": _LENGTH, "relaxation_y_rear_m": _LENGTH,
             "low_speed_damping_x_s": NON_NEGATIVE, "low_speed_damping_y_s": NON_NEGATIVE,
             "low_speed_blend_mps": POSITIVE},
    "resistance": {"rolling_coefficient": Range(0.0, 1.0), "drag_coefficient": NON_NEGATIVE,
                   "frontal_area_m2": NON_NEGATIVE, "air_density_kg_m3": NON_NEGATIVE,
                   "rolling_ramp_mps": POSITIVE},
    "actuators": {"tau_drive_s": _TAU, "tau_brake_s": _TAU, "tau_steer_s": _TAU,
                  "regen_limit_nm": NON_NEGATIVE, "regen_fade_mps": POSITIVE},
}
"""Every key of a vehicle preset TOML (besides ``name`` and the optional ``[sensors]``
tables of ``plant.sensors``, checked there) and its admitted range."""


def validate_preset(d: dict[str, Any], path: Path) -> None:
    """Schema check of a parsed preset: every key present, a finite number in range, no
    unknown table or key. Raises InputError naming file, key and expectation."""
    known = {name: set(keys) for name, keys in SCHEMA.items()}
    known[""] = {"name"}
    known["tire"] |= {"model", "magic_formula"}  # the tire model's own table, checked there
    sensors = d.get("sensors")
    known["sensors"] = set(sensors) if isinstance(sensors, dict) else set()
    unknown_keys(d, path, known)  # [sensors] itself is checked by SensorSpec.from_toml
    if "name" in d and not isinstance(d["name"], str):
        raise InputError(f"{path}: name: expected a string, got {d['name']!r}")
    for section, keys in SCHEMA.items():
        for key, rng in keys.items():
            number_at(d, path, section, key, rng)
    g = d["geometry"]
    for key in ("roll_centre_height_front_m", "roll_centre_height_rear_m"):
        if g[key] >= g["cg_height_m"]:
            raise InputError(f"{path}: [geometry] {key}: expected below cg_height_m "
                             f"({g['cg_height_m']!r}), got {g[key]!r}")


class PresetError(ValueError):
    """A preset file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class VehicleParams:
    """All numbers of one car, SI units (degrees only in the TOML file).

    ``a_m``/``b_m`` locate the *vehicle* CG (sprung plus unsprung masses); the sprung
    CG sits ``sprung_cg_forward_m`` ahead of it because the unsprung masses sit on the
    axles. Roll stiffness is per axle and independent of the heave spring rate: the
    anti-roll rate makes up the difference (negative for the paper's soft values).
    """

    name: str
    sprung_kg: float
    unsprung_per_wheel_kg: float
    yaw_inertia_kgm2: float
    roll_inertia_sprung_kgm2: float
    pitch_inertia_sprung_kgm2: float
    wheel_inertia_kgm2: float
    a_m: float
    b_m: float
    track_m: float
    cg_height_m: float
    roll_centre_height_front_m: float
    roll_centre_height_rear_m: float
    wheel_radius_m: float
    roll_stiffness_front_nm_per_rad: float
    roll_stiffness_rear_nm_per_rad: float
    spring_rate_front_n_per_m: float
    spring_rate_rear_n_per_m: float
    damper_front_ns_per_m: float
    damper_rear_ns_per_m: float
    bump_steer_front_rad_per_m: float
    bump_steer_rear_rad_per_m: float
    tire_vertical_stiffness_n_per_m: float
    tire_vertical_damping_ns_per_m: float
    cs_per_fz: float
    ca_per_fz: float
    relaxation_x_front_m: float
    relaxation_y_front_m: float
    relaxation_x_rear_m: float
    relaxation_y_rear_m: float
    low_speed_damping_x_s: float
    low_speed_damping_y_s: float
    low_speed_blend_mps: float
    rolling_coefficient: float
    drag_coefficient: float
    frontal_area_m2: float
    air_density_kg_m3: float
    rolling_ramp_mps: float
    tau_drive_s: float
    tau_brake_s: float
    tau_steer_s: float
    regen_limit_nm: float
    regen_fade_mps: float
    #: the ``[sensors]`` section (None if the file has none: only ideal sensors then)
    sensor_spec: SensorSpec | None = None
    tire_model: str = "magic-formula"
    magic_formula: MagicFormulaCoefficients | None = None
    torque_max_nm: float = limits.TORQUE_MAX_NM
    torque_rate_nm_s: float = limits.TORQUE_RATE_NM_PER_PERIOD / limits.CONTROL_PERIOD_S
    steer_max_rad: float = limits.STEER_MAX_RAD
    steer_rate_rad_s: float = limits.STEER_RATE_RAD_PER_PERIOD / limits.CONTROL_PERIOD_S

    # ---- loading ----
    @classmethod
    def load(cls, name_or_path: str | Path = "default") -> VehicleParams:
        """Load a preset by name ("default", "paper") or a TOML file by path."""
        path = preset_file(name_or_path, PRESET_DIR, "vehicle")
        d = read_toml(path)
        validate_preset(d, path)
        try:
            return cls._from_dict(d, path)
        except KeyError as exc:
            raise PresetError(f"{path}: missing key {exc.args[0]!r}") from exc

    @classmethod
    def _from_dict(cls, d: dict, path: Path) -> VehicleParams:
        m, g, s, t, r, act = (
            d["mass"], d["geometry"], d["suspension"], d["tire"], d["resistance"], d["actuators"]
        )
        deg = math.radians(1.0)
        tire_model, mf = _tire_model(t, path)
        return cls(
            name=d.get("name", path.stem),
            sprung_kg=m["sprung_kg"],
            unsprung_per_wheel_kg=m["unsprung_per_wheel_kg"],
            yaw_inertia_kgm2=m["yaw_inertia_kgm2"],
            roll_inertia_sprung_kgm2=m["roll_inertia_sprung_kgm2"],
            pitch_inertia_sprung_kgm2=m["pitch_inertia_sprung_kgm2"],
            wheel_inertia_kgm2=m["wheel_inertia_kgm2"],
            a_m=g["a_m"],
            b_m=g["b_m"],
            track_m=g["track_m"],
            cg_height_m=g["cg_height_m"],
            roll_centre_height_front_m=g["roll_centre_height_front_m"],
            roll_centre_height_rear_m=g["roll_centre_height_rear_m"],
            wheel_radius_m=g["wheel_radius_m"],
            roll_stiffness_front_nm_per_rad=s["roll_stiffness_front_nm_per_deg"] / deg,
            roll_stiffness_rear_nm_per_rad=s["roll_stiffness_rear_nm_per_deg"] / deg,
            spring_rate_front_n_per_m=s["spring_rate_front_n_per_m"],
            spring_rate_rear_n_per_m=s["spring_rate_rear_n_per_m"],
            damper_front_ns_per_m=s["damper_front_ns_per_m"],
            damper_rear_ns_per_m=s["damper_rear_ns_per_m"],
            bump_steer_front_rad_per_m=s["bump_steer_front_deg_per_m"] * deg,
            bump_steer_rear_rad_per_m=s["bump_steer_rear_deg_per_m"] * deg,
            tire_vertical_stiffness_n_per_m=t["vertical_stiffness_n_per_m"],
            tire_vertical_damping_ns_per_m=t["vertical_damping_ns_per_m"],
            cs_per_fz=t["cs_per_fz"],
            ca_per_fz=t["ca_per_fz"],
            relaxation_x_front_m=t["relaxation_x_front_m"],
            relaxation_y_front_m=t["relaxation_y_front_m"],
            relaxation_x_rear_m=t["relaxation_x_rear_m"],
            relaxation_y_rear_m=t["relaxation_y_rear_m"],
            low_speed_damping_x_s=t["low_speed_damping_x_s"],
            low_speed_damping_y_s=t["low_speed_damping_y_s"],
            low_speed_blend_mps=t["low_speed_blend_mps"],
            rolling_coefficient=r["rolling_coefficient"],
            drag_coefficient=r["drag_coefficient"],
            frontal_area_m2=r["frontal_area_m2"],
            air_density_kg_m3=r["air_density_kg_m3"],
            rolling_ramp_mps=r["rolling_ramp_mps"],
            tau_drive_s=act["tau_drive_s"],
            tau_brake_s=act["tau_brake_s"],
            tau_steer_s=act["tau_steer_s"],
            regen_limit_nm=act["regen_limit_nm"],
            regen_fade_mps=act["regen_fade_mps"],
            sensor_spec=(SensorSpec.from_toml(d["sensors"], path) if "sensors" in d else None),
            tire_model=tire_model,
            magic_formula=mf,
        )

    # ---- derived quantities ----
    @property
    def wheelbase_m(self) -> float:
        return self.a_m + self.b_m

    @property
    def mass_kg(self) -> float:
        """Total mass m = m_s + 4 m_u."""
        return self.sprung_kg + 4.0 * self.unsprung_per_wheel_kg

    @property
    def sprung_cg_forward_m(self) -> float:
        """Sprung CG position ahead of the vehicle CG (unsprung masses sit on the axles)."""
        mu2 = 2.0 * self.unsprung_per_wheel_kg
        a_s = (self.mass_kg * self.a_m - mu2 * self.wheelbase_m) / self.sprung_kg
        return self.a_m - a_s

    @property
    def sprung_a_m(self) -> float:
        return self.a_m - self.sprung_cg_forward_m

    @property
    def sprung_b_m(self) -> float:
        return self.wheelbase_m - self.sprung_a_m

    @property
    def roll_axis_height_m(self) -> float:
        """Roll-axis height under the sprung CG (line through both roll centres)."""
        f, r = self.roll_centre_height_front_m, self.roll_centre_height_rear_m
        return f + (r - f) * self.sprung_a_m / self.wheelbase_m

    @property
    def roll_arm_m(self) -> float:
        """h' = sprung CG height above the roll axis."""
        return self.cg_height_m - self.roll_axis_height_m

    def anti_roll_rate_n_per_m(self, axle: int) -> float:
        """Anti-roll (wheel-pair) rate giving the axle roll stiffness on top of the springs.

        K_phi = (k_spring + 2 k_arb) B^2 / 2; negative when K_phi is below the springs' own.
        """
        k_phi = (self.roll_stiffness_front_nm_per_rad, self.roll_stiffness_rear_nm_per_rad)[axle]
        k_s = (self.spring_rate_front_n_per_m, self.spring_rate_rear_n_per_m)[axle]
        return 0.5 * (2.0 * k_phi / self.track_m**2 - k_s)

    def static_spring_force_n(self, axle: int) -> float:
        """Spring preload per corner carrying the sprung weight at static ride height."""
        lever = self.sprung_b_m if axle == 0 else self.sprung_a_m
        return self.sprung_kg * GRAVITY_MPS2 * lever / (2.0 * self.wheelbase_m)

    def static_wheel_load_n(self, axle: int) -> float:
        return self.static_spring_force_n(axle) + self.unsprung_per_wheel_kg * GRAVITY_MPS2

    def vector(self) -> np.ndarray:
        """The flat parameter vector of the numba kernel (see plant.layout)."""
        p = np.zeros(L.N_PARAM)
        p[L.P_M] = self.mass_kg
        p[L.P_MS] = self.sprung_kg
        p[L.P_MU] = self.unsprung_per_wheel_kg
        p[L.P_IZ] = self.yaw_inertia_kgm2
        p[L.P_IXS] = self.roll_inertia_sprung_kgm2
        p[L.P_IYS] = self.pitch_inertia_sprung_kgm2
        p[L.P_IW] = self.wheel_inertia_kgm2
        p[L.P_A] = self.a_m
        p[L.P_B] = self.b_m
        p[L.P_HALF_TRACK] = 0.5 * self.track_m
        p[L.P_H] = self.cg_height_m
        p[L.P_HRC_F] = self.roll_centre_height_front_m
        p[L.P_HRC_R] = self.roll_centre_height_rear_m
        p[L.P_R] = self.wheel_radius_m
        p[L.P_DXS] = self.sprung_cg_forward_m
        p[L.P_KS_F] = self.spring_rate_front_n_per_m
        p[L.P_KS_R] = self.spring_rate_rear_n_per_m
        p[L.P_CS_F] = self.damper_front_ns_per_m
        p[L.P_CS_R] = self.damper_rear_ns_per_m
        p[L.P_KARB_F] = self.anti_roll_rate_n_per_m(0)
        p[L.P_KARB_R] = self.anti_roll_rate_n_per_m(1)
        p[L.P_KT] = self.tire_vertical_stiffness_n_per_m
        p[L.P_CT] = self.tire_vertical_damping_ns_per_m
        p[L.P_CS_PER_FZ] = self.cs_per_fz
        p[L.P_CA_PER_FZ] = self.ca_per_fz
        p[L.P_SIGX_F] = self.relaxation_x_front_m
        p[L.P_SIGY_F] = self.relaxation_y_front_m
        p[L.P_SIGX_R] = self.relaxation_x_rear_m
        p[L.P_SIGY_R] = self.relaxation_y_rear_m
        p[L.P_DAMP_X] = self.low_speed_damping_x_s
        p[L.P_DAMP_Y] = self.low_speed_damping_y_s
        p[L.P_V_BLEND] = self.low_speed_blend_mps
        p[L.P_F_RR] = self.rolling_coefficient
        p[L.P_AERO] = 0.5 * self.air_density_kg_m3 * self.drag_coefficient * self.frontal_area_m2
        p[L.P_G] = GRAVITY_MPS2
        p[L.P_V_RR] = self.rolling_ramp_mps
        p[L.P_BUMP_F] = self.bump_steer_front_rad_per_m
        p[L.P_BUMP_R] = self.bump_steer_rear_rad_per_m
        p[L.P_TAU_D] = self.tau_drive_s
        p[L.P_TAU_B] = self.tau_brake_s
        p[L.P_TAU_S] = self.tau_steer_s
        p[L.P_T_MAX] = self.torque_max_nm
        p[L.P_T_RATE] = self.torque_rate_nm_s
        p[L.P_S_MAX] = self.steer_max_rad
        p[L.P_S_RATE] = self.steer_rate_rad_s
        p[L.P_REGEN] = self.regen_limit_nm
        p[L.P_REGEN_FADE] = self.regen_fade_mps
        p[L.P_F0_F] = self.static_spring_force_n(0)
        p[L.P_F0_R] = self.static_spring_force_n(1)
        p[L.P_FZ0_F] = self.static_wheel_load_n(0)
        p[L.P_FZ0_R] = self.static_wheel_load_n(1)
        p[L.P_HPRIME] = self.roll_arm_m
        p[L.P_TIRE_MODEL] = TIRE_MODELS.index(self.tire_model)
        if self.magic_formula is not None:
            p[L.P_MF : L.P_MF + len(self.magic_formula.vector())] = self.magic_formula.vector()
        return p


def _tire_model(t: dict, path: Path) -> tuple[str, MagicFormulaCoefficients | None]:
    """The ``[tire] model`` key, validated, and the Magic Formula table it needs."""
    if "model" not in t:
        raise PresetError(f"{path}: [tire] model missing (one of {', '.join(TIRE_MODELS)})")
    model = t["model"]
    if model not in TIRE_MODELS:
        raise PresetError(f"{path}: [tire] model = {model!r} is not one of "
                          f"{', '.join(repr(m) for m in TIRE_MODELS)}")
    table = t.get("magic_formula")
    if table is None:
        if model == "magic-formula":
            raise PresetError(f"{path}: [tire] model = 'magic-formula' needs a "
                              "[tire.magic_formula] table")
        return model, None
    try:
        return model, MagicFormulaCoefficients.from_mapping(table, f"{path}: [tire.magic_formula]")
    except (TypeError, ValueError) as exc:
        raise PresetError(str(exc)) from exc
