"""The compiled helpers of Controller.step against their readable forms.

Oracles: ``SlowSignals.mean_reference`` (numpy sum of the held samples over a Python list
history), the numpy expressions of the allocation's wheel inputs and ``dataclasses.replace``.
Equal bit for bit: the same operations in the same order. The input and load stages:
test_control_input_stage.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dbc.types import Sensors
from ecu import Calibration
from ecu._step_kernel import moving_mean, wheel_inputs
from ecu.inputs import ARRAY_RANGES, SCALAR_RANGES, SlowSignals

CAL = Calibration.load("default")


def _random_sensors(rng: np.random.Generator) -> Sensors:
    s = Sensors()
    for name, lim in SCALAR_RANGES:
        v = float(rng.uniform(-1.2, 1.2) * lim)
        if rng.random() < 0.1:
            v = float(rng.choice([math.nan, math.inf, -math.inf]))
        setattr(s, name, v if rng.random() > 0.05 else np.float64(v))
    for name, lo, hi in ARRAY_RANGES:
        a = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), 4)
        a[rng.random(4) < 0.7] = rng.uniform(lo, hi, 4)[:1]
        if rng.random() < 0.1:
            a[rng.integers(4)] = math.nan
        setattr(s, name, a)
    return s


def test_moving_mean_equals_the_list_reference() -> None:
    rng = np.random.default_rng(6)
    for n in (1, 2, 3):
        hist, out = np.zeros((n, 4)), np.zeros(4)
        count, ref_hist = 0, []
        for _ in range(40):
            x = rng.uniform(0, 6e3, 4)
            count = moving_mean(hist, count, x, out)
            ref_hist.append(x.copy())
            del ref_hist[:-n]
            assert np.array_equal(out, SlowSignals.mean_reference(ref_hist))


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
        for name, lim in SCALAR_RANGES:
            setattr(s, name, float(rng.uniform(-0.5, 0.5) * min(lim, 30.0)))
        t = TaggedSensors(**{f.name: getattr(s, f.name) for f in fields(Sensors)})
        a, b = fast.apply(s), ref.apply(t)
        assert type(a) is Sensors and a is not s and type(b) is TaggedSensors
        for f in fields(Sensors):
            assert getattr(a, f.name) is getattr(b, f.name) or \
                getattr(a, f.name) == getattr(b, f.name), f.name
