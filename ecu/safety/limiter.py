"""Output limiter: magnitude and per-period rate saturation in raw CAN units.

The last stage of ``Controller.step``. Each demand is rounded to its command signal's raw
integer exactly as the codec rounds it (``dbc.limits``), clamped to
``[prev - rate, prev + rate]`` and then to ``[-max, max]``, and converted back, so every
output is exactly representable on the bus and the encoded frame passes the raw-unit checks
of ``dbc.limits.check_command_raw`` (and so the safety monitor). Because ``prev`` always lies
in ``[-max, max]``, the two clamps never contradict each other.

Non-finite inputs (NaN, +-inf) never reach the output:
- torque: a non-finite demand ramps that wheel's torque toward 0 at the rate limit (an
  invalid request is no request; 0 Nm is the actuator's safe value);
- steering: a non-finite demand holds the previous angle (a moving car must not have its
  wheels driven toward straight ahead by a fault).
The same two rules are the safe state, ``safe_output()``.

Initial state and ``reset()`` with no arguments: all references 0 (straight ahead, no
torque). ``reset(torque_nm, steer_rad)`` re-anchors on the measured actuator state; a
non-finite measured element anchors at 0, an element beyond the limit at the limit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from dbc import limits
from dbc.types import Commands

ArrayLike4 = Sequence[float] | np.ndarray


def _clamp(x: int, lo: int, hi: int) -> int:
    return lo if x < lo else hi if x > hi else x


_F64 = np.dtype(np.float64)
_DEG2RAD = math.pi / 180.0  # math.radians' factor: radians(x) == x * _DEG2RAD, bit for bit


def _as4(values: ArrayLike4, what: str) -> list[float]:
    if type(values) is np.ndarray and values.shape == (4,) and values.dtype == _F64:
        return values.tolist()
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (4,):
        raise ValueError(f"{what} must have 4 elements (FL, FR, RL, RR), got {arr.shape}")
    return arr.tolist()  # Python floats, as float(v) per element gives


class Limiter:
    """Stateful saturation + rate limiter for the eight actuator demands (raw units)."""

    def __init__(self) -> None:
        self.torque_raw: list[int] = [0, 0, 0, 0]
        self.steer_raw: list[int] = [0, 0, 0, 0]
        self.non_finite_inputs = 0  # count of non-finite demand elements seen

    # --- raw-unit helpers (the codec's conversion, see dbc.limits) ----------------------
    @staticmethod
    def _torque_target(v: float) -> int | None:
        if not math.isfinite(v):
            return None
        # pre-clamp far-out values so rounding cannot overflow; 2 x max cannot change the
        # final result because the output is clamped to max afterwards
        v = max(-1e9, min(1e9, v))
        bound = 2 * limits.TORQUE_MAX_RAW
        return _clamp(limits.torque_nm_to_raw(v), -bound, bound)

    @staticmethod
    def _steer_target(v: float) -> int | None:
        if not math.isfinite(v):
            return None
        v = max(-1e3, min(1e3, v))
        bound = 2 * limits.STEER_MAX_RAW
        return _clamp(limits.steer_rad_to_raw(v), -bound, bound)

    @staticmethod
    def _step(target: int, prev: int, max_raw: int, rate_raw: int) -> int:
        return _clamp(_clamp(target, prev - rate_raw, prev + rate_raw), -max_raw, max_raw)

    def _commands(self) -> Commands:
        # limits.torque_raw_to_nm / steer_raw_to_rad, element by element: raw * LSB and
        # radians(raw * LSB) (the test suite checks every raw value in range against them)
        t_lsb, s_lsb = limits.TORQUE_LSB_NM, limits.STEER_LSB_DEG
        return Commands(
            torque_nm=np.array([r * t_lsb for r in self.torque_raw]),
            steer_rad=np.array([r * s_lsb * _DEG2RAD for r in self.steer_raw]),
        )

    def apply(
        self, torque_nm: ArrayLike4 | Commands, steer_rad: ArrayLike4 | None = None
    ) -> Commands:
        """Limit one period's demands; returns the commands to encode (SI, bus-exact).

        Accepts ``apply(torque_nm, steer_rad)`` or ``apply(Commands(...))``.
        """
        if isinstance(torque_nm, Commands):
            commands = torque_nm
            torque_nm, steer_rad = commands.torque_nm, commands.steer_rad
        if steer_rad is None:
            raise ValueError("steer_rad is required")
        tq = _as4(torque_nm, "torque_nm")
        st = _as4(steer_rad, "steer_rad")
        tmax, trate = limits.TORQUE_MAX_RAW, limits.TORQUE_RATE_RAW
        smax, srate = limits.STEER_MAX_RAW, limits.STEER_RATE_RAW
        t_bound, s_bound = 2 * tmax, 2 * smax
        t2raw, s2raw = limits.torque_nm_to_raw, limits.steer_rad_to_raw
        isfinite = math.isfinite
        torque_raw, steer_raw = self.torque_raw, self.steer_raw
        # _torque_target / _steer_target and _step, written out per wheel
        for i in range(4):
            v = tq[i]
            if isfinite(v):
                t = t2raw(-1e9 if v < -1e9 else 1e9 if v > 1e9 else v)
                t = -t_bound if t < -t_bound else t_bound if t > t_bound else t
            else:
                self.non_finite_inputs += 1
                t = 0  # ramp toward 0 at the rate limit
            p = torque_raw[i]
            t = p - trate if t < p - trate else p + trate if t > p + trate else t
            torque_raw[i] = -tmax if t < -tmax else tmax if t > tmax else t
            v = st[i]
            p = steer_raw[i]
            if isfinite(v):
                r = s2raw(-1e3 if v < -1e3 else 1e3 if v > 1e3 else v)
                r = -s_bound if r < -s_bound else s_bound if r > s_bound else r
            else:
                self.non_finite_inputs += 1
                r = p  # hold
            r = p - srate if r < p - srate else p + srate if r > p + srate else r
            steer_raw[i] = -smax if r < -smax else smax if r > smax else r
        return self._commands()

    def apply_reference(
        self, torque_nm: ArrayLike4 | Commands, steer_rad: ArrayLike4 | None = None
    ) -> Commands:
        """``apply`` through the helper functions, one call per rule (readable; the oracle)."""
        if isinstance(torque_nm, Commands):
            commands = torque_nm
            torque_nm, steer_rad = commands.torque_nm, commands.steer_rad
        if steer_rad is None:
            raise ValueError("steer_rad is required")
        tq = _as4(torque_nm, "torque_nm")
        st = _as4(steer_rad, "steer_rad")
        tmax, trate = limits.TORQUE_MAX_RAW, limits.TORQUE_RATE_RAW
        smax, srate = limits.STEER_MAX_RAW, limits.STEER_RATE_RAW
        for i in range(4):
            t = self._torque_target(tq[i])
            if t is None:
                self.non_finite_inputs += 1
                t = 0  # ramp toward 0 at the rate limit
            self.torque_raw[i] = self._step(t, self.torque_raw[i], tmax, trate)
            s = self._steer_target(st[i])
            if s is None:
                self.non_finite_inputs += 1
                s = self.steer_raw[i]  # hold
            self.steer_raw[i] = self._step(s, self.steer_raw[i], smax, srate)
        t2nm, s2rad = limits.torque_raw_to_nm, limits.steer_raw_to_rad
        return Commands(
            torque_nm=np.array([t2nm(r) for r in self.torque_raw]),
            steer_rad=np.array([s2rad(r) for r in self.steer_raw]),
        )

    def safe_output(self) -> Commands:
        """One period of the safe state: torque toward 0 at the rate limit, steering held."""
        trate = limits.TORQUE_RATE_RAW
        for i in range(4):
            self.torque_raw[i] = self._step(0, self.torque_raw[i], limits.TORQUE_MAX_RAW, trate)
        return self._commands()

    def reset(
        self, torque_nm: ArrayLike4 | None = None, steer_rad: ArrayLike4 | None = None
    ) -> None:
        """Re-anchor on the measured actuator state (None: that axis back to 0)."""
        tmax, smax = limits.TORQUE_MAX_RAW, limits.STEER_MAX_RAW
        if torque_nm is None:
            self.torque_raw = [0, 0, 0, 0]
        else:
            t = [self._torque_target(v) for v in _as4(torque_nm, "torque_nm")]
            self.torque_raw = [0 if r is None else _clamp(r, -tmax, tmax) for r in t]
        if steer_rad is None:
            self.steer_raw = [0, 0, 0, 0]
        else:
            s = [self._steer_target(v) for v in _as4(steer_rad, "steer_rad")]
            self.steer_raw = [0 if r is None else _clamp(r, -smax, smax) for r in s]

    @property
    def output(self) -> Commands:
        """The last output (the current references), without stepping."""
        return self._commands()
