"""The input stage of ``Controller.step``: sanitise, condition, slow-signal means.

Three readable stages, each the oracle of the compiled one:

* :class:`Sanitiser`: every sensor field checked against a wide plausibility window; a
  non-finite, implausible or unconvertible value is replaced by the last good one and its
  field reported.
* :class:`ecu.estimation.SignalConditioner`: complementary filters and low-passes.
* :class:`SlowSignals`: the moving mean over one message cycle of the fields sent slower
  than every period.

:class:`InputStageReference` chains them; :class:`InputStage` does the same in one compiled
call (``ecu._step_kernel.input_stage``) over preallocated arrays, with the same results bit
for bit (tests/ecu_control/test_control_input_stage.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from operator import itemgetter

import numpy as np

from dbc.codec import sensor_specs
from dbc.types import SENSOR_ARRAY_FIELDS, SENSOR_SCALAR_FIELDS, Sensors
from ecu import _step_kernel as k
from ecu.calibration import Calibration
from ecu.estimation import SignalConditioner
from ecu.loads import static_loads

# Plausibility windows for the sanitiser: a value outside (or non-finite) is replaced by the
# last good one and reported. Wide enough never to clip a real manoeuvre.
SCALAR_RANGES: tuple[tuple[str, float], ...] = (
    ("ax_mps2", 50.0),
    ("ay_mps2", 50.0),
    ("az_mps2", 50.0),
    ("yaw_rate_rad_s", 10.0),
    ("roll_rate_rad_s", 10.0),
    ("pitch_rate_rad_s", 10.0),
    ("roll_rad", 0.5),
    ("pitch_rad", 0.5),
    ("heading_rad", 1.0e4),
    ("vx_mps", 100.0),
    ("vy_mps", 50.0),
    ("x_m", 1.0e7),
    ("y_m", 1.0e7),
)
ARRAY_RANGES: tuple[tuple[str, float, float], ...] = (
    ("wheel_speed_rad_s", -500.0, 500.0),
    ("steer_rad", -1.0, 1.0),
    ("susp_travel_m", -0.5, 0.5),
    ("torque_nm", -5000.0, 5000.0),
    ("wheel_load_n", 0.0, 5.0e4),
)
SCALAR_NAMES = tuple(name for name, _ in SCALAR_RANGES)
ARRAY_NAMES = tuple(name for name, _, _ in ARRAY_RANGES)
# the kernel's layout is the flat sensor vector's (dbc.types)
assert SCALAR_NAMES == SENSOR_SCALAR_FIELDS and ARRAY_NAMES == SENSOR_ARRAY_FIELDS

# a value whose conversion to float raises one of these is a fault like a NaN
_CONVERSION_ERRORS = (TypeError, ValueError, ArithmeticError)


def _as_float(v: object) -> float:
    """float(v), NaN (a fault) when v has no float value."""
    try:
        return float(v)  # type: ignore[arg-type]
    except _CONVERSION_ERRORS:
        return math.nan


class Sanitiser:
    """Holds the last good value of every sensor field; replaces non-finite/implausible ones."""

    def __init__(self, cal: Calibration) -> None:
        self.cal = cal
        self.reset()

    def reset(self) -> None:
        self.good = Sensors(wheel_load_n=static_loads(self.cal))

    def apply(self, s: Sensors) -> tuple[Sensors, tuple[str, ...]]:
        """The held frame with every plausible value of s taken over, and the fields that
        were not (field by field, in plain Python and numpy)."""
        good = self.good
        faults: list[str] = []
        for name, lim in SCALAR_RANGES:
            fv = _as_float(getattr(s, name))
            if -lim <= fv <= lim:  # False for NaN
                setattr(good, name, fv)
            else:
                faults.append(name)
        for name, lo, hi in ARRAY_RANGES:
            try:
                a = np.asarray(getattr(s, name), dtype=float)
            except _CONVERSION_ERRORS:
                faults.append(name)
                continue
            if a.shape != (4,):
                faults.append(name)
                continue
            dst = getattr(good, name)
            ok = (a >= lo) & (a <= hi)  # False for NaN
            dst[ok] = a[ok]
            if not ok.all():
                faults.append(name)
        return good, tuple(faults)


def slow_sensor_fields() -> dict[str, int]:
    """Sensor array fields carried by messages slower than the control period: field ->
    the message's cycle in control periods (from the DBC's GenMsgCycleTime)."""
    out: dict[str, int] = {}
    for spec in sensor_specs():
        if spec.period_ticks > 1:
            for sig in spec.signals:
                if sig.field in ARRAY_NAMES:
                    out[sig.field] = max(out.get(sig.field, 1), spec.period_ticks)
    return out


class SlowSignals:
    """Moving average over one message cycle of the fields sent slower than every period.

    A 20 ms message read every 10 ms is a staircase: its value steps every second period,
    a period-2 component that the loads, the bump-steer feed-forward and through them
    the eq. (24) compensation (gain 20 at the Nyquist frequency) turn into command
    chatter. The mean of the last n held samples (n = the cycle in periods) has a zero at
    that frequency and makes the staircase a ramp (linear interpolation between the
    message's samples), at (n - 1)/2 periods of delay: 5 ms for the 20 ms messages.
    """

    def __init__(self, fields: dict[str, int]) -> None:
        self.fields = fields
        self.reset()

    def reset(self) -> None:
        self._hist: dict[str, list[np.ndarray]] = {name: [] for name in self.fields}

    def apply(self, s: Sensors) -> Sensors:
        """A shallow copy of s with each slow field replaced by its moving mean (a new
        array)."""
        if not self.fields:
            return s
        out = object.__new__(type(s))
        out.__dict__.update(s.__dict__)
        for name, n in self.fields.items():
            hist = self._hist[name]
            hist.append(np.array(getattr(s, name), dtype=float).reshape(4))
            if len(hist) > n:
                del hist[0]
            setattr(out, name, self.mean_reference(hist))
        return out

    @staticmethod
    def mean_reference(history: list[np.ndarray]) -> np.ndarray:
        """The moving mean of the held samples (oldest first), summed oldest first."""
        return sum(history[1:], history[0]) / len(history)


class InputStageReference:
    """Sanitiser -> SignalConditioner -> SlowSignals, each readable: the oracle of
    :class:`InputStage` (same interface)."""

    def __init__(self, cal: Calibration, slow_fields: dict[str, int] | None = None) -> None:
        self.sanitiser = Sanitiser(cal)
        self.conditioner = SignalConditioner(cal)
        self.slow = SlowSignals(slow_sensor_fields() if slow_fields is None else slow_fields)

    def reset(self) -> None:
        self.sanitiser.reset()
        self.conditioner.reset()
        self.slow.reset()

    def apply(self, sensors: Sensors) -> tuple[Sensors, tuple[str, ...]]:
        """The conditioned frame and the faulted fields."""
        s, faults = self.sanitiser.apply(sensors)
        return self.slow.apply(self.conditioner.apply(s)), faults


def _store_scalars(d: dict, v: list[float]) -> None:
    """d[name] = v[i] for the scalars in SCALAR_NAMES' order (one unpacking: half the
    cost of an update from a zip)."""
    (d["ax_mps2"], d["ay_mps2"], d["az_mps2"], d["yaw_rate_rad_s"], d["roll_rate_rad_s"],
     d["pitch_rate_rad_s"], d["roll_rad"], d["pitch_rad"], d["heading_rad"], d["vx_mps"],
     d["vy_mps"], d["x_m"], d["y_m"]) = v


_NAN4 = np.full(4, math.nan)
_input_stage: Callable[..., int] = k.input_stage


class InputStage:
    """:class:`InputStageReference` in one compiled call over preallocated arrays.

    ``apply`` returns the stage's own frame (the same object every period, valid until the
    next call; its wheel arrays are rows of :attr:`arrays`) and the faulted fields.
    """

    def __init__(self, cal: Calibration, slow_fields: dict[str, int] | None = None) -> None:
        fields = slow_sensor_fields() if slow_fields is None else slow_fields
        cond = SignalConditioner(cal)  # the filters' coefficients, from one source
        p = np.zeros(k.N_PARAMS)
        p[k.P_LIM:k.P_LIM + k.N_SCALARS] = [lim for _, lim in SCALAR_RANGES]
        p[k.P_LO:k.P_LO + k.N_ARRAYS] = [lo for _, lo, _ in ARRAY_RANGES]
        p[k.P_HI:k.P_HI + k.N_ARRAYS] = [hi for _, _, hi in ARRAY_RANGES]
        p[k.P_HALF_DT] = 0.5 * cond.heading.period_s
        p[k.P_A_HEADING] = cond.heading.a
        p[k.P_A_VELOCITY] = cond.vx.a
        p[k.P_A_POSITION] = cond.px.a
        p[k.P_A_YAW_RATE] = cond.yaw_rate.a
        p[k.P_A_ACCEL] = cond.ax.a
        p[k.P_A_AZ_DC] = cond.az_dc.a
        p[k.P_AZ_DC_ON] = 1.0 if cond.az_dc.enabled else 0.0
        # the same period and coefficient in every filter of a group: one slot each
        assert cond.vy.a == cond.vx.a and cond.py.a == cond.px.a
        assert cond.ay.a == cond.az.a == cond.ax.a
        assert cond.vx.period_s == cond.px.period_s == cond.heading.period_s
        self.params = p
        self._static = static_loads(cal)
        self.state = np.zeros(k.N_STATE)
        self.ints = np.zeros(k.N_INTS, dtype=np.int64)
        for j, name in enumerate(ARRAY_NAMES):
            self.ints[k.I_SLOW_N + j] = max(1, fields.get(name, 1))
        self.hist = np.zeros((k.N_ARRAYS, int(self.ints[:k.N_ARRAYS].max()), 4))
        self.scalars = np.zeros(k.N_SCALARS)
        self.arrays = np.zeros((k.N_ARRAYS, 4))
        self._views = {name: self.arrays[j] for j, name in enumerate(ARRAY_NAMES)}
        self.frame = Sensors(**self._views)
        self._get = itemgetter(*SCALAR_NAMES, *ARRAY_NAMES)
        self._faults: dict[int, tuple[str, ...]] = {0: ()}
        self.reset()
        self.apply(Sensors())  # the first call's cost here, not in a control period
        self.reset()

    def reset(self) -> None:
        self.state[:] = 0.0
        self.state[k.S_HELD_ARRAYS + 16:k.S_HELD_ARRAYS + 20] = self._static
        self.ints[k.I_COUNT:] = 0
        self.hist[:] = 0.0

    def apply(self, sensors: Sensors) -> tuple[Sensors, tuple[str, ...]]:
        """The conditioned frame and the faulted fields (as ``InputStageReference.apply``)."""
        try:
            # float scalars and contiguous float64 arrays go straight in; the compiled
            # call refuses anything else with TypeError before it runs
            mask = _input_stage(*self._get(sensors.__dict__), self.params, self.state,
                                self.hist, self.ints, self.scalars, self.arrays)
        except (AttributeError, KeyError, TypeError, ValueError, OverflowError):
            mask = _input_stage(*self._general(sensors), self.params, self.state,
                                self.hist, self.ints, self.scalars, self.arrays)
        d = self.frame.__dict__
        _store_scalars(d, self.scalars.tolist())
        d.update(self._views)
        faults = self._faults.get(mask)
        if faults is None:
            faults = self._faults[mask] = tuple(
                name for j, name in enumerate(SCALAR_NAMES + ARRAY_NAMES) if mask >> j & 1)
        return self.frame, faults

    @staticmethod
    def _general(s: Sensors) -> list:
        """The kernel's arguments from any frame, by the sanitiser's conversions: a scalar
        without a float value becomes NaN, an array that does not convert or is not (4,)
        becomes four NaN (faults either way, nothing taken over)."""
        args: list = [_as_float(getattr(s, name)) for name in SCALAR_NAMES]
        for name in ARRAY_NAMES:
            try:
                a = np.asarray(getattr(s, name), dtype=float)
            except _CONVERSION_ERRORS:
                a = _NAN4
            args.append(np.array(a, dtype=np.float64, order="C") if a.shape == (4,) else _NAN4)
        return args
