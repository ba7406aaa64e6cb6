"""What one SIL run is: maneuver, controller options, vehicle, actuators, sensors, mode, faults."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from dbc.validate import Range
from sil.scenario.speeds import default_speed_kmh

RUN_DURATION_S = Range(0.0, 3600.0, lo_open=True, unit="s")
"""A free-length run's simulated time: up to an hour's soak. The course is built on a 1 cm
grid before the run starts (an hour's circle at 200 km/h: 2e6 path points, about 1.3 GB
while it is built), so a longer one would exhaust the memory instead of running."""


@dataclass(frozen=True)
class RunConfig:
    maneuver: str = "dlc"
    constraint: str = "afv"
    load: str = "ltrpz"
    objective: str = "jd"
    steering: str = "ff"
    #: eq. (24) actuator-lag compensation: "auto" (with jd only), "on", "off"
    compensation: str = "auto"
    #: None (the default): the maneuver's own speed (80 km/h; 60 for the circle), set on
    #: construction, so a built config always holds a number
    speed_kmh: float = None  # type: ignore[assignment]
    mu: float = 1.0
    vehicle: str = "default"
    actuators: str = "hardware"
    #: the actuator model the ECU is told to assume (``--actuator-model``); None: the
    #: plant's ``actuators``, so the ECU compensates exactly the dynamics the car has
    ecu_actuators: str | None = None
    mode: str = "realtime"
    budget_ms: float = 10.0
    faults: tuple[str, ...] = field(default_factory=tuple)
    sensors: str = "realistic"
    seed: int = 0
    # simulated time [s] for maneuvers of free length (circle, step-yaw); None: the default
    duration_s: float | None = None
    #: ECU calibration preset or TOML path; "" uses the vehicle preset's own calibration
    calibration: str = ""
    plant_fmu: str | None = None  # an FMI 2.0 co-simulation FMU in place of the native plant
    fmu_map: str | None = None  # its variable map (TOML); None: our own export's names

    def __post_init__(self) -> None:
        if self.speed_kmh is None:
            object.__setattr__(self, "speed_kmh", default_speed_kmh(self.maneuver))

    @property
    def speed_mps(self) -> float:
        return self.speed_kmh / 3.6

    def options(self) -> dict[str, str]:
        return {"load": self.load, "objective": self.objective, "constraint": self.constraint,
                "steering": self.steering, "compensation": self.compensation}

    @property
    def ecu_actuator_model(self) -> str:
        """The actuator model declared to the ECU (its calibration's actuator section)."""
        return self.ecu_actuators or self.actuators

    def ecu_args(self) -> list[str]:
        return ["--load", self.load, "--objective", self.objective, "--constraint",
                self.constraint, "--steering", self.steering, "--compensation",
                self.compensation, "--calibration", self._calibration(),
                "--actuator-model", self.ecu_actuator_model, "--budget-ms", str(self.budget_ms)]

    def ecu_calibration(self):  # -> ecu.calibration.Calibration
        """The ECU's calibration for this run, with its declared actuator model."""
        from ecu.calibration import Calibration

        return Calibration.load(self._calibration()).declare_actuators(self.ecu_actuator_model)

    def plant_args(self) -> list[str]:
        return ["--vehicle", self.vehicle, "--speed-kmh", str(self.speed_kmh), "--mu",
                str(self.mu), "--actuators", self.actuators, "--sensors", self.sensors,
                "--seed", str(self.seed), *self._fmu_args()]

    def _fmu_args(self) -> list[str]:
        if not self.plant_fmu:
            return []
        args = ["--fmu", self.plant_fmu]
        return args + (["--fmu-map", self.fmu_map] if self.fmu_map else [])

    def _calibration(self) -> str:
        # The ECU's calibration has the same preset names as the plant; for a custom
        # vehicle file the ECU keeps its default calibration (a deliberate mismatch).
        if self.calibration:
            return self.calibration
        return self.vehicle if self.vehicle in ("default", "paper") else "default"

    def as_dict(self) -> dict:
        d = asdict(self)
        d["faults"] = list(self.faults)
        return d
