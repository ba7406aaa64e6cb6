"""Controller.step: time keeping, input sanitising, reset, diagnostics."""

from __future__ import annotations

import copy
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dbc import limits
from dbc.types import Sensors
from ecu import Calibration, Controller, Options
from ecu.inputs import ARRAY_RANGES as _ARRAY_RANGES
from ecu.inputs import SCALAR_RANGES as _SCALAR_RANGES
from ecu.reference import YawRateReference

CAL = Calibration.load("default")
REF = YawRateReference(np.array([0.0, 0.5, 1.0, 10.0]), np.array([0.0, 0.0, 0.3, 0.3]),
                       np.full(4, 22.0))


def _cruise() -> Sensors:
    w = 22.0 / CAL.wheel_radius_m
    return Sensors(vx_mps=22.0, wheel_speed_rad_s=np.full(4, w),
                   wheel_load_n=CAL.static_fz_n.copy())


def test_time_is_cycle_times_period_and_reference_follows() -> None:
    """Oracle: definition of the ECU clock (cycle x 10 ms) and of the profile (linear ramp
    0 -> 0.3 rad/s over 0.5-1.0 s)."""
    ctl = Controller(CAL, Options())
    for k in range(80):
        d = ctl.step(_cruise(), REF).diagnostics
        assert d.cycle == k and math.isclose(d.time_s, k * 0.01)
    assert math.isclose(d.yaw_rate_ref_rad_s, 0.3 * (0.79 - 0.5) / 0.5, rel_tol=1e-9)


def test_diagnostics_shapes_and_timing() -> None:
    """Oracle: the contract of docs/CONTRACTS.md (shapes) and timing sums (stages <= total)."""
    d = Controller(CAL, Options()).step(_cruise(), REF).diagnostics
    assert d.demand.shape == (3,) and d.f_alloc.shape == (8,) and d.fz_hat.shape == (4,)
    assert d.polygons is not None and d.polygons.shape[0] == 4 and d.polygons.shape[2] == 2
    stages = sum(v for k, v in d.timing_us.items() if k != "total")
    assert 0.0 < stages <= d.timing_us["total"] + 1e-6
    assert isinstance(d.solver_status, int) and isinstance(d.fallback, str)


_BAD = st.sampled_from([math.nan, math.inf, -math.inf, 1e12, -1e12])


@settings(max_examples=40, deadline=None)
@given(
    seq=st.lists(
        st.tuples(
            st.sampled_from([n for n, _ in _SCALAR_RANGES] + [n for n, _, _ in _ARRAY_RANGES]),
            _BAD,
            st.integers(0, 3),
        ),
        min_size=1,
        max_size=12,
    )
)
def test_bad_sensor_values_never_reach_outputs(seq: list[tuple[str, float, int]]) -> None:
    """Oracle: Table I limits (dbc.limits): whatever non-finite or absurd sensor value comes
    in, every command is finite and within the magnitude limits, and the fault is flagged."""
    ctl = Controller(CAL, Options())
    for name, bad, wheel in seq:
        s = _cruise()
        v = getattr(s, name)
        if isinstance(v, np.ndarray):
            v[wheel] = bad
        else:
            setattr(s, name, bad)
        out = ctl.step(s, REF)
        c = out.commands
        assert np.all(np.isfinite(c.torque_nm)) and np.all(np.isfinite(c.steer_rad))
        assert np.all(np.abs(c.torque_nm) <= limits.TORQUE_MAX_NM)
        assert np.all(np.abs(c.steer_rad) <= limits.STEER_MAX_RAD + 1e-12)
        assert name in out.diagnostics.sensor_faults
        d = out.diagnostics
        assert np.all(np.isfinite(d.demand)) and np.all(np.isfinite(d.f_alloc))


def test_bad_value_is_replaced_by_last_good() -> None:
    """Oracle: hold-last-good: a NaN vx gives exactly the output of repeating the last good
    vx (two controllers, same history)."""
    a, b = Controller(CAL, Options()), Controller(CAL, Options())
    s0 = _cruise()
    s0.vx_mps = 21.5
    a.step(copy.deepcopy(s0), REF)
    b.step(copy.deepcopy(s0), REF)
    s1 = _cruise()
    s1.ay_mps2 = 1.0
    s_bad = copy.deepcopy(s1)
    s_bad.vx_mps = math.nan
    s_good = copy.deepcopy(s1)
    s_good.vx_mps = 21.5
    oa = a.step(s_bad, REF)
    ob = b.step(s_good, REF)
    np.testing.assert_array_equal(oa.commands.torque_nm, ob.commands.torque_nm)
    np.testing.assert_array_equal(oa.commands.steer_rad, ob.commands.steer_rad)
    assert oa.diagnostics.sensor_faults == ("vx_mps",) and ob.diagnostics.sensor_faults == ()


def test_reset_reproduces_a_run() -> None:
    """Oracle: determinism: after reset() the same inputs give bit-identical outputs."""
    ctl = Controller(CAL, Options())
    seq = []
    for k in range(60):
        s = _cruise()
        s.yaw_rate_rad_s = 0.004 * k
        s.ay_mps2 = 0.1 * k
        seq.append(s)
    first = [ctl.step(copy.deepcopy(s), REF).commands for s in seq]
    ctl.reset()
    again = [ctl.step(copy.deepcopy(s), REF).commands for s in seq]
    for c1, c2 in zip(first, again, strict=True):
        np.testing.assert_array_equal(c1.torque_nm, c2.torque_nm)
        np.testing.assert_array_equal(c1.steer_rad, c2.steer_rad)
    assert ctl.cycle == 60


def test_options_validated_and_frozen() -> None:
    """Oracle: the documented option sets: defaults are the full method; anything else raises."""
    import dataclasses

    import pytest

    o = Options()
    assert (o.load, o.objective, o.constraint, o.steering) == ("ltrpz", "jd", "afv", "ff")
    for bad in ({"load": "LTRPZ"}, {"objective": "jq"}, {"constraint": "square"},
                {"steering": "bump"}):
        with pytest.raises(ValueError):
            Options(**bad)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.load = "st"  # type: ignore[misc]


def test_afv_slip_window_reads_the_wheel_speed_observer() -> None:
    """Oracle: ecu.estimation.WheelSpeedObserver fed the same encoder speeds and the
    wheel accelerations (T - r Fx_hat) / I_w; with time constant 0 the window reads the
    encoder itself."""
    from dataclasses import replace

    from ecu.estimation import WheelSpeedObserver

    rng = np.random.default_rng(5)
    for tau in (0.0, 0.015):
        cal = replace(CAL, alloc_afv_wheel_speed_tau_s=tau)
        ctl = Controller(cal, Options())
        ref = WheelSpeedObserver(tau, cal.period_s)
        for _ in range(30):
            s = _cruise()
            s.wheel_speed_rad_s = s.wheel_speed_rad_s + rng.normal(0.0, 0.05, 4)
            s.torque_nm = rng.normal(0.0, 50.0, 4)
            ctl.step(s, REF)
            rate = (ctl._ci.torque_nm - cal.wheel_radius_m * ctl._fx_now) / cal.wheel_inertia_kgm2
            want = ref(s.wheel_speed_rad_s.tolist(), rate.tolist())
            got = np.asarray(ctl._ci.wheel_speed_rad_s)
            assert np.allclose(got, want, atol=1e-12)
            if tau == 0.0:
                assert np.array_equal(got, s.wheel_speed_rad_s)
