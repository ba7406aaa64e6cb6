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
The same two rules are the safe state, ``safe_output()``. A None element converts to NaN
(numpy's float conversion) and follows the same rules; a missing argument (None) or an
argument without four elements raises ValueError.

``apply`` runs the rules for the eight values in one compiled call
(``ecu.safety._limiter_kernel``, the same integer arithmetic); ``apply_reference`` is the
readable form, one ``dbc.limits`` helper call per rule, and the test suite holds the two
equal at every raw boundary and on property-generated inputs.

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
from ecu.safety._limiter_kernel import limit_step

ArrayLike4 = Sequence[float] | np.ndarray


def _clamp(x: int, lo: int, hi: int) -> int:
    return lo if x < lo else hi if x > hi else x


_F64 = np.dtype(np.float64)
_DEG2RAD = math.pi / 180.0  # math.radians' factor: radians(x) == x * _DEG2RAD, bit for bit
_RAD2DEG = 180.0 / math.pi  # math.degrees' factor: degrees(x) == x * _RAD2DEG, bit for bit
_TORQUE_CLIP_NM = 1e9  # pre-clamps, so that rounding cannot overflow (any value beyond the
_STEER_CLIP_RAD = 1e3  # limit gives the same result: the output is clamped to max later)

# the limits and scaling as the compiled step takes them (``_limiter_kernel``)
_KERNEL_INTS = np.array([limits.TORQUE_MAX_RAW, limits.TORQUE_RATE_RAW, limits.STEER_MAX_RAW,
                         limits.STEER_RATE_RAW], dtype=np.int64)
_KERNEL_FLOATS = np.array([limits.TORQUE_LSB_NM, limits.STEER_LSB_DEG, _RAD2DEG, _DEG2RAD,
                           _TORQUE_CLIP_NM, _STEER_CLIP_RAD])


def _as4(values: ArrayLike4, what: str) -> np.ndarray:
    """values as a contiguous float64 (4,) array (values itself when it already is one)."""
    if (type(values) is np.ndarray and values.dtype == _F64 and values.shape == (4,)
            and values.strides == (8,)):
        return values
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (4,):
        raise ValueError(f"{what} must have 4 elements (FL, FR, RL, RR), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _demands(
    torque_nm: ArrayLike4 | Commands, steer_rad: ArrayLike4 | None
) -> tuple[np.ndarray, np.ndarray]:
    """The two demand arrays of ``apply(torque_nm, steer_rad)`` or ``apply(Commands(...))``."""
    if isinstance(torque_nm, Commands):
        cmds = torque_nm
        torque_nm, steer_rad = cmds.torque_nm, cmds.steer_rad
    if steer_rad is None:
        raise ValueError("steer_rad is required")
    return _as4(torque_nm, "torque_nm"), _as4(steer_rad, "steer_rad")


class Limiter:
    """Stateful saturation + rate limiter for the eight actuator demands (raw units).

    The state is the eight raw references (the last output), ``torque_raw`` and
    ``steer_raw``. The commands returned by ``apply`` and ``safe_output`` are also what
    ``output`` returns until the next step: read them, do not modify them.
    """

    def __init__(self) -> None:
        self._raw = np.zeros(8, dtype=np.int64)  # torque FL..RR, then steering FL..RR
        self.non_finite_inputs = 0  # count of non-finite demand elements seen
        self._out = self._commands()

    @property
    def raw(self) -> list[int]:
        """All eight raw references (torque FL..RR, then steering FL..RR), as Python
        ints: ``torque_raw + steer_raw`` in one conversion."""
        return self._raw.tolist()

    @property
    def torque_raw(self) -> list[int]:
        """The raw torque references (FL, FR, RL, RR), as Python ints."""
        return self._raw[:4].tolist()

    @torque_raw.setter
    def torque_raw(self, values: Sequence[int]) -> None:
        self._raw[:4] = values
        self._out = self._commands()

    @property
    def steer_raw(self) -> list[int]:
        """The raw steering references (FL, FR, RL, RR), as Python ints."""
        return self._raw[4:].tolist()

    @steer_raw.setter
    def steer_raw(self, values: Sequence[int]) -> None:
        self._raw[4:] = values
        self._out = self._commands()

    # --- raw-unit helpers (the codec's conversion, see dbc.limits) ----------------------
    @staticmethod
    def _torque_target(v: float) -> int | None:
        if not math.isfinite(v):
            return None
        # pre-clamp far-out values so rounding cannot overflow; 2 x max cannot change the
        # final result because the output is clamped to max afterwards
        v = max(-_TORQUE_CLIP_NM, min(_TORQUE_CLIP_NM, v))
        bound = 2 * limits.TORQUE_MAX_RAW
        return _clamp(limits.torque_nm_to_raw(v), -bound, bound)

    @staticmethod
    def _steer_target(v: float) -> int | None:
        if not math.isfinite(v):
            return None
        v = max(-_STEER_CLIP_RAD, min(_STEER_CLIP_RAD, v))
        bound = 2 * limits.STEER_MAX_RAW
        return _clamp(limits.steer_rad_to_raw(v), -bound, bound)

    @staticmethod
    def _step(target: int, prev: int, max_raw: int, rate_raw: int) -> int:
        return _clamp(_clamp(target, prev - rate_raw, prev + rate_raw), -max_raw, max_raw)

    def _commands(self) -> Commands:
        """The SI commands of the raw references (``dbc.limits``' conversions)."""
        t2nm, s2rad = limits.torque_raw_to_nm, limits.steer_raw_to_rad
        return Commands(
            torque_nm=np.array([t2nm(r) for r in self.torque_raw]),
            steer_rad=np.array([s2rad(r) for r in self.steer_raw]),
        )

    def apply(
        self, torque_nm: ArrayLike4 | Commands, steer_rad: ArrayLike4 | None = None
    ) -> Commands:
        """Limit one period's demands; returns the commands to encode (SI, bus-exact).

        Accepts ``apply(torque_nm, steer_rad)`` or ``apply(Commands(...))``. The rules of
        ``apply_reference`` in one compiled call (tested equal).
        """
        tq, st = _demands(torque_nm, steer_rad)
        out = Commands(torque_nm=np.empty(4), steer_rad=np.empty(4))
        self.non_finite_inputs += limit_step(tq, st, self._raw, _KERNEL_INTS, _KERNEL_FLOATS,
                                             out.torque_nm, out.steer_rad)
        self._out = out
        return out

    def apply_reference(
        self, torque_nm: ArrayLike4 | Commands, steer_rad: ArrayLike4 | None = None
    ) -> Commands:
        """``apply`` through the helper functions, one call per rule (readable; the oracle)."""
        tq, st = _demands(torque_nm, steer_rad)
        tmax, trate = limits.TORQUE_MAX_RAW, limits.TORQUE_RATE_RAW
        smax, srate = limits.STEER_MAX_RAW, limits.STEER_RATE_RAW
        torque_raw, steer_raw = self.torque_raw, self.steer_raw
        for i in range(4):
            t = self._torque_target(float(tq[i]))
            if t is None:
                self.non_finite_inputs += 1
                t = 0  # ramp toward 0 at the rate limit
            torque_raw[i] = self._step(t, torque_raw[i], tmax, trate)
            s = self._steer_target(float(st[i]))
            if s is None:
                self.non_finite_inputs += 1
                s = steer_raw[i]  # hold
            steer_raw[i] = self._step(s, steer_raw[i], smax, srate)
        self._raw[:4], self._raw[4:] = torque_raw, steer_raw
        self._out = self._commands()
        return self._out

    def safe_output(self) -> Commands:
        """One period of the safe state: torque toward 0 at the rate limit, steering held."""
        tmax, trate = limits.TORQUE_MAX_RAW, limits.TORQUE_RATE_RAW
        self.torque_raw = [self._step(0, r, tmax, trate) for r in self.torque_raw]
        return self._out

    def reset(
        self, torque_nm: ArrayLike4 | None = None, steer_rad: ArrayLike4 | None = None
    ) -> None:
        """Re-anchor on the measured actuator state (None: that axis back to 0)."""
        tmax, smax = limits.TORQUE_MAX_RAW, limits.STEER_MAX_RAW
        if torque_nm is None:
            torque_raw = [0, 0, 0, 0]
        else:
            t = [self._torque_target(v) for v in _as4(torque_nm, "torque_nm").tolist()]
            torque_raw = [0 if r is None else _clamp(r, -tmax, tmax) for r in t]
        if steer_rad is None:
            steer_raw = [0, 0, 0, 0]
        else:
            s = [self._steer_target(v) for v in _as4(steer_rad, "steer_rad").tolist()]
            steer_raw = [0 if r is None else _clamp(r, -smax, smax) for r in s]
        self._raw[:4], self._raw[4:] = torque_raw, steer_raw
        self._out = self._commands()

    @property
    def output(self) -> Commands:
        """The last output (the current references), without stepping."""
        return self._out
