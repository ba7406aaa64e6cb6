"""The compiled input and load stages of Controller.step against their readable forms.

Oracles: ``ecu.inputs.InputStageReference`` (Sanitiser -> SignalConditioner -> SlowSignals,
field by field in Python and numpy), ``ecu.loads.LoadStageReference`` (estimate_loads and
the numpy low-pass) and ``ecu.estimation.WheelSpeedObserver``. Equal bit for bit (the sign of
a zero included), with exactly the same fault lists, over random frame sequences with NaN,
inf, out-of-range, boundary and wrongly typed values. The sanitiser's windows are checked
at their exact edges: the limit passes, the next float beyond it is a fault.
"""

from __future__ import annotations

import copy
import decimal
import math
from dataclasses import asdict, replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dbc.types import Sensors
from ecu import Calibration, Controller, Options
from ecu import _step_kernel as k
from ecu.estimation import WheelSpeedObserver
from ecu.inputs import (
    ARRAY_NAMES,
    ARRAY_RANGES,
    SCALAR_NAMES,
    SCALAR_RANGES,
    InputStage,
    InputStageReference,
    Sanitiser,
)
from ecu.loads import LoadStage, LoadStageReference
from ecu.reference import YawRateReference

CAL = Calibration.load("default")
SLOW = {"susp_travel_m": 2, "wheel_load_n": 2}


def bits(x: object) -> bytes:
    """The exact float64 bit pattern(s) of x: equal bits, not only equal values."""
    return np.asarray(x, dtype=np.float64).tobytes()


def assert_frames_equal(a: Sensors, b: Sensors) -> None:
    for name in SCALAR_NAMES:
        va, vb = getattr(a, name), getattr(b, name)
        assert type(va) is float and type(vb) is float, name
        assert bits(va) == bits(vb), (name, va, vb)
    for name in ARRAY_NAMES:
        assert bits(getattr(a, name)) == bits(getattr(b, name)), name


# --- strategies: values a sensor field may carry -------------------------------------------
def _scalar(lim: float) -> st.SearchStrategy:
    plain = st.floats(-1.2 * lim, 1.2 * lim, allow_nan=False)
    edges = st.sampled_from([lim, -lim, math.nextafter(lim, math.inf),
                             math.nextafter(-lim, -math.inf), 0.0, -0.0, math.pi, -math.pi,
                             math.nan, math.inf, -math.inf, 1e300])
    wrong = st.sampled_from([1, -3, True, False, "1.5", "abc", None, 1j, 2**70, 10**400,
                             decimal.Decimal("0.25"), [1.0], np.float32(0.5), np.int64(2),
                             np.float64(-0.75), np.bool_(True), np.array(0.5)])
    return st.one_of(plain, plain, plain, edges, wrong, plain.map(np.float64))


def _array(lo: float, hi: float) -> st.SearchStrategy:
    span = hi - lo
    elem = st.one_of(st.floats(lo - 0.2 * span, hi + 0.2 * span, allow_nan=False),
                     st.sampled_from([lo, hi, math.nextafter(lo, -math.inf),
                                      math.nextafter(hi, math.inf), math.nan, math.inf, -0.0]))
    four = st.lists(elem, min_size=4, max_size=4)
    return st.one_of(
        four.map(np.array), four.map(np.array), four.map(np.array),
        four,  # a list: the general path
        four.map(lambda v: np.array(v)[::-1].copy()[::-1]),  # a strided view
        four.map(lambda v: np.array(v, dtype=np.float32)),
        st.lists(elem, min_size=3, max_size=3).map(np.array),  # wrong length
        st.lists(elem, min_size=8, max_size=8).map(np.array),
        four.map(lambda v: np.array(v).reshape(4, 1)),  # wrong shape
        st.sampled_from([None, "abcd", [1.0, "x", 2.0, 3.0], [1, 2, 3, 4]]),
    )


FRAME = st.fixed_dictionaries(
    {**{name: _scalar(lim) for name, lim in SCALAR_RANGES},
     **{name: _array(lo, hi) for name, lo, hi in ARRAY_RANGES}}
)


def _frame(values: dict) -> Sensors:
    s = Sensors()
    for name, v in values.items():
        object.__setattr__(s, name, copy.deepcopy(v))
    return s


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(frames=st.lists(FRAME, min_size=1, max_size=12), reset_at=st.integers(0, 12))
def test_input_stage_equals_the_reference_chain(frames: list[dict], reset_at: int) -> None:
    fast, ref = InputStage(CAL, SLOW), InputStageReference(CAL, SLOW)
    for j, values in enumerate(frames):
        if j == reset_at:
            fast.reset()
            ref.reset()
        a, fa = fast.apply(_frame(values))
        b, fb = ref.apply(_frame(values))
        assert fa == fb
        assert_frames_equal(a, b)


def _random_sensors(rng: np.random.Generator) -> Sensors:
    s = Sensors()
    for name, lim in SCALAR_RANGES:
        v = float(rng.uniform(-1.2, 1.2) * lim)
        if rng.random() < 0.05:
            v = float(rng.choice([math.nan, math.inf, -math.inf]))
        setattr(s, name, v if rng.random() > 0.05 else np.float64(v))
    for name, lo, hi in ARRAY_RANGES:
        a = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), 4)
        a[rng.random(4) < 0.7] = rng.uniform(lo, hi, 4)[:1]
        if rng.random() < 0.1:
            a[rng.integers(4)] = math.nan
        setattr(s, name, a)
    return s


@pytest.mark.parametrize("slow", [SLOW, {}, {"steer_rad": 3, "wheel_load_n": 2}])
def test_input_stage_equals_the_reference_over_long_runs(slow: dict[str, int]) -> None:
    """The filters' memories over hundreds of periods (hypothesis' sequences are short)."""
    rng = np.random.default_rng(4)
    fast, ref = InputStage(CAL, slow), InputStageReference(CAL, slow)
    for j in range(600):
        if j == 350:
            fast.reset()
            ref.reset()
        s = _random_sensors(rng)
        if j % 50 == 7:
            s.steer_rad = [0.1, 0.2, 0.3, 0.4]
        if j % 50 == 9:
            s.torque_nm = np.zeros(3)
        a, fa = fast.apply(copy.deepcopy(s))
        b, fb = ref.apply(copy.deepcopy(s))
        assert fa == fb
        assert_frames_equal(a, b)


def test_input_stage_default_slow_fields_come_from_the_dbc() -> None:
    """Oracle: the DBC's 20 ms messages carry the jounce and the transducer loads."""
    stage = InputStage(CAL)
    n = {name: int(stage.ints[k.I_SLOW_N + j]) for j, name in enumerate(ARRAY_NAMES)}
    assert n == {"wheel_speed_rad_s": 1, "steer_rad": 1, "susp_travel_m": 2, "torque_nm": 1,
                 "wheel_load_n": 2}


def test_fault_list_names_exactly_the_bad_fields_in_field_order() -> None:
    s = Sensors(vx_mps=22.0, wheel_load_n=CAL.static_fz_n.copy())
    s.y_m, s.ax_mps2 = math.nan, "bad"
    s.torque_nm = np.array([0.0, 0.0, 6000.0, 0.0])
    s.steer_rad = np.zeros(3)
    for stage in (InputStage(CAL), InputStageReference(CAL)):
        _, faults = stage.apply(copy.deepcopy(s))
        assert faults == ("ax_mps2", "y_m", "steer_rad", "torque_nm")
        _, faults = stage.apply(Sensors(wheel_load_n=CAL.static_fz_n.copy()))
        assert faults == ()


# --- exact window edges --------------------------------------------------------------------
def _held_fast(stage: InputStage, name: str) -> object:
    if name in SCALAR_NAMES:
        return float(stage.state[k.S_HELD + SCALAR_NAMES.index(name)])
    j = k.S_HELD_ARRAYS + 4 * ARRAY_NAMES.index(name)
    return stage.state[j:j + 4].copy()


@pytest.mark.parametrize(("name", "lim"), SCALAR_RANGES)
def test_scalar_window_edges(name: str, lim: float) -> None:
    """+-lim is taken over; the next float beyond either edge is a fault, the held value
    stays."""
    fast, ref = InputStage(CAL), Sanitiser(CAL)
    for edge in (lim, -lim):
        beyond = math.nextafter(edge, math.copysign(math.inf, edge))
        for value, ok in ((edge, True), (beyond, False)):
            s = Sensors(**{name: 0.25 * edge})
            fast.apply(s)
            ref.apply(s)
            s = Sensors(**{name: value})
            _, f_fast = fast.apply(s)
            _, f_ref = ref.apply(s)
            want = value if ok else 0.25 * edge
            assert f_fast == f_ref == (() if ok else (name,))
            assert _held_fast(fast, name) == getattr(ref.good, name) == want


@pytest.mark.parametrize(("name", "lo", "hi"), ARRAY_RANGES)
def test_array_window_edges(name: str, lo: float, hi: float) -> None:
    """lo and hi are taken over per element; the next float beyond is a fault for the array,
    that element keeps its held value and the others are taken over."""
    fast, ref = InputStage(CAL), Sanitiser(CAL)
    mid = 0.5 * (lo + hi)
    for edge, beyond in ((lo, math.nextafter(lo, -math.inf)), (hi, math.nextafter(hi, math.inf))):
        base = Sensors(**{name: np.full(4, mid)})
        fast.apply(base)
        ref.apply(copy.deepcopy(base))
        s = Sensors(**{name: np.array([edge, edge, mid, edge])})
        assert fast.apply(s)[1] == ref.apply(copy.deepcopy(s))[1] == ()
        assert np.array_equal(_held_fast(fast, name), [edge, edge, mid, edge])
        s = Sensors(**{name: np.array([beyond, edge, 0.25 * lo + 0.75 * hi, edge])})
        assert fast.apply(s)[1] == ref.apply(copy.deepcopy(s))[1] == (name,)
        want = [edge, edge, 0.25 * lo + 0.75 * hi, edge]
        assert np.array_equal(_held_fast(fast, name), want)
        assert np.array_equal(getattr(ref.good, name), want)


# --- load stage ----------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["ltrpz", "ltxy", "st", "true"])
@pytest.mark.parametrize("tau_s", [0.0, 0.02])
def test_load_stage_equals_estimate_loads_through_the_lowpass(kind: str, tau_s: float) -> None:
    rng = np.random.default_rng(12)
    fast = LoadStage(kind, CAL, tau_s, CAL.period_s)
    ref = LoadStageReference(kind, CAL, tau_s, CAL.period_s)
    for j in range(300):
        if j == 200:
            fast.reset()
            ref.reset()
        s = Sensors(ax_mps2=float(rng.uniform(-12, 12)), ay_mps2=float(rng.uniform(-12, 12)),
                    az_mps2=float(rng.uniform(-5, 5)), pitch_rad=float(rng.uniform(-0.1, 0.1)),
                    roll_rad=float(rng.uniform(-0.1, 0.1)),
                    susp_travel_m=rng.uniform(-0.1, 0.1, 4),
                    wheel_load_n=rng.uniform(0.0, 9e3, 4))
        if j % 40 == 5:
            s.ay_mps2 = 45.0  # a wheel lifts: the FZ_MIN_N clip
        if j % 40 == 6:
            s.susp_travel_m = list(s.susp_travel_m)  # not an array: the general path
        got, want = fast.apply(s), ref.apply(s)
        assert bits(got) == bits(want)
        assert got is not s.wheel_load_n


def test_load_stage_refuses_a_wrong_wheel_array() -> None:
    with pytest.raises(ValueError):
        LoadStage("ltrpz", CAL, 0.02, CAL.period_s).apply(Sensors(susp_travel_m=np.zeros(3)))
    with pytest.raises(ValueError):
        LoadStage("LTRPZ", CAL, 0.02, CAL.period_s)


# --- wheel-speed observer ------------------------------------------------------------------
def test_wheel_speed_observer_kernel_equals_the_observer() -> None:
    rng = np.random.default_rng(3)
    obs = WheelSpeedObserver(0.015, CAL.period_s)
    state, out = np.zeros(k.N_WHEEL_STATE), np.zeros(4)
    for _ in range(200):
        enc = rng.normal(70.0, 2.0, 4)
        torque, fx = rng.normal(0.0, 300.0, 4), rng.normal(0.0, 2e3, 4)
        k.wheel_speed_observer(enc, torque, fx, CAL.wheel_radius_m, CAL.wheel_inertia_kgm2,
                               0.5 * obs.period_s, obs.gain, state, out)
        rate = (torque - CAL.wheel_radius_m * fx) / CAL.wheel_inertia_kgm2
        assert bits(out) == bits(obs(enc.tolist(), rate.tolist()))


# --- the whole step --------------------------------------------------------------------------
REF = YawRateReference(np.array([0.0, 0.5, 1.0, 10.0]), np.array([0.0, 0.0, 0.3, 0.3]),
                       np.full(4, 22.0))


@pytest.mark.parametrize("opts", [Options(), Options(load="true", steering="normal"),
                                  Options(load="ltxy")])
def test_controller_with_the_readable_stages_gives_the_same_steps(opts: Options) -> None:
    """Oracle: the same controller with InputStageReference and LoadStageReference in place
    of the compiled stages: every Diagnostics field (timing aside) and command bit-equal."""
    cal = replace(CAL, alloc_afv_wheel_speed_tau_s=0.015)
    fast, slow = Controller(cal, opts), Controller(cal, opts)
    slow._inputs = InputStageReference(cal)
    slow._loads = LoadStageReference(opts.load, cal, cal.load_filter_s, cal.period_s)
    rng = np.random.default_rng(9)
    w = 22.0 / cal.wheel_radius_m
    for j in range(120):
        s = Sensors(vx_mps=22.0 + 0.01 * j, ay_mps2=0.05 * j, yaw_rate_rad_s=0.002 * j,
                    heading_rad=0.0004 * j * j, x_m=0.22 * j, az_mps2=float(rng.normal(0, 0.2)),
                    wheel_speed_rad_s=w + rng.normal(0.0, 0.1, 4),
                    torque_nm=rng.normal(0.0, 40.0, 4), steer_rad=rng.normal(0.0, 0.01, 4),
                    susp_travel_m=rng.normal(0.0, 0.01, 4),
                    wheel_load_n=cal.static_fz_n + rng.normal(0.0, 50.0, 4))
        if j % 17 == 5:
            s.vx_mps = math.nan
        if j % 23 == 7:
            s.steer_rad[2] = math.inf
        oa, ob = fast.step(copy.deepcopy(s), REF), slow.step(copy.deepcopy(s), REF)
        assert bits(oa.commands.torque_nm) == bits(ob.commands.torque_nm)
        assert bits(oa.commands.steer_rad) == bits(ob.commands.steer_rad)
        da, db = asdict(oa.diagnostics), asdict(ob.diagnostics)
        da.pop("timing_us")
        db.pop("timing_us")
        assert da.keys() == db.keys()
        for key, va in da.items():
            vb = db[key]
            if isinstance(va, np.ndarray):
                assert bits(va) == bits(vb), key
            else:
                assert va == vb or (va != va and vb != vb), key


ODD_SCALARS = [3, -2, True, np.bool_(False), np.float32(0.1), np.int64(-4), np.uint8(7),
               np.float16(0.3), 2**63 + 5, 10**400, -(10**30), "0.5", " 2 ", "nan", "x", None,
               1 + 0j, np.complex128(2.0), decimal.Decimal("0.1"), np.array(0.3), np.array([0.3])]


@pytest.mark.filterwarnings("ignore::numpy.exceptions.ComplexWarning")
@pytest.mark.parametrize("value", ODD_SCALARS, ids=repr)
def test_odd_scalar_types_give_the_reference_result(value: object) -> None:
    """Each oddly typed value alone in an otherwise clean frame: whichever path the compiled
    stage takes (numba's own conversion or the general one), float(value) or a fault."""
    fast, ref = InputStage(CAL), InputStageReference(CAL)
    for name in SCALAR_NAMES:
        s = Sensors(vx_mps=20.0, wheel_load_n=CAL.static_fz_n.copy())
        object.__setattr__(s, name, value)
        a, fa = fast.apply(copy.deepcopy(s))
        b, fb = ref.apply(copy.deepcopy(s))
        assert fa == fb, name
        assert_frames_equal(a, b)
