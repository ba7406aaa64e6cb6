"""The plant's flat sensor vector, the path from state to sensor frames.

Oracles: ``Plant.true_sensors`` (built from the ``PlantState`` dataclass) for ideal
sensors; for realistic ones a second ``SensorModel`` of the same spec and seed fed
``true_sensors()`` through ``measure`` (the per-field form); numpy's own one-at-a-time
draws for the block-drawn normals; and ``SensorEncoder.encode(plant.sensors())`` for the
frames ``PlantCore.publish`` sends.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dbc import SensorEncoder
from dbc.types import sensors_to_vector
from plant import Plant, VehicleParams
from plant.core import PlantCore
from plant.sensors import _NORMALS_PER_BLOCK, SensorModel

PARAMS = VehicleParams.load("default")


def _drive(plant: Plant, k: int) -> None:
    d = math.radians(3.0) * math.sin(2.0 * math.pi * k * 0.01 / 1.5)
    plant.command(torque_nm=[80.0, 80.0, -40.0, 60.0], steer_rad=[d, d, -0.2 * d, -0.2 * d])
    plant.advance(0.01)


def test_ideal_vector_is_the_true_sensors() -> None:
    p = Plant(PARAMS, vx0=20.0, sensors="ideal")
    for k in range(150):
        assert np.array_equal(p.sensor_vector(), sensors_to_vector(p.true_sensors())), k
        _drive(p, k)


def test_realistic_vector_equals_measure_of_the_truth() -> None:
    p = Plant(PARAMS, vx0=20.0, sensors="realistic", seed=5)
    ref = SensorModel(PARAMS.sensor_spec, seed=5)
    for k in range(2 * _NORMALS_PER_BLOCK + 7):  # across blocks of drawn normals
        want = sensors_to_vector(ref.measure(p.t, p.true_sensors()))
        got = p.sensor_vector().copy()
        assert np.array_equal(got, want), k
        # one measurement per plant time: sensors() shares it, draws nothing new
        assert np.array_equal(sensors_to_vector(p.sensors()), want)
        assert np.array_equal(p.sensor_vector(), want)
        _drive(p, k)


def test_block_normals_are_the_one_at_a_time_stream() -> None:
    m = SensorModel(PARAMS.sensor_spec, seed=9)
    rng = np.random.default_rng(9)
    n = m._normals().size
    rng.standard_normal(n // 2)
    rng.standard_normal(n // 2)
    rng.standard_normal((4, PARAMS.sensor_spec.wheel_speed.teeth))
    first = rng.standard_normal(n)
    m.reset()
    assert np.array_equal(m._normals(), first)
    for _ in range(_NORMALS_PER_BLOCK * 2):
        assert np.array_equal(m._normals(), rng.standard_normal(n))


@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
def test_publish_sends_the_frames_of_sensors(sensors: str) -> None:
    plant = Plant(PARAMS, vx0=22.0, sensors=sensors, seed=2)
    twin = Plant(PARAMS, vx0=22.0, sensors=sensors, seed=2)
    core = PlantCore(plant, clock=lambda: 0.0)
    ref = SensorEncoder()
    for k in range(60):
        got = core.publish(k * 0.01)
        want = ref.encode(twin.sensors())
        assert [(m.arbitration_id, bytes(m.data), m.dlc) for m in got] == \
            [(m.arbitration_id, bytes(m.data), m.dlc) for m in want], k
        _drive(plant, k)
        _drive(twin, k)


@pytest.mark.parametrize("method", ["period", "count"])
def test_one_call_measurement_equals_the_call_by_call_path(method: str) -> None:
    """``_measure_step`` (one compiled call a sample) against
    ``measure_vector_reference`` (the analogue kernel and the wheel-speed path one by
    one, the oracle): the same measured vectors bit for bit and the same sensor state, on
    random true values with wheels forward, backward and at rest, over uneven time steps."""
    import dataclasses

    spec = PARAMS.sensor_spec
    spec = dataclasses.replace(spec, wheel_speed=dataclasses.replace(spec.wheel_speed,
                                                                     method=method))
    fast, ref = SensorModel(spec, seed=3), SensorModel(spec, seed=3)
    rng = np.random.default_rng(11)
    t = 0.0
    truth = rng.normal(size=33)
    for k in range(400):
        t += float(rng.choice([0.01, 0.01, 0.02, 0.005, 0.0101]))
        truth = truth + 0.05 * rng.normal(size=33)
        truth[13:17] = rng.choice([60.0, -30.0, 0.0, 1e-3]) + rng.normal(size=4)
        out_f, out_r = np.full(33, np.nan), np.full(33, np.nan)
        fast.measure_vector(t, truth, out_f)
        dt = ref._time_step(t)
        ref.measure_vector_reference(t, dt, ref._normals(), truth, out_r)
        assert out_f.tobytes() == out_r.tobytes(), k
        for name in ("_drift", "_angle", "_omega_last", "_omega_out", "_edge_index",
                     "_edge_time", "_ref_index", "_ref_time"):
            assert getattr(fast, name).tobytes() == getattr(ref, name).tobytes(), (k, name)
        assert fast._t_last == ref._t_last
