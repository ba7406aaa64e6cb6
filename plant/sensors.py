"""What the car's sensor units measure: seeded, reproducible models of real parts.

Every analogue channel (IMU, INS, suspension travel, steer angle, torque, wheel load) is

    y = truth + b + d(t) + w,   then rounded to the part's resolution

with ``b`` a per-run bias drawn once, N(0, bias_sigma); ``d`` a first-order Gauss-Markov
drift, d_k = phi d_{k-1} + drift_sigma sqrt(1 - phi^2) n_k, phi = exp(-dt / drift_tau),
started from its stationary distribution N(0, drift_sigma) (so the statistics hold from
t = 0); ``w`` white noise, N(0, white_sigma) per sample. For the IMU the white sigma comes
from the datasheet's noise density and the output filter's bandwidth,
sigma = density * sqrt(pi/2 * bandwidth) (equivalent noise bandwidth of a first-order
filter). The IMU unit removes gravity with the INS attitude, so an attitude error e leaks
g e into the horizontal accelerations (ax gets +g e_pitch, ay gets -g e_roll). The INS
turns its (accurate, GNSS-aided) ground-frame velocity into the vehicle frame with its
heading, so a heading error e_h also rotates the velocity: vx gets +e_h vy, vy gets
-e_h vx (the course angle stays right, the sideslip carries the heading error).

Wheel speeds come from an active wheel-speed sensor over a tone wheel of ``teeth`` teeth
(each tooth edge at j 2 pi / Z plus a fixed per-tooth pitch error), its edges time-stamped
by the ECU's capture timer (``timer_resolution_s``). ``method = "period"`` (M/T): speed =
edges since the last reported edge x nominal pitch / time between those two edges; with no
edge in a window the speed is held but never above pitch / (time since the last edge),
so it decays to zero for a stopped wheel. ``method = "count"``: edges in the window x pitch /
window, the plain counter (quantised to 2 pi / (Z window), 13 rad/s for 48 teeth at 10 ms).
The wheel angle between two samples is integrated with the trapezoid rule and the edges
placed by linear interpolation (constant speed within one 10 ms window).

Same spec and seed give identical frames; the model draws its randomness from one numpy
``Generator`` in a fixed order. Values come from the ``[sensors]`` section of the preset
TOML (docs/plant.md names the parts); a bad key, type or negative sigma raises
:class:`SensorConfigError` naming the file and key.

This module is the model (:class:`SensorModel`: the draws, the state, the per-field
``measure`` and the flat-vector ``measure_vector`` paths, tested equal); the ``[sensors]``
schema is ``plant.sensor_spec`` and the compiled per-sample arithmetic with its readable
forms ``plant.sensor_kernels``. Their names are importable from here as before.
"""

from __future__ import annotations

import copy
import math

import numpy as np

from dbc.types import Sensors
from plant.sensor_kernels import (
    _ARRAYS,
    _MODEL_CHANNELS,
    _N,
    _NORMALS_PER_BLOCK,
    _SCALARS,
    _WHEEL_SPEED,
    GRAVITY_MPS2,
    _analogue,
    _analogue_reference,
    _encoder_step,
    _measure_step,
)
from plant.sensor_spec import (
    _GROUPS,
    ChannelSpec,
    SensorConfigError,
    SensorSpec,
    WheelSpeedSpec,
)

__all__ = [
    "GRAVITY_MPS2",
    "MODES",
    "_N",
    "_NORMALS_PER_BLOCK",
    "ChannelSpec",
    "SensorConfigError",
    "SensorModel",
    "SensorSpec",
    "WheelSpeedSpec",
    "_analogue",
    "_analogue_reference",
]

MODES = ("ideal", "realistic")


class SensorModel:
    """The realistic sensors of one run: call :meth:`measure` once per publication.

    Pure and seeded: the output depends only on the spec, the seed and the sequence of
    (time, truth) it is given.
    """

    def __init__(self, spec: SensorSpec, seed: int = 0) -> None:
        self.spec = spec
        self.seed = int(seed)
        groups = {name: getattr(spec, g) for g, (_, names, _) in _GROUPS.items()
                  for name in names}
        per = [groups[n] for n in _SCALARS] + [groups[n] for n in _ARRAYS for _ in range(4)]
        self._white = np.array([c.sample_sigma for c in per])
        self._drift_sigma = np.array([c.drift_sigma for c in per])
        self._tau = np.array([c.drift_tau_s if c.drift_tau_s > 0.0 else 1.0 for c in per])
        self._res = np.array([c.resolution for c in per])
        self._quantised = self._res > 0.0
        self._res_safe = np.where(self._quantised, self._res, 1.0)
        self._pitch = spec.wheel_speed.pitch_rad
        self._dt_cached = -1.0
        self._phi = np.zeros(_N)
        self._q = np.zeros(_N)
        self._bias_sigma = np.array([c.bias_sigma for c in per])
        self.reset()

    def reset(self) -> None:
        """Back to the state after construction (same seed: the same run again)."""
        ws = self.spec.wheel_speed
        self._rng = np.random.default_rng(self.seed)
        # fixed per-run draws, in this order: biases, drift start, tooth-pitch errors
        self._bias = self._bias_sigma * self._rng.standard_normal(_N)
        self._drift = self._drift_sigma * self._rng.standard_normal(_N)
        self._tooth_error = ws.tooth_pitch_error_sigma_rad * self._rng.standard_normal(
            (4, ws.teeth))
        self._errs = self._tooth_error.tolist()  # per wheel, per tooth [rad]
        self._block = np.empty(0)  # normals drawn ahead (see _normals)
        self._block_pos = 0
        self._t_last: float | None = None
        # per wheel (arrays the encoder kernel updates in place): accumulated angle,
        # starting half a pitch past edge 0; last true speed; reported speed; last edge
        # passed (index, timer stamp); last reported edge (index, stamp)
        self._angle = np.full(4, 0.5 * self._pitch)
        self._omega_last = np.zeros(4)
        self._omega_out = np.zeros(4)
        self._edge_index = np.zeros(4, dtype=np.int64)
        self._edge_time = np.full(4, math.nan)
        self._ref_index = np.zeros(4, dtype=np.int64)
        self._ref_time = np.full(4, math.nan)

    # ---- one publication ----
    def _time_step(self, t_s: float) -> float:
        """The time since the last publication, with the bias-drift factors for it."""
        dt = 0.0 if self._t_last is None else round(t_s - self._t_last, 12)
        if dt < 0.0:
            raise ValueError(f"sensor time went backwards: {t_s} after {self._t_last}")
        if dt != self._dt_cached:
            self._phi = np.exp(-dt / self._tau)
            self._q = self._drift_sigma * np.sqrt(1.0 - self._phi * self._phi)
            self._dt_cached = dt
        return dt

    def measure(self, t_s: float, truth: Sensors) -> Sensors:
        """The measured frame at time ``t_s`` for the true values ``truth``."""
        dt = self._time_step(t_s)
        n = self._normals()
        t = truth
        y_true = np.empty(_N)  # the truth in the channel order of _SCALARS, _ARRAYS
        y_true[:13] = (t.ax_mps2, t.ay_mps2, t.az_mps2, t.yaw_rate_rad_s, t.roll_rate_rad_s,
                       t.pitch_rate_rad_s, t.roll_rad, t.pitch_rad, t.heading_rad, t.vx_mps,
                       t.vy_mps, t.x_m, t.y_m)
        y_true[13:17] = t.susp_travel_m
        y_true[17:21] = t.steer_rad
        y_true[21:25] = t.torque_nm
        y_true[25:29] = t.wheel_load_n
        y = _analogue(y_true, n, self._bias, self._drift, self._phi, self._q, self._white,
                      self._quantised, self._res_safe, dt > 0.0)
        omega = self._wheel_speeds(t_s, dt, np.asarray(t.wheel_speed_rad_s, dtype=float))
        v = y.tolist()
        self._t_last = t_s
        return Sensors(
            ax_mps2=v[0], ay_mps2=v[1], az_mps2=v[2], yaw_rate_rad_s=v[3],
            roll_rate_rad_s=v[4], pitch_rate_rad_s=v[5], roll_rad=v[6], pitch_rad=v[7],
            heading_rad=v[8], vx_mps=v[9], vy_mps=v[10], x_m=v[11], y_m=v[12],
            susp_travel_m=y[13:17], steer_rad=y[17:21], torque_nm=y[21:25],
            wheel_load_n=y[25:29], wheel_speed_rad_s=omega,
        )

    def measure_vector(self, t_s: float, truth: np.ndarray, out: np.ndarray) -> None:
        """``measure`` on flat vectors (``dbc.types`` channel order): the measured frame of
        the true values ``truth`` into ``out`` (the same values and draws; tested equal).
        After the first sample one compiled call (``_measure_step``) does it all."""
        dt = self._time_step(t_s)
        n = self._normals()
        if self._t_last is not None and dt > 0.0:
            ws = self.spec.wheel_speed
            _measure_step(truth, out, _MODEL_CHANNELS, _WHEEL_SPEED.start, n, self._bias,
                          self._drift, self._phi, self._q, self._white, self._quantised,
                          self._res_safe, self._angle, self._omega_last, self._omega_out,
                          self._edge_index, self._edge_time, self._ref_index, self._ref_time,
                          self._tooth_error, self._pitch, ws.method == "count", ws.window_s,
                          ws.timer_resolution_s, t_s, dt)
            self._t_last = t_s
            return
        self.measure_vector_reference(t_s, dt, n, truth, out)

    def warm_up(self, truth: np.ndarray, out: np.ndarray) -> None:
        """Load the compiled per-sample path (``_measure_step``) before the run: on a
        throw-away copy of this model, two samples one period apart. Its first real use
        is the second publication, where loading it delayed that burst by tens of
        milliseconds, inside the schedule; this model's own draws are untouched."""
        twin = copy.deepcopy(self)
        twin.reset()
        twin.measure_vector(0.0, truth, out)
        twin.measure_vector(0.01, truth, out)

    def measure_vector_reference(self, t_s: float, dt: float, n: np.ndarray,
                                 truth: np.ndarray, out: np.ndarray) -> None:
        """``measure_vector`` after its time step and normals, by the analogue kernel and
        the wheel-speed path called one by one (readable; the oracle of ``_measure_step``)."""
        perm = _MODEL_CHANNELS
        y = _analogue(truth[perm], n, self._bias, self._drift, self._phi, self._q, self._white,
                      self._quantised, self._res_safe, dt > 0.0)
        out[perm] = y
        out[_WHEEL_SPEED] = self._wheel_speeds(t_s, dt, truth[_WHEEL_SPEED])
        self._t_last = t_s

    def _normals(self) -> np.ndarray:
        """The next 2 x _N standard normals of the run's generator (drift, then white).

        Drawn ahead in blocks: a Generator's normals are a stream, so a block of B draws
        of 2 _N holds the values of B draws one at a time (tested), for one call per block.
        """
        i = self._block_pos
        if i >= self._block.size:
            self._block = self._rng.standard_normal(_NORMALS_PER_BLOCK * 2 * _N)
            i = 0
        self._block_pos = i + 2 * _N
        return self._block[i : i + 2 * _N]

    # ---- wheel-speed sensor and its evaluation in the ECU ----
    def _stamp(self, t: float) -> float:
        r = self.spec.wheel_speed.timer_resolution_s
        return math.floor(t / r + 1e-9) * r if r > 0.0 else t

    def _edge_angle(self, wheel: int, j: int) -> float:
        return j * self._pitch + self._errs[wheel][j % self.spec.wheel_speed.teeth]

    def _wheel_speeds(self, t_s: float, dt: float, omega_true: np.ndarray) -> np.ndarray:
        if self._t_last is None or dt <= 0.0:
            return self._wheel_speeds_reference(t_s, dt, omega_true)
        ws = self.spec.wheel_speed
        om = np.array(omega_true, dtype=np.float64)
        _encoder_step(self._angle, self._omega_last, om, self._omega_out, self._edge_index,
                      self._edge_time, self._ref_index, self._ref_time, self._tooth_error,
                      self._pitch, ws.method == "count", ws.window_s, ws.timer_resolution_s,
                      t_s, dt)
        self._omega_last[:] = om
        return self._omega_out.copy()

    def _wheel_speeds_reference(self, t_s: float, dt: float, omega_true: np.ndarray) -> np.ndarray:
        """The encoder and its evaluation wheel by wheel in Python (the readable form and
        the oracle of the kernel ``_wheel_speeds`` uses after the first sample)."""
        ws = self.spec.wheel_speed
        out = self._omega_out
        om = [float(v) for v in omega_true]
        if self._t_last is None:
            # first sample: the unit has been running before; its last edge and the reported
            # speed are those of the car rolling at its initial speed
            for w in range(4):
                out[w] = om[w]
                if om[w] != 0.0:
                    # the edge crossed last: edge 0 going forward, edge 1 going backward
                    edge = self._edge_angle(w, 0 if om[w] > 0.0 else 1)
                    back = (self._angle[w] - edge) / om[w]
                    self._ref_time[w] = self._edge_time[w] = self._stamp(t_s - back)
            self._omega_last[:] = om
            return np.array(out)
        if dt <= 0.0:
            return np.array(out)
        p, z, t0 = self._pitch, ws.teeth, t_s - dt
        for w in range(4):
            errs = self._errs[w]
            a0 = self._angle[w]
            a1 = a0 + 0.5 * (self._omega_last[w] + om[w]) * dt
            self._angle[w] = a1
            j = j0 = self._edge_index[w]
            if a1 > a0:  # forward: edges j+1, j+2, ... up to a1
                while (j + 1) * p + errs[(j + 1) % z] <= a1:
                    j += 1
                crossed = j  # the edge passed last
            elif a1 < a0:  # backward (the sensor detects the direction): edges j, j-1, ...
                while j * p + errs[j % z] > a1:
                    j -= 1
                crossed = j + 1
            count = j - j0
            if count:
                ang = crossed * p + errs[crossed % z]
                self._edge_time[w] = self._stamp(t0 + dt * (ang - a0) / (a1 - a0))
                self._edge_index[w] = j
            if ws.method == "count":
                out[w] = count * p / ws.window_s
                continue
            t_ref = self._ref_time[w]
            if count:
                t_new = self._edge_time[w]
                if t_ref == t_ref and t_new > t_ref:  # t_ref not NaN
                    out[w] = (j - self._ref_index[w]) * p / (t_new - t_ref)
                self._ref_index[w] = j
                self._ref_time[w] = t_new
            elif t_ref == t_ref:
                # no edge in this window: the wheel turns slower than one pitch since then
                cap = p / max(t_s - t_ref, 1e-9)
                if abs(out[w]) > cap:
                    out[w] = math.copysign(cap, out[w])
            elif out[w] != 0.0:
                out[w] = 0.0
        self._omega_last[:] = om
        return np.array(out)
