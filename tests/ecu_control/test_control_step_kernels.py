"""The compiled helpers of Controller.step against their readable forms.

Oracles: ``_Sanitiser.apply_reference`` (field by field, numpy), ``_SlowSignals.mean_reference``
(numpy sum of the held samples over a Python list history) and the numpy expressions of the
allocation's wheel inputs. Equal bit for bit: the same operations in the same order.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from dbc.types import Sensors
from ecu import Calibration
from ecu._step_kernel import wheel_inputs
from ecu.controller import _ARRAY_RANGES, _SCALAR_RANGES, _Sanitiser, _SlowSignals

CAL = Calibration.load("default")


def _random_sensors(rng: np.random.Generator) -> Sensors:
    s = Sensors()
    for name, lim in _SCALAR_RANGES:
        v = float(rng.uniform(-1.2, 1.2) * lim)
        if rng.random() < 0.1:
            v = float(rng.choice([math.nan, math.inf, -math.inf]))
        setattr(s, name, v if rng.random() > 0.05 else np.float64(v))
    for name, lo, hi in _ARRAY_RANGES:
        a = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), 4)
        a[rng.random(4) < 0.7] = rng.uniform(lo, hi, 4)[:1]
        if rng.random() < 0.1:
            a[rng.integers(4)] = math.nan
        setattr(s, name, a)
    return s


def test_sanitiser_equals_its_reference() -> None:
    rng = np.random.default_rng(4)
    fast, ref = _Sanitiser(CAL), _Sanitiser(CAL)
    for k in range(400):
        s = _random_sensors(rng)
        if k % 50 == 7:
            s.steer_rad = [0.1, 0.2, 0.3, 0.4]  # not an array: the general path
        if k % 50 == 9:
            s.torque_nm = np.zeros(3)  # wrong size: a fault, held values kept
        if k % 50 == 11:
            s.susp_travel_m = np.zeros(8)[::2]  # a strided view: the general path
        g1, f1 = fast.apply(copy.deepcopy(s))
        g2, f2 = ref.apply_reference(copy.deepcopy(s))
        assert f1 == f2
        for name, _ in _SCALAR_RANGES:
            assert getattr(g1, name) == getattr(g2, name)
            assert type(getattr(g1, name)) is float
        for name, _, _ in _ARRAY_RANGES:
            assert np.array_equal(getattr(g1, name), getattr(g2, name))


def test_slow_signal_mean_equals_the_list_reference() -> None:
    rng = np.random.default_rng(6)
    fields = {"susp_travel_m": 2, "wheel_load_n": 3}
    slow = _SlowSignals(fields)
    hist: dict[str, list[np.ndarray]] = {n: [] for n in fields}
    for k in range(60):
        if k == 30:
            slow.reset()
            hist = {n: [] for n in fields}
        s = Sensors(susp_travel_m=rng.normal(0, 0.02, 4), wheel_load_n=rng.uniform(0, 6e3, 4))
        out = slow.apply(s)
        assert out is not s
        for name, n in fields.items():
            hist[name].append(np.array(getattr(s, name)))
            if len(hist[name]) > n:
                del hist[name][0]
            assert np.array_equal(getattr(out, name), _SlowSignals.mean_reference(hist[name]))
        assert out.steer_rad is s.steer_rad


@pytest.mark.parametrize("feed_forward", [True, False])
def test_wheel_inputs_equal_their_numpy_form(feed_forward: bool) -> None:
    rng = np.random.default_rng(8)
    bump = np.asarray(CAL.bump_steer_rad_per_m, dtype=float)
    k = CAL.wheel_inertia_kgm2 / CAL.wheel_radius_m
    inv_r = 1.0 / CAL.wheel_radius_m
    steer_now, steer_window, fx = np.zeros(4), np.zeros(4), np.zeros(4)
    for j in range(200):
        steer, travel = rng.uniform(-0.5, 0.5, 4), rng.uniform(-0.1, 0.1, 4)
        torque, ax = rng.uniform(-1250, 1250, 4), float(rng.uniform(-10, 10))
        window = steer if j % 3 == 0 else steer + rng.normal(0.0, 0.01, 4)
        wheel_inputs(steer, bump, travel, torque, ax, k, inv_r, feed_forward, window,
                     steer_now, steer_window, fx)
        want = steer + bump * travel if feed_forward else steer.copy()
        assert np.array_equal(steer_now, want)
        # the sign of a zero included (np.array_equal would not see it)
        assert (steer_window.tolist() == (want + (window - steer)).tolist()
                and np.array_equal(np.signbit(steer_window), np.signbit(want + (window - steer))))
        assert np.array_equal(fx, (torque - k * ax) * inv_r)


def test_load_lowpass_equals_its_numpy_form() -> None:
    from ecu.controller import _LowPass

    rng = np.random.default_rng(10)
    lp = _LowPass(0.02, 0.01)
    y = None
    for _ in range(100):
        x = rng.uniform(0.0, 8e3, 4)
        got = lp.apply(x)
        y = np.array(x) if y is None else y + lp.beta * (x - y)
        assert np.array_equal(got, y) and got is not x


def test_conditioned_frame_equals_dataclasses_replace() -> None:
    """Oracle: ``dataclasses.replace`` (the conditioner's path for any other dataclass, here
    a Sensors subclass): the plain Sensors copy gives the same fields, in a new object."""
    from dataclasses import dataclass, fields

    from ecu.estimation import SignalConditioner

    @dataclass
    class TaggedSensors(Sensors):
        pass

    rng = np.random.default_rng(2)
    fast, ref = SignalConditioner(CAL), SignalConditioner(CAL)
    for _ in range(50):
        s = _random_sensors(rng)
        for name, lim in _SCALAR_RANGES:
            setattr(s, name, float(rng.uniform(-0.5, 0.5) * min(lim, 30.0)))
        t = TaggedSensors(**{f.name: getattr(s, f.name) for f in fields(Sensors)})
        a, b = fast.apply(s), ref.apply(t)
        assert type(a) is Sensors and a is not s and type(b) is TaggedSensors
        for f in fields(Sensors):
            assert getattr(a, f.name) is getattr(b, f.name) or \
                getattr(a, f.name) == getattr(b, f.name), f.name
