"""The lower layer compiled: ``Actuation``, the per-period work of ``ActuationReference``
in the kernels of ``_kernel`` on preallocated array state."""

from __future__ import annotations

import math

import numpy as np

from dbc.types import Commands
from ecu.calibration import Calibration
from ecu.numeric import V_MIN_MPS

from . import _kernel as kn
from ._kernel import (
    actuation_commands,
    actuation_commit,
    actuation_reversal_tolerances,
    actuation_steer_targets,
    actuation_step,
    capped_slip_angles,
)
from .reference import ActuationReference, SlipAngleFn

_F64 = np.dtype(np.float64)
_FLOATS = (float, np.float64)  # scalars the kernels take as float64, as they are


def _is_c4(x: object) -> bool:
    """A contiguous float64 (4,) array: what the kernels take as it is."""
    return (type(x) is np.ndarray and x.shape == (4,) and x.dtype == _F64
            and x.flags.c_contiguous)


def _as_c4(x: object) -> np.ndarray:
    """x as a contiguous float64 (4,) array (x itself when it already is one)."""
    if _is_c4(x):
        return x  # type: ignore[return-value]
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(4))


class Actuation(ActuationReference):
    """The lower layer compiled (``ecu.actuation._kernel``); equal to
    :class:`ActuationReference` bit for bit.

    ``step`` is one kernel call per period (with the default inverse table and float64
    arrays; otherwise the reference's composition of the compiled methods), ``commit``
    another. The state lives in preallocated arrays: ``_state`` (12, 4) (observer
    estimates, motor braking capacity, last commands and their steps, wheel-centre
    speeds, the two target splits; rows ``_kernel.S_*``), ``_flags`` (counters
    and set-flags, ``F_*``), the held targets ``_hist_s`` / ``_hist_t`` and the held aims
    of the reversal rule ``_aims_s_arr`` / ``_aims_t_arr``."""

    def __init__(
        self,
        cal: Calibration,
        steering: str = "ff",
        compensate_dynamics: bool = True,
        slip_angle_fn: SlipAngleFn | None = None,
    ) -> None:
        from ecu.tire import BrushTire

        # the default inverse table, held so the compiled slip_angles can use its arrays
        self._tire = BrushTire.from_calibration(cal) if slip_angle_fn is None else None
        super().__init__(cal, steering, compensate_dynamics,
                         slip_angle_fn or (self._tire.slip_angle_for if self._tire else None))
        p = np.zeros(kn.N_PARAMS)
        p[:14] = [
            self.observer_gain, self.act_rate_torque, self.act_rate_steer,
            self.lim_rate_torque, self.lim_rate_steer, self.gain_steer, self.gain_drive,
            self.gain_brake, cal.wheel_radius_m, cal.regen_fade_mps, cal.regen_limit_nm,
            self.lag_drive, self.lag_brake, self.lag_steer,
        ]
        inv = self._tire.inverse if self._tire is not None else None
        p[kn.P_CS_PER_FZ] = inv.cs_per_fz if inv is not None else 0.0
        # (the calibration's with a custom inverse: the reversal tolerance reads it too)
        p[kn.P_CA_PER_FZ] = inv.ca_per_fz if inv is not None else self.ca_per_fz
        p[kn.P_UTIL_MAX] = self.inverse_util_max
        p[kn.P_REV_FORCE] = self.reversal_force_n
        p[kn.P_IW_OVER_R] = self.iw_over_r
        p[kn.P_KAPPA_DRIVE_MAX] = self.kappa_drive_max
        p[kn.P_KAPPA_BRAKE_MIN] = self.kappa_brake_min
        p[kn.P_SLIP_GAIN] = self.slip_gain
        p[kn.P_SPLIT_STEER] = self.split_steer
        p[kn.P_SPLIT_TORQUE] = self.split_torque
        p[kn.P_V_MIN] = V_MIN_MPS
        p[kn.P_X:kn.P_X + 4] = self.x
        p[kn.P_Y:kn.P_Y + 4] = self.y
        p[kn.P_BUMP:kn.P_BUMP + 4] = self.bump
        self._params = p
        lead_steer = self.gain_steer > 1.0
        lead_torque = self.gain_drive > 1.0 or self.gain_brake > 1.0
        sw = np.zeros(kn.N_SWITCHES, dtype=np.int64)
        sw[kn.I_FF] = steering == "ff"
        sw[kn.I_COMPENSATE] = bool(compensate_dynamics)
        sw[kn.I_SPLIT_STEER] = lead_steer and self.split_steer > 0.0
        sw[kn.I_AVERAGE_STEER] = lead_steer and self.input_taps > 1
        sw[kn.I_SPLIT_TORQUE] = lead_torque and self.split_torque > 0.0
        sw[kn.I_AVERAGE_TORQUE] = lead_torque and self.torque_taps > 1
        sw[kn.I_REVERSAL_TORQUE] = self.reversal_torque
        sw[kn.I_REVERSAL_STEER] = self.reversal_steer
        sw[kn.I_QUADRATIC_TORQUE] = self.quadratic_torque
        sw[kn.I_QUADRATIC_STEER] = self.quadratic_steer
        self._switches = sw
        self._dummy4 = np.zeros(4)
        self._load_kernels()

    def reset(self) -> None:
        """Forget the actuator model's state (the next step starts from the measurement)."""
        self._state = np.zeros((kn.N_STATE_ROWS, 4))
        self._state[kn.S_REGEN] = math.inf
        self._flags = np.zeros(kn.N_FLAGS, dtype=np.int64)
        self._hist_s = np.zeros((max(1, self.input_taps), 4))
        self._hist_t = np.zeros((max(1, self.torque_taps), 4))
        self._aims_t_arr = np.zeros((self.reversal_torque + 1, 4))
        self._aims_s_arr = np.zeros((self.reversal_steer + 1, 4))

    def _load_kernels(self) -> None:
        """Call the kernels of the per-period path once, then reset: the first real period
        finds them loaded (loading one from the on-disk cache inside a period costs
        milliseconds). With the default inverse table that is ``actuation_step`` (the
        method-by-method kernels serve only other input types); with a custom one the
        method-by-method ones."""
        z4 = np.zeros(4)
        last = Commands(torque_nm=np.zeros(4), steer_rad=np.zeros(4))
        if self._tire is not None:
            self.step(np.zeros(8), 0.0, np.full(4, 3000.0), 1.0, 10.0, 0.0, 0.0, z4, z4, z4,
                      z4, last)
        else:
            self.steer_targets(z4, 10.0, 0.0, 0.0, z4)
            self.commands([0.0] * 4, [0.0] * 4, z4, z4, z4, last)
        self.commit(z4, z4)
        self.reset()

    @property
    def _wheel_vx(self) -> list[float] | None:
        """The wheel-centre speeds of the last ``steer_targets`` (the reference's list)."""
        return self._state[kn.S_WHEEL_VX].tolist() if self._flags[kn.F_WHEEL_VX] else None

    @_wheel_vx.setter
    def _wheel_vx(self, value: list[float] | None) -> None:
        if not hasattr(self, "_flags"):  # the reference's reset, before the arrays exist
            return
        if value is None:
            self._flags[kn.F_WHEEL_VX] = 0
        else:
            self._state[kn.S_WHEEL_VX] = value
            self._flags[kn.F_WHEEL_VX] = 1

    def window_steer_rad(self, steer_meas_rad: np.ndarray, last_cmd: Commands | None
                         ) -> np.ndarray:
        """``ActuationReference.window_steer_rad`` on the array state."""
        if self.compensate_dynamics and self._flags[kn.F_EST]:
            return self._state[kn.S_EST_S].copy()
        if not self.compensate_dynamics and last_cmd is not None and self.lag_steer > 0.0:
            return np.array(last_cmd.steer_rad, dtype=float)
        return np.asarray(steer_meas_rad, dtype=float)

    def slip_angles(self, f: np.ndarray, fz_hat: np.ndarray, mu: float) -> np.ndarray:
        """``ActuationReference.slip_angles``, compiled for the default inverse table."""
        tire = self._tire
        if (tire is None or type(f) is not np.ndarray or f.shape != (8,) or f.dtype != _F64
                or type(mu) is not float):
            return super().slip_angles(f, fz_hat, mu)
        inv = tire.inverse
        return capped_slip_angles(np.ascontiguousarray(f), _as_c4(fz_hat), mu,
                                  self.inverse_util_max, inv._util, inv._g, inv.cs_per_fz,
                                  inv.ca_per_fz)

    def steer_targets(
        self,
        alpha: np.ndarray,
        vx: float,
        vy: float,
        yaw_rate: float,
        travel_m: np.ndarray,
    ) -> tuple[list[float], list[float]]:
        """``ActuationReference.steer_targets``, compiled (wheel-centre speeds by
        CPython's own hypot, ``_kernel.py_hypot``)."""
        if not (type(vx) in _FLOATS and type(vy) in _FLOATS and type(yaw_rate) in _FLOATS):
            return super().steer_targets(alpha, vx, vy, yaw_rate, travel_m)
        out = np.empty((2, 4))
        actuation_steer_targets(_as_c4(alpha), vx, vy, yaw_rate, _as_c4(travel_m),
                                self._params, self._switches, self._state, self._flags, out)
        return out[0].tolist(), out[1].tolist()

    def reversal_tolerances(self, f: np.ndarray, fz_hat: np.ndarray, mu: float) -> None:
        """``ActuationReference.reversal_tolerances``, compiled (into the array state)."""
        actuation_reversal_tolerances(np.ascontiguousarray(f, dtype=float), _as_c4(fz_hat),
                                      float(mu), self._params, self._state)

    def commands(
        self,
        torque_nm: list[float],
        steer_act_rad: list[float],
        torque_meas_nm: np.ndarray,
        steer_meas_rad: np.ndarray,
        wheel_speed_rad_s: np.ndarray | None = None,
        last_cmd: Commands | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``ActuationReference.commands``, compiled."""
        has_ws = wheel_speed_rad_s is not None
        ws = _as_c4(wheel_speed_rad_s) if has_ws else self._dummy4
        if last_cmd is not None:
            last_t, last_s = _as_c4(last_cmd.torque_nm), _as_c4(last_cmd.steer_rad)
        else:
            last_t = last_s = self._dummy4
        out = np.empty((2, 4))
        actuation_commands(
            _as_c4(torque_nm), _as_c4(steer_act_rad), _as_c4(torque_meas_nm),
            _as_c4(steer_meas_rad), ws, has_ws, last_t, last_s, last_cmd is not None,
            self._params, self._switches, self._state, self._flags, self._hist_s,
            self._hist_t, self._aims_t_arr, self._aims_s_arr, out,
        )
        return out[0], out[1]

    def step(
        self,
        f: np.ndarray,
        accel_x_mps2: float,
        fz_hat: np.ndarray,
        mu: float,
        vx: float,
        vy: float,
        yaw_rate: float,
        travel_m: np.ndarray,
        torque_meas_nm: np.ndarray,
        steer_meas_rad: np.ndarray,
        wheel_speed_rad_s: np.ndarray | None = None,
        last_cmd: Commands | None = None,
    ) -> tuple[np.ndarray, np.ndarray, list[float], np.ndarray, int]:
        """``ActuationReference.step`` in one kernel call (``actuation_step``) for the
        default inverse table, float64 arrays and float scalars; the road-wheel targets
        come as an array. Otherwise the reference's composition of the compiled methods."""
        if wheel_speed_rad_s is None:
            ws, has_ws = self._dummy4, False
        else:
            ws, has_ws = wheel_speed_rad_s, True
        if last_cmd is None:
            last_t = last_s = self._dummy4
        else:
            last_t, last_s = last_cmd.torque_nm, last_cmd.steer_rad
        if not (self._tire is not None and type(f) is np.ndarray and f.shape == (8,)
                and f.dtype == _F64 and f.flags.c_contiguous and type(accel_x_mps2) in _FLOATS
                and type(mu) in _FLOATS and type(vx) in _FLOATS and type(vy) in _FLOATS
                and type(yaw_rate) in _FLOATS and _is_c4(fz_hat) and _is_c4(travel_m)
                and _is_c4(torque_meas_nm) and _is_c4(steer_meas_rad) and _is_c4(ws)
                and _is_c4(last_t) and _is_c4(last_s)):
            return super().step(f, accel_x_mps2, fz_hat, mu, vx, vy, yaw_rate, travel_m,
                                torque_meas_nm, steer_meas_rad, wheel_speed_rad_s, last_cmd)
        inv = self._tire.inverse
        out = np.empty((4, 4))
        status = actuation_step(
            f, accel_x_mps2, fz_hat, mu, vx, vy, yaw_rate, travel_m, torque_meas_nm,
            steer_meas_rad, ws, has_ws, last_t, last_s, last_cmd is not None,
            self._params, self._switches, inv._util, inv._g, self._state, self._flags,
            self._hist_s, self._hist_t, self._aims_t_arr, self._aims_s_arr, out,
        )
        return out[0], out[1], out[2], out[3], status

    def commit(self, torque_nm: np.ndarray, steer_rad: np.ndarray) -> None:
        """The commands that left the limiter: advance the actuator model by one period."""
        actuation_commit(_as_c4(torque_nm), _as_c4(steer_rad), self._params, self._state,
                         self._flags)
