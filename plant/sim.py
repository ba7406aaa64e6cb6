"""The plant as the rest of the project sees it: commands in, state, sensors, truth out."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from dbc.types import N_SENSOR_CHANNELS, Sensors, sensor_channel, sensors_from_vector
from plant import layout as L  # noqa: N812
from plant.actuators import MODE_FLAGS
from plant.model import run
from plant.params import VehicleParams
from plant.sensors import MODES as SENSOR_MODES
from plant.sensors import SensorModel
from plant.stepped import SteppedPlant


@dataclass(frozen=True)
class PlantState:
    """Snapshot of the plant after the last internal step (SI units, ISO 8855).

    Per-wheel arrays have shape (4,), order FL FR RL RR. ``fx``/``fy`` are wheel-frame
    tire forces (paper sign: positive slip angle gives negative fy); ``steer`` is the
    road-wheel angle including bump steer, ``steer_actuator`` the actuator angle;
    ``torque`` is motor + friction-brake actuator torque; ``susp_travel`` is jounce.
    """

    t: float
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    yaw_rate: float
    roll: float
    roll_rate: float
    pitch: float
    pitch_rate: float
    heave: float
    heave_rate: float
    ax: float
    ay: float
    az: float
    fz: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    slip_ratio: np.ndarray
    slip_angle: np.ndarray
    slip_ratio_tire: np.ndarray
    slip_angle_tire: np.ndarray
    wheel_speed: np.ndarray
    steer: np.ndarray
    steer_actuator: np.ndarray
    susp_travel: np.ndarray
    torque: np.ndarray
    motor_torque: np.ndarray
    brake_torque: np.ndarray
    unsprung_z: np.ndarray


class Plant(SteppedPlant):
    """Nonlinear 4WID-4WIS vehicle, integrated at a fixed internal step ``dt``.

    Starts straight ahead at ``vx0`` in settled equilibrium: wheels rolling without
    slip, suspension and tires deflected by the static weight, actuators at zero.
    ``sensors``: "ideal" (sensors() is the truth) or "realistic" (plant.sensors: the
    parts of the preset's ``[sensors]`` section, seeded with ``seed``).
    """

    def __init__(
        self,
        params: VehicleParams,
        vx0: float = 22.22,
        mu: float = 1.0,
        actuators: str = "hardware",
        dt: float = 0.001,
        sensors: str = "ideal",
        seed: int = 0,
    ) -> None:
        if dt <= 0.0:
            raise ValueError("dt must be positive")
        if sensors not in SENSOR_MODES:
            raise ValueError(f"sensor mode {sensors!r} not in {list(SENSOR_MODES)}")
        if sensors == "realistic" and params.sensor_spec is None:
            raise ValueError(f"vehicle {params.name!r} has no [sensors] section: "
                             "realistic sensors need one")
        self.sensor_mode = sensors
        self.seed = int(seed)
        self._sensor_model = (SensorModel(params.sensor_spec, self.seed)
                              if sensors == "realistic" and params.sensor_spec else None)
        self._vector = np.zeros(N_SENSOR_CHANNELS)  # sensor_vector() at step _vector_steps
        self._true_vector = np.zeros(N_SENSOR_CHANNELS)
        self._vector_steps = -1
        self.params = params
        self.dt = float(dt)
        self.mu = float(mu)
        self.actuator_mode = actuators
        self._p = params.vector()
        self._s = np.zeros(L.N_STATE)
        self._s[L.VX] = vx0
        self._s[L.OMEGA : L.OMEGA + 4] = vx0 / params.wheel_radius_m
        self._o = np.zeros(L.N_OUT)
        self._dem_t = np.zeros(4)
        self._dem_s = np.zeros(4)
        self._steps = 0
        self._state_cache: PlantState | None = None
        # corner geometry for jounce and bump steer (constant: computed once)
        self._corner_x = np.array([params.a_m, params.a_m, -params.b_m, -params.b_m]) \
            - params.sprung_cg_forward_m
        self._corner_y = 0.5 * params.track_m * np.array([1.0, -1.0, 1.0, -1.0])
        self._bump_gain = np.array([-1.0, 1.0, -1.0, 1.0]) * np.array(
            [params.bump_steer_front_rad_per_m] * 2 + [params.bump_steer_rear_rad_per_m] * 2)
        run(self._s, self._p, self._dem_t, self._dem_s, self.mu, True, True, 0.0, 0, self._o)
        self._outputs_at_rest()

    def _outputs_at_rest(self) -> None:
        """Fill the outputs for t = 0 without integrating (static loads, zero forces)."""
        p = self.params
        self._o[L.O_FZ : L.O_FZ + 2] = p.static_wheel_load_n(0)
        self._o[L.O_FZ + 2 : L.O_FZ + 4] = p.static_wheel_load_n(1)

    @property
    def actuator_mode(self) -> str:
        return self._mode

    @actuator_mode.setter
    def actuator_mode(self, mode: str) -> None:
        if mode not in MODE_FLAGS:
            raise ValueError(f"actuator mode {mode!r} not in {sorted(MODE_FLAGS)}")
        self._mode = mode
        self._lag, self._rate = MODE_FLAGS[mode]

    def advance(self, duration_s: float) -> None:
        """Integrate ``duration_s`` (a whole number of internal steps)."""
        n = self._whole_steps(duration_s)
        if n:
            run(self._s, self._p, self._dem_t, self._dem_s, self.mu, self._lag, self._rate,
                self.dt, n, self._o)
            self._steps += n
            self._state_cache = None

    @property
    def state(self) -> PlantState:
        """The state after the last step (built once per step; treat it as read-only)."""
        if self._state_cache is None:
            self._state_cache = self._build_state()
        return self._state_cache

    def _build_state(self) -> PlantState:
        # One private copy of the state and output vectors; the per-wheel fields are views
        # of it (the snapshot owns them: later steps never change a built state).
        s, o = self._s.copy(), self._o.copy()
        susp = s[L.ZU : L.ZU + 4] - (s[L.HEAVE] + self._corner_y * s[L.ROLL]
                                     - self._corner_x * s[L.PITCH])
        steer_act = s[L.STEER_ACT : L.STEER_ACT + 4]
        motor, brake = s[L.MOTOR : L.MOTOR + 4], s[L.BRAKE : L.BRAKE + 4]
        state = object.__new__(PlantState)
        # the fields in declaration order, set at once (what the frozen __init__ does one
        # by one; tested equal)
        state.__dict__.update(
            t=self.t, x=s[L.X], y=s[L.Y], yaw=s[L.YAW], vx=s[L.VX], vy=s[L.VY],
            yaw_rate=s[L.YAW_RATE], roll=s[L.ROLL], roll_rate=s[L.ROLL_RATE],
            pitch=s[L.PITCH], pitch_rate=s[L.PITCH_RATE], heave=s[L.HEAVE],
            heave_rate=s[L.HEAVE_RATE], ax=o[L.O_AX], ay=o[L.O_AY], az=o[L.O_AZ],
            fz=o[L.O_FZ : L.O_FZ + 4], fx=o[L.O_FX : L.O_FX + 4], fy=o[L.O_FY : L.O_FY + 4],
            slip_ratio=o[L.O_KAPPA : L.O_KAPPA + 4], slip_angle=o[L.O_ALPHA : L.O_ALPHA + 4],
            slip_ratio_tire=o[L.O_KAPPA_T : L.O_KAPPA_T + 4],
            slip_angle_tire=o[L.O_ALPHA_T : L.O_ALPHA_T + 4],
            wheel_speed=s[L.OMEGA : L.OMEGA + 4], steer=steer_act + self._bump_gain * susp,
            steer_actuator=steer_act, susp_travel=susp, torque=motor + brake,
            motor_torque=motor, brake_torque=brake, unsprung_z=s[L.ZU : L.ZU + 4],
        )
        return state

    def _build_state_reference(self) -> PlantState:
        """The same snapshot field by field through the dataclass (the oracle of
        ``_build_state``)."""
        s, o = self._s, self._o
        q = lambda i: s[i : i + 4].copy()  # noqa: E731
        w = lambda i: o[i : i + 4].copy()  # noqa: E731
        return PlantState(
            t=self.t, x=s[L.X], y=s[L.Y], yaw=s[L.YAW], vx=s[L.VX], vy=s[L.VY],
            yaw_rate=s[L.YAW_RATE], roll=s[L.ROLL], roll_rate=s[L.ROLL_RATE],
            pitch=s[L.PITCH], pitch_rate=s[L.PITCH_RATE], heave=s[L.HEAVE],
            heave_rate=s[L.HEAVE_RATE], ax=o[L.O_AX], ay=o[L.O_AY], az=o[L.O_AZ],
            fz=w(L.O_FZ), fx=w(L.O_FX), fy=w(L.O_FY), slip_ratio=w(L.O_KAPPA),
            slip_angle=w(L.O_ALPHA), slip_ratio_tire=w(L.O_KAPPA_T),
            slip_angle_tire=w(L.O_ALPHA_T), wheel_speed=q(L.OMEGA),
            steer=self._road_steer(), steer_actuator=q(L.STEER_ACT), susp_travel=self._susp(),
            torque=q(L.MOTOR) + q(L.BRAKE), motor_torque=q(L.MOTOR), brake_torque=q(L.BRAKE),
            unsprung_z=q(L.ZU),
        )

    def _susp(self) -> np.ndarray:
        """Jounce of each corner from the current state (compression positive)."""
        s = self._s
        zb = s[L.HEAVE] + self._corner_y * s[L.ROLL] - self._corner_x * s[L.PITCH]
        return s[L.ZU : L.ZU + 4] - zb

    def _road_steer(self) -> np.ndarray:
        return self._s[L.STEER_ACT : L.STEER_ACT + 4] + self._bump_gain * self._susp()

    def true_sensors(self) -> Sensors:
        """The sensor signals without any measurement error (what ideal sensors read)."""
        st = self.state
        return Sensors(
            ax_mps2=st.ax, ay_mps2=st.ay, az_mps2=st.az, yaw_rate_rad_s=st.yaw_rate,
            roll_rate_rad_s=st.roll_rate, pitch_rate_rad_s=st.pitch_rate, roll_rad=st.roll,
            pitch_rad=st.pitch, heading_rad=st.yaw, vx_mps=st.vx, vy_mps=st.vy, x_m=st.x,
            y_m=st.y, wheel_speed_rad_s=st.wheel_speed, steer_rad=st.steer_actuator,
            susp_travel_m=st.susp_travel, torque_nm=st.torque, wheel_load_n=st.fz,
        )

    def sensors(self) -> Sensors:
        """What the ECU reads now: the truth, or the realistic sensor model's frame.

        One measurement per plant time: repeated calls without advance() in between
        return the same values (and draw no new noise).
        """
        if self._sensor_model is None:
            return self.true_sensors()
        return sensors_from_vector(self.sensor_vector())

    def sensor_vector(self) -> np.ndarray:
        """``sensors()`` as the flat vector of ``dbc.types`` (the sensor encoder's input),
        computed once per plant time like ``sensors()`` (the two share the measurement).

        The array is the plant's own and is overwritten after the next ``advance``: read
        it, do not keep it.
        """
        if self._vector_steps != self._steps:
            if self._sensor_model is None:
                _true_sensor_vector(self._s, self._o, self._corner_x, self._corner_y,
                                    self._vector)
            else:
                _true_sensor_vector(self._s, self._o, self._corner_x, self._corner_y,
                                    self._true_vector)
                self._sensor_model.measure_vector(self.t, self._true_vector, self._vector)
            self._vector_steps = self._steps
        return self._vector

    def warm_up(self) -> None:
        """Load the sensor model's compiled paths off the schedule (``SensorModel.warm_up``,
        on a copy: the run's measurements and draws are not touched)."""
        if self._sensor_model is not None:
            truth = np.empty_like(self._true_vector)
            _true_sensor_vector(self._s, self._o, self._corner_x, self._corner_y, truth)
            self._sensor_model.warm_up(truth, np.empty_like(self._vector))

    def truth_into(self, out: np.ndarray) -> None:
        """``truth()`` as one flat float row of ``TRUTH_LAYOUT`` into ``out`` (a row of a
        record table: no objects per call; the same values, tested equal)."""
        _truth_vector(self._s, self._o, self._corner_x, self._corner_y, self._bump_gain,
                      self.t, self.mu, self._dem_t, self._dem_s, out)

    def truth(self) -> dict[str, float | np.ndarray]:
        """Ground truth for logging: every state and per-wheel force, slip and load."""
        st = self.state
        d: dict[str, float | np.ndarray] = dict(st.__dict__)
        d["mu"] = self.mu
        d["friction_torque"] = self._o[L.O_FRICTION : L.O_FRICTION + 4].copy()
        d["demand_torque"] = self._dem_t.copy()
        d["demand_steer"] = self._dem_s.copy()
        return d


#: ``Plant.truth()``'s keys in its order with their widths (0: a scalar), the layout of
#: ``Plant.truth_into``'s row.
TRUTH_LAYOUT: tuple[tuple[str, int], ...] = (
    ("t", 0), ("x", 0), ("y", 0), ("yaw", 0), ("vx", 0), ("vy", 0), ("yaw_rate", 0),
    ("roll", 0), ("roll_rate", 0), ("pitch", 0), ("pitch_rate", 0), ("heave", 0),
    ("heave_rate", 0), ("ax", 0), ("ay", 0), ("az", 0), ("fz", 4), ("fx", 4), ("fy", 4),
    ("slip_ratio", 4), ("slip_angle", 4), ("slip_ratio_tire", 4), ("slip_angle_tire", 4),
    ("wheel_speed", 4), ("steer", 4), ("steer_actuator", 4), ("susp_travel", 4),
    ("torque", 4), ("motor_torque", 4), ("brake_torque", 4), ("unsprung_z", 4), ("mu", 0),
    ("friction_torque", 4), ("demand_torque", 4), ("demand_steer", 4),
)
TRUTH_WIDTH = sum(max(w, 1) for _, w in TRUTH_LAYOUT)


@njit(cache=True)
def _truth_vector(s: np.ndarray, o: np.ndarray, corner_x: np.ndarray, corner_y: np.ndarray,
                  bump_gain: np.ndarray, t: float, mu: float, dem_t: np.ndarray,
                  dem_s: np.ndarray, out: np.ndarray) -> None:
    """``Plant.truth()`` flat in ``TRUTH_LAYOUT`` order: the same operations as
    ``PlantState``'s fields (bit-identical, tested)."""
    out[0] = t
    out[1] = s[L.X]
    out[2] = s[L.Y]
    out[3] = s[L.YAW]
    out[4] = s[L.VX]
    out[5] = s[L.VY]
    out[6] = s[L.YAW_RATE]
    out[7] = s[L.ROLL]
    out[8] = s[L.ROLL_RATE]
    out[9] = s[L.PITCH]
    out[10] = s[L.PITCH_RATE]
    out[11] = s[L.HEAVE]
    out[12] = s[L.HEAVE_RATE]
    out[13] = o[L.O_AX]
    out[14] = o[L.O_AY]
    out[15] = o[L.O_AZ]
    for i in range(4):
        zb = s[L.HEAVE] + corner_y[i] * s[L.ROLL]
        susp = s[L.ZU + i] - (zb - corner_x[i] * s[L.PITCH])
        act = s[L.STEER_ACT + i]
        out[16 + i] = o[L.O_FZ + i]
        out[20 + i] = o[L.O_FX + i]
        out[24 + i] = o[L.O_FY + i]
        out[28 + i] = o[L.O_KAPPA + i]
        out[32 + i] = o[L.O_ALPHA + i]
        out[36 + i] = o[L.O_KAPPA_T + i]
        out[40 + i] = o[L.O_ALPHA_T + i]
        out[44 + i] = s[L.OMEGA + i]
        out[48 + i] = act + bump_gain[i] * susp
        out[52 + i] = act
        out[56 + i] = susp
        out[60 + i] = s[L.MOTOR + i] + s[L.BRAKE + i]
        out[64 + i] = s[L.MOTOR + i]
        out[68 + i] = s[L.BRAKE + i]
        out[72 + i] = s[L.ZU + i]
        out[77 + i] = o[L.O_FRICTION + i]
        out[81 + i] = dem_t[i]
        out[85 + i] = dem_s[i]
    out[76] = mu


_C_SCALARS = tuple(sensor_channel(f) for f in (
    "ax_mps2", "ay_mps2", "az_mps2", "yaw_rate_rad_s", "roll_rate_rad_s", "pitch_rate_rad_s",
    "roll_rad", "pitch_rad", "heading_rad", "vx_mps", "vy_mps", "x_m", "y_m"))
_C_AX, _C_AY, _C_AZ, _C_R, _C_P, _C_Q, _C_ROLL, _C_PITCH, _C_YAW, _C_VX, _C_VY, _C_X, _C_Y = \
    _C_SCALARS
_C_OMEGA = sensor_channel("wheel_speed_rad_s", 0)
_C_STEER = sensor_channel("steer_rad", 0)
_C_SUSP = sensor_channel("susp_travel_m", 0)
_C_TORQUE = sensor_channel("torque_nm", 0)
_C_FZ = sensor_channel("wheel_load_n", 0)


@njit(cache=True)
def _true_sensor_vector(s: np.ndarray, o: np.ndarray, corner_x: np.ndarray,
                        corner_y: np.ndarray, out: np.ndarray) -> None:
    """``Plant.true_sensors`` as the flat vector, from the state and output vectors: the
    same operations as ``PlantState``'s fields (bit-identical, tested)."""
    out[_C_AX] = o[L.O_AX]
    out[_C_AY] = o[L.O_AY]
    out[_C_AZ] = o[L.O_AZ]
    out[_C_R] = s[L.YAW_RATE]
    out[_C_P] = s[L.ROLL_RATE]
    out[_C_Q] = s[L.PITCH_RATE]
    out[_C_ROLL] = s[L.ROLL]
    out[_C_PITCH] = s[L.PITCH]
    out[_C_YAW] = s[L.YAW]
    out[_C_VX] = s[L.VX]
    out[_C_VY] = s[L.VY]
    out[_C_X] = s[L.X]
    out[_C_Y] = s[L.Y]
    for i in range(4):
        out[_C_OMEGA + i] = s[L.OMEGA + i]
        out[_C_STEER + i] = s[L.STEER_ACT + i]
        zb = s[L.HEAVE] + corner_y[i] * s[L.ROLL]
        out[_C_SUSP + i] = s[L.ZU + i] - (zb - corner_x[i] * s[L.PITCH])
        out[_C_TORQUE + i] = s[L.MOTOR + i] + s[L.BRAKE + i]
        out[_C_FZ + i] = o[L.O_FZ + i]


def _copy_sensors(s: Sensors) -> Sensors:
    return Sensors(
        ax_mps2=s.ax_mps2, ay_mps2=s.ay_mps2, az_mps2=s.az_mps2, yaw_rate_rad_s=s.yaw_rate_rad_s,
        roll_rate_rad_s=s.roll_rate_rad_s, pitch_rate_rad_s=s.pitch_rate_rad_s,
        roll_rad=s.roll_rad, pitch_rad=s.pitch_rad, heading_rad=s.heading_rad, vx_mps=s.vx_mps,
        vy_mps=s.vy_mps, x_m=s.x_m, y_m=s.y_m, wheel_speed_rad_s=s.wheel_speed_rad_s.copy(),
        steer_rad=s.steer_rad.copy(), susp_travel_m=s.susp_travel_m.copy(),
        torque_nm=s.torque_nm.copy(), wheel_load_n=s.wheel_load_n.copy(),
    )
