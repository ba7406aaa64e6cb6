"""An FMU behind the plant's seam: what :class:`plant.core.PlantCore` uses of a Plant.

:class:`FmuPlant` has ``command``, ``advance``, ``t``, ``dt``, ``state.steer_actuator``,
``sensors()``, ``true_sensors()`` and ``truth()``, so the intake (E2E, limits, fail-safe),
the bus, lockstep, real time and fault injection run unchanged around any FMI 2.0
co-simulation FMU (fmpy as the runtime). Where the map says the FMU has no actuator
dynamics, the rig's actuator model (the same numba functions as the native plant, same
preset) runs in front of the FMU's inputs, one internal step at a time; where it has no
sensor model, the rig's (:mod:`plant.sensors`, ``--sensors``/``--seed``) measures the
FMU's true outputs.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from dbc.types import Sensors
from plant import layout as L  # noqa: N812
from plant.actuators import MODE_FLAGS, steer_step, torque_step
from plant.fmu.mapping import FmuMap, MapError
from plant.fmu.mapping import load as load_map
from plant.fmu.signals import (
    SENSOR_SCALARS,
    SENSOR_WHEELS,
    TRUTH_FALLBACK,
    TRUTH_SCALARS,
    WHEELS,
)
from plant.params import VehicleParams
from plant.sensors import MODES as SENSOR_MODES
from plant.sensors import SensorModel
from plant.sim import _copy_sensors
from plant.stepped import SteppedPlant

DEFAULT_STEP_S = 0.001

# Truth keys the rig's records read, as the native Plant.truth() names them.
_TRUTH_WHEEL_KEYS = {"fx": "fx", "fy": "fy", "fz": "fz", "steer_road": "steer",
                     "slip_ratio": "slip_ratio", "slip_angle": "slip_angle",
                     "slip_ratio_tire": "slip_ratio_tire", "slip_angle_tire": "slip_angle_tire",
                     "motor_torque": "motor_torque", "brake_torque": "brake_torque"}


@dataclass(frozen=True)
class FmuState:
    """What the intake and a caller read of the state: the steering-actuator angles."""

    t: float
    steer_actuator: np.ndarray


class FmuPlant(SteppedPlant):
    """An FMI 2.0 co-simulation FMU as the plant, through a variable map."""

    def __init__(
        self,
        fmu_path: str | Path,
        params: VehicleParams,
        map_path: str | Path | None = None,
        vx0: float = 22.22,
        mu: float = 1.0,
        actuators: str = "hardware",
        sensors: str = "ideal",
        seed: int = 0,
        fmu_map: FmuMap | None = None,
    ) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        if actuators not in MODE_FLAGS:
            raise ValueError(f"actuator mode {actuators!r} not in {sorted(MODE_FLAGS)}")
        if sensors not in SENSOR_MODES:
            raise ValueError(f"sensor mode {sensors!r} not in {list(SENSOR_MODES)}")
        m = fmu_map if fmu_map is not None else load_map(fmu_path, map_path)
        if m.actuators_model == "fmu" and actuators != "hardware" and m.actuator_parameter is None:
            raise MapError(f"map {m.source}: the FMU models its own actuators and has no "
                           f"'actuators' parameter: --actuators {actuators} cannot apply")
        rig_sensors = m.sensors_model == "rig" and sensors == "realistic"
        if rig_sensors and params.sensor_spec is None:
            raise ValueError(f"vehicle {params.name!r} has no [sensors] section: "
                             "realistic sensors need one")
        self.map = m
        self.params = params
        self.mu = float(mu)
        self.actuator_mode = actuators
        self.sensor_mode = sensors
        self.seed = int(seed)
        self.dt = m.step_s if m.step_s is not None else DEFAULT_STEP_S
        self._steps = 0
        self._rig_actuators = m.actuators_model == "rig"
        self._lag, self._rate = MODE_FLAGS[actuators]
        self._p = params.vector()
        self._motor = np.zeros(4)
        self._brake = np.zeros(4)
        self._steer_act = np.zeros(4)
        self._dem_t = np.zeros(4)
        self._dem_s = np.zeros(4)
        self._sensor_model = SensorModel(params.sensor_spec, self.seed) if (
            rig_sensors and params.sensor_spec is not None) else None
        self._sensor_cache: tuple[int, Sensors] | None = None

        self._in_vr = [m.inputs[f"{q}_{w}"].vr for q in ("torque", "steer") for w in WHEELS]
        self._in_factor = np.array(
            [m.inputs[f"{q}_{w}"].factor for q in ("torque", "steer") for w in WHEELS])
        variable = [b for b in m.outputs.values() if b.variable is not None]
        self._out_names = [b.signal for b in variable]
        self._out_vr = [b.vr for b in variable]
        self._out_factor = np.array([b.factor for b in variable])
        self._values: dict[str, float] = {b.signal: b.constant for b in m.outputs.values()
                                          if b.variable is None}
        wheel = [m.outputs[f"wheel_speed_rad_s_{w}"] for w in WHEELS]
        self._omega_vr = [b.vr for b in wheel] if all(b.variable for b in wheel) else []
        self._omega_factor = [b.factor for b in wheel]

        self._unzip = extract(str(fmu_path))
        self._fmu = FMU2Slave(guid=m.guid, unzipDirectory=self._unzip,
                              modelIdentifier=m.model_identifier, instanceName="plant")
        self._fmu.instantiate()
        self._fmu.setupExperiment(startTime=0.0)
        self._fmu.enterInitializationMode()
        values = {"mu": self.mu, "speed_initial": float(vx0)}
        for name, b in m.parameters.items():
            self._fmu.setReal([b.vr], [values[name] / b.factor])
        if m.actuator_parameter is not None:
            # With the rig's actuators in front, the FMU's own are switched off.
            own = "ideal" if self._rig_actuators else actuators
            self._fmu.setString([m.actuator_parameter], [own])
        self._fmu.exitInitializationMode()
        self._closed = False
        self._read()

    def advance(self, duration_s: float) -> None:
        """Integrate ``duration_s`` (a whole number of steps ``dt``)."""
        n = self._whole_steps(duration_s)
        if n == 0:
            return
        fmu = self._fmu
        if self._rig_actuators:
            for k in range(n):
                self._actuator_step()
                self._set_inputs(np.concatenate((self._motor + self._brake, self._steer_act)))
                fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=self.dt)
                self._steps += 1
                if k < n - 1:
                    self._read_wheel_speeds()  # all the actuator model needs in between
            self._read()
            return
        self._set_inputs(np.concatenate((self._dem_t, self._dem_s)))
        if self.map.can_vary_step:
            fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=n * self.dt)
            self._steps += n
        else:
            for _ in range(n):
                fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=self.dt)
                self._steps += 1
        self._read()

    def _actuator_step(self) -> None:
        v = self._values
        omega = np.array([v.get(f"wheel_speed_rad_s_{w}", np.nan) for w in WHEELS]) \
            if self._omega_vr else np.full(4, np.nan)
        _actuators_step(self._motor, self._brake, self._steer_act, self._dem_t, self._dem_s,
                        omega, abs(v["vx_mps"]), self._p, self.dt, self._lag, self._rate)

    def _set_inputs(self, si: np.ndarray) -> None:
        self._fmu.setReal(self._in_vr, list(si / self._in_factor))

    def _read_wheel_speeds(self) -> None:
        if self._omega_vr:
            raw = self._fmu.getReal(self._omega_vr)
            for w, f, x in zip(WHEELS, self._omega_factor, raw, strict=True):
                self._values[f"wheel_speed_rad_s_{w}"] = float(f * x)

    def _read(self) -> None:
        raw = self._fmu.getReal(self._out_vr) if self._out_vr else []
        v = self._values
        for name, x in zip(self._out_names, self._out_factor * np.asarray(raw, dtype=float),
                           strict=True):
            v[name] = float(x)
        if self._rig_actuators:
            for i, w in enumerate(WHEELS):
                v[f"torque_nm_{w}"] = float(self._motor[i] + self._brake[i])
                v[f"steer_rad_{w}"] = float(self._steer_act[i])
                v[f"motor_torque_{w}"] = float(self._motor[i])
                v[f"brake_torque_{w}"] = float(self._brake[i])

    def _wheels(self, name: str) -> np.ndarray:
        v = self._values
        return np.array([v.get(f"{name}_{w}", np.nan) for w in WHEELS])

    @property
    def state(self) -> FmuState:
        return FmuState(t=self.t, steer_actuator=self._wheels("steer_rad"))

    def true_sensors(self) -> Sensors:
        """The FMU's sensor signals as mapped (SI), before the rig's sensor model."""
        v = self._values
        kw: dict = {name: v[name] for name in SENSOR_SCALARS}
        kw |= {name: self._wheels(name) for name in SENSOR_WHEELS}
        return Sensors(**kw)

    def sensors(self) -> Sensors:
        """What the ECU reads: the mapped signals, measured by the rig's sensor model if the
        map gives it the sensors and ``sensors="realistic"`` (one measurement per step)."""
        if self._sensor_model is None:
            return self.true_sensors()
        if self._sensor_cache is None or self._sensor_cache[0] != self._steps:
            self._sensor_cache = (self._steps,
                                  self._sensor_model.measure(self.t, self.true_sensors()))
        return _copy_sensors(self._sensor_cache[1])

    def truth(self) -> dict[str, float | np.ndarray]:
        """Ground truth for logging, in the native plant's keys (NaN where the FMU lacks it)."""
        v = self._values

        def get(name: str, wheel: str = "") -> float:
            key = f"{name}_{wheel}" if wheel else name
            if key in v:
                return v[key]
            alt = TRUTH_FALLBACK.get(name)
            if alt is None:
                return np.nan
            return v.get(f"{alt}_{wheel}" if wheel else alt, np.nan)

        d: dict[str, float | np.ndarray] = {"t": self.t}
        d |= {name: get(name) for name in TRUTH_SCALARS}
        for name, key in _TRUTH_WHEEL_KEYS.items():
            d[key] = np.array([get(name, w) for w in WHEELS])
        d["torque"] = self._wheels("torque_nm")
        d["steer_actuator"] = self._wheels("steer_rad")
        d["wheel_speed"] = self._wheels("wheel_speed_rad_s")
        d["mu"] = self.mu
        d["demand_torque"] = self._dem_t.copy()
        d["demand_steer"] = self._dem_s.copy()
        return d

    def close(self) -> None:
        """Terminate and free the FMU instance, remove its unpacked folder."""
        if self._closed:
            return
        self._closed = True
        try:
            self._fmu.terminate()
            self._fmu.freeInstance()
        finally:
            shutil.rmtree(self._unzip, ignore_errors=True)


@njit(cache=True)
def _actuators_step(motor, brake, steer, dem_t, dem_s, omega, speed, p, dt, lag, rate) -> None:
    """One internal step of the four corners' actuators, as the native model does it
    (regenerative limit from the wheel's rolling speed; the car's speed if none is mapped)."""
    for i in range(4):
        wspeed = abs(omega[i]) * p[L.P_R] if np.isfinite(omega[i]) else speed
        regen = p[L.P_REGEN] * min(1.0, wspeed / p[L.P_REGEN_FADE])
        motor[i], brake[i] = torque_step(motor[i], brake[i], dem_t[i], regen, p[L.P_T_MAX],
                                         p[L.P_T_RATE], p[L.P_TAU_D], p[L.P_TAU_B], dt, lag,
                                         rate)
        steer[i] = steer_step(steer[i], dem_s[i], p[L.P_S_MAX], p[L.P_S_RATE], p[L.P_TAU_S],
                              dt, lag, rate)


__all__ = ["FmuPlant", "FmuState"]
