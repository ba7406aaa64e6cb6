"""The sensor encoder's vector form against its per-message compiled builders.

Oracle: ``SensorEncoder.encode`` on the ``Sensors`` of the same flat vector (whose builders
are tested against ``_to_raw`` + ``_pack_fast`` and cantools): the same frames, slot by slot,
the same alive counters over the encoder's whole schedule, and the same ValueError for a
non-finite value. Also ``math.remainder`` against the kernel's port of it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dbc import SensorEncoder, Sensors
from dbc._kernels import remainder
from dbc.types import (
    N_SENSOR_CHANNELS,
    SENSOR_ARRAY_FIELDS,
    SENSOR_SCALAR_FIELDS,
    sensor_channel,
    sensors_from_vector,
    sensors_to_vector,
)

_SLOTS = [s for s in __import__("can").Message.__slots__ if s != "__weakref__"]


def _same_frames(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for slot in _SLOTS:
            assert getattr(x, slot) == getattr(y, slot), slot
        assert type(x.data) is type(y.data) is bytearray


def test_vector_layout_is_the_sensors_fields_in_order() -> None:
    import dataclasses

    names = [f.name for f in dataclasses.fields(Sensors)]
    assert list(SENSOR_SCALAR_FIELDS + SENSOR_ARRAY_FIELDS) == names
    assert N_SENSOR_CHANNELS == 13 + 20
    assert sensor_channel("wheel_load_n", 3) == N_SENSOR_CHANNELS - 1
    with pytest.raises(ValueError):
        sensor_channel("steer_rad", 4)
    v = np.arange(N_SENSOR_CHANNELS, dtype=float)
    assert np.array_equal(sensors_to_vector(sensors_from_vector(v)), v)


_VALUE = (st.floats(-1e4, 1e4) | st.floats(allow_nan=False, allow_infinity=False, width=64)
          | st.sampled_from([0.0, -0.0, 0.5, -0.5, 2.5, math.pi, -math.pi, 3 * math.pi]))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.lists(_VALUE, min_size=N_SENSOR_CHANNELS, max_size=N_SENSOR_CHANNELS),
                min_size=1, max_size=6), st.booleans())
def test_encode_vector_equals_encode(periods, force_all) -> None:
    """In range, saturated and huge values, headings to wrap (half-way cases included),
    over consecutive periods (20 ms messages and their phases)."""
    ref, fast = SensorEncoder(), SensorEncoder()
    for k, values in enumerate(periods):
        v = np.array(values)
        force = force_all and k == 1
        _same_frames(ref.encode(sensors_from_vector(v), force), fast.encode_vector(v, force))
    assert ref._counters == fast._counters and ref._tick == fast._tick


def test_encode_vector_over_a_long_schedule() -> None:
    """Alive counters wrap and every message's period and phase hold for 200 periods."""
    rng = np.random.default_rng(1)
    ref, fast = SensorEncoder(), SensorEncoder()
    for _ in range(200):
        v = rng.normal(0.0, 1.0, N_SENSOR_CHANNELS) * 10.0 ** rng.integers(-3, 6, N_SENSOR_CHANNELS)
        _same_frames(ref.encode(sensors_from_vector(v)), fast.encode_vector(v))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("channel", [0, sensor_channel("heading_rad"),
                                     sensor_channel("wheel_load_n", 2)])
def test_non_finite_raises_as_encode(bad, channel) -> None:
    v = np.zeros(N_SENSOR_CHANNELS)
    v[channel] = bad
    with pytest.raises(ValueError) as want:
        SensorEncoder().encode(sensors_from_vector(v))
    with pytest.raises(ValueError) as got:
        SensorEncoder().encode_vector(v)
    assert str(got.value) == str(want.value)


@settings(max_examples=500, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, width=64)
       | st.integers(-40, 40).map(lambda n: n * math.pi))
def test_remainder_port_equals_math_remainder(x) -> None:
    for y in (2.0 * math.pi, 1.0, 0.75):
        for half_way in (2.5, -2.5, 1.5, 0.375, -1.125):  # ties go to the even multiple
            assert remainder(half_way, y) == math.remainder(half_way, y)
        want = math.remainder(x, y)
        got = remainder(x, y)
        assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), (x, y)
