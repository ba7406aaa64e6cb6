"""The lower layer's one-call period (``Actuation.step`` / ``commit``) against its oracle.

Oracles: ``ActuationReference.step`` (the readable composition of eq. (4), the capped inverse tire,
eq. (35)/(37), the slip limiter and eq. (24) in plain Python), stepped side by side with the
compiled class over random sequences, for every option (steering ff / normal, compensation on / off,
target splits, reversal horizons, their quadratic target prediction and force tolerance, and taps at
their off and on values, each declared actuator model, the motor's regenerative limit active and
faded, the slip limiter in and out of its range, missing wheel speeds and last commands, non-finite
forces, resets); a twin controller with the readable layer in a closed loop; and CPython's
``math.hypot`` for the kernel's ``py_hypot``. Equal bit for bit.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dbc.types import Commands
from ecu.actuation import (
    STATUS_ALPHA_ZEROED,
    STATUS_NONFINITE_COMMAND,
    Actuation,
    ActuationReference,
)
from ecu.actuation import _kernel as kernel
from ecu.calibration import Calibration
from ecu.controller import Controller
from ecu.options import Options
from ecu.tire import BrushTire
from plant import Plant, VehicleParams
from sil.scenario.maneuvers import build_dlc

CAL = Calibration.load("default")


def _bits(x: object) -> list[tuple[float, float] | str]:
    """Values with the sign of each zero (0.0 == -0.0 otherwise); any NaN as "nan"."""
    return [(v, math.copysign(1.0, v)) if v == v else "nan"
            for v in np.asarray(x, dtype=float).tolist()]


@given(st.floats(allow_nan=True, allow_infinity=True),
       st.floats(allow_nan=True, allow_infinity=True))
@settings(max_examples=3000, deadline=None)
def test_py_hypot_is_cpythons_hypot(x: float, y: float) -> None:
    got, want = kernel.py_hypot(x, y), math.hypot(x, y)
    assert (got == want and math.copysign(1.0, got) == math.copysign(1.0, want)) or (
        math.isnan(got) and math.isnan(want))


def test_py_hypot_over_every_scale_and_near_ties() -> None:
    """200k pairs per scale, subnormal to huge, and pairs of very different size (where
    libm's hypot and CPython's part most often): equal to CPython's bit for bit."""
    rng = np.random.default_rng(7)
    for scale in (1e-310, 1e-200, 1e-3, 1.0, 30.0, 1e5, 1e200):
        x = rng.normal(0.0, scale, 20000)
        y = np.where(rng.random(20000) < 0.5, rng.normal(0.0, scale, 20000),
                     x * rng.uniform(0.0, 1e-8, 20000))
        got = [kernel.py_hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)]
        want = [math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)]
        assert got == want


_OPTIONS = st.fixed_dictionaries({
    "steering": st.sampled_from(["ff", "normal"]),
    "compensate": st.booleans(),
    "model": st.sampled_from(["hardware", "lag-only", "rate-only", "ideal"]),
    "steer_split_s": st.sampled_from([0.0, 0.01, 0.04]),
    "torque_split_s": st.sampled_from([0.0, 0.01]),
    "steer_reversal": st.sampled_from([0, 1, 10]),
    "torque_reversal": st.sampled_from([0, 1, 4]),
    "steer_quadratic": st.sampled_from([0, 1]),
    "torque_quadratic": st.sampled_from([0, 1]),
    "reversal_force_n": st.sampled_from([0.0, 10.9, 200.0]),
    "taps": st.sampled_from([1, 2, 3]),
    "regen_fade_mps": st.sampled_from([0.0, 1.0, 5.0]),
    "observer_gain": st.sampled_from([0.0, 0.05, 1.0]),
    "slip_gain": st.sampled_from([0.0, 40.0]),
    "seed": st.integers(0, 2**32 - 1),
})


def _calibration(o: dict) -> Calibration:
    return replace(
        CAL.declare_actuators(o["model"]),
        compensation_steer_split_s=o["steer_split_s"],
        compensation_torque_split_s=o["torque_split_s"],
        compensation_steer_reversal_periods=o["steer_reversal"],
        compensation_torque_reversal_periods=o["torque_reversal"],
        compensation_steer_reversal_quadratic=o["steer_quadratic"],
        compensation_torque_reversal_quadratic=o["torque_quadratic"],
        compensation_reversal_force_n=o["reversal_force_n"],
        compensation_steer_taps=o["taps"], compensation_torque_taps=o["taps"],
        regen_fade_mps=o["regen_fade_mps"], actuator_observer_gain=o["observer_gain"],
        slip_control_gain_nm_s=o["slip_gain"],
    )


def _period(rng: np.random.Generator, k: int, last: Commands) -> tuple:
    """One period's inputs: forces to 1.3 mu Fz (the inverse tire's cap), loads, speeds
    (some below V_MIN), wheel speeds near standstill (regenerative limit faded) or at
    slip ratios on both sides of the limiter's range, now and then NaN forces, numpy
    scalars, no wheel speed or no last command."""
    f = rng.normal(0.0, 2500.0, 8)
    if k % 23 == 11:
        f[rng.integers(8)] = math.nan
    fz = CAL.static_fz_n * rng.uniform(0.2, 1.5, 4)
    mu = float(rng.uniform(0.3, 1.1))
    vx = float(rng.choice([rng.uniform(0.0, 1.5), rng.uniform(1.5, 40.0)]))
    vy, yaw = float(rng.normal(0.0, 0.8)), float(rng.normal(0.0, 0.4))
    travel = rng.normal(0.0, 0.03, 4)
    t_meas = rng.uniform(-1500.0, 1500.0, 4)
    s_meas = rng.uniform(-0.6, 0.6, 4)
    ws = np.where(rng.random(4) < 0.3, rng.uniform(-3.0, 3.0, 4),
                  vx / CAL.wheel_radius_m * (1.0 + rng.uniform(-0.6, 0.6, 4)))
    accel = float(rng.normal(0.0, 4.0))
    if k % 4 == 1:  # numpy scalars, as a numpy expression upstream would give them
        accel, mu, vx, vy, yaw = map(np.float64, (accel, mu, vx, vy, yaw))
    return (f, accel, fz, mu, vx, vy, yaw, travel, t_meas, s_meas,
            ws if k % 7 else None, last if k % 5 else None)


def _same_state(fast: Actuation, ref: ActuationReference) -> None:
    """The compiled state arrays hold what the reference's lists hold (the masked last
    bits of a state value would show in the outputs only now and then)."""
    state, flags = fast._state, fast._flags
    if ref._wheel_vx is None:
        assert fast._wheel_vx is None
    else:
        assert _bits(state[kernel.S_WHEEL_VX]) == _bits(ref._wheel_vx)
    if ref._est_torque is None:
        assert not flags[kernel.F_EST]
    else:
        assert _bits(state[kernel.S_EST_T]) == _bits(ref._est_torque)
        assert _bits(state[kernel.S_EST_S]) == _bits(ref._est_steer)
        assert _bits(state[kernel.S_REGEN]) == _bits(ref._regen)
    if ref._cmd_t is not None:
        assert _bits(state[kernel.S_CMD_T]) == _bits(ref._cmd_t)
        assert _bits(state[kernel.S_STEP_T]) == _bits(ref._step_t)
        assert _bits(state[kernel.S_STEP_S]) == _bits(ref._step_s)


def _run_side_by_side(fast: ActuationReference, ref: ActuationReference, seed: int,
                      n: int = 40, as_lists: bool = False) -> set[int]:
    rng = np.random.default_rng(seed)
    last = Commands()
    statuses = set()
    for k in range(n):
        if k == n // 2:
            fast.reset()
            ref.reset()
        args = _period(rng, k, last)
        fast_args = args
        if as_lists and k % 3 == 0:  # inputs the kernel does not take as they are
            fast_args = tuple(a.tolist() if isinstance(a, np.ndarray) else a for a in args)
        assert _bits(fast.window_steer_rad(args[9], args[11])) == \
            _bits(ref.window_steer_rad(args[9], args[11]))
        got = fast.step(*fast_args)
        want = ref.step(*fast_args)
        for g, w in zip(got[:4], want[:4], strict=True):
            assert _bits(g) == _bits(w)
        assert got[4] == want[4]
        statuses.add(got[4])
        # the limiter's output: near the demand, bounded, finite
        tq = np.nan_to_num(np.clip(got[0] + rng.normal(0.0, 40.0, 4), -1250.0, 1250.0))
        st_ = np.nan_to_num(np.clip(got[1] + rng.normal(0.0, 0.004, 4), -0.6, 0.6))
        if isinstance(fast, Actuation):
            _same_state(fast, ref)
        fast.commit(tq, st_)
        ref.commit(tq, st_)
        if isinstance(fast, Actuation):
            _same_state(fast, ref)
        last = Commands(torque_nm=tq, steer_rad=st_)
    return statuses


@given(_OPTIONS)
@settings(max_examples=150, deadline=None)
def test_one_call_step_equals_the_readable_step(o: dict) -> None:
    cal = _calibration(o)
    fast = Actuation(cal, steering=o["steering"], compensate_dynamics=o["compensate"])
    ref = ActuationReference(cal, steering=o["steering"], compensate_dynamics=o["compensate"])
    _run_side_by_side(fast, ref, o["seed"])


@given(_OPTIONS)
@settings(max_examples=30, deadline=None)
def test_the_fallback_for_other_input_types_equals_the_readable_step(o: dict) -> None:
    """Lists instead of arrays every third period (for both sides: the inverse tire's
    numpy form takes lists): the compiled methods one by one, on the same state as the
    one-call path."""
    cal = _calibration(o)
    fast = Actuation(cal, steering=o["steering"], compensate_dynamics=o["compensate"])
    ref = ActuationReference(cal, steering=o["steering"], compensate_dynamics=o["compensate"])
    _run_side_by_side(fast, ref, o["seed"], as_lists=True)


def test_every_status_bit_is_reached_and_a_custom_tire_is_used() -> None:
    """The sequences above do reach both status bits (NaN forces give NaN slip angles and
    torques); a custom inverse tire goes through the readable composition."""
    seen = _run_side_by_side(Actuation(CAL), ActuationReference(CAL), 3, n=60)
    assert STATUS_ALPHA_ZEROED | STATUS_NONFINITE_COMMAND in seen and 0 in seen
    tire = BrushTire.from_calibration(CAL)

    def fn(fy, fz, mu, fx):
        return 0.5 * tire.slip_angle_for(fy, fz, mu, fx)

    _run_side_by_side(Actuation(CAL, slip_angle_fn=fn), ActuationReference(CAL, slip_angle_fn=fn),
                      4)


def test_construction_leaves_the_state_fresh() -> None:
    """The kernels are called once at construction (so the first period loads nothing);
    the state is reset after it: the first step starts from the measurement."""
    act = Actuation(CAL)
    assert not act._flags.any()
    assert np.isinf(act._state[kernel.S_REGEN]).all()
    assert np.array_equal(act.window_steer_rad(np.full(4, 0.1), None), np.full(4, 0.1))


@pytest.mark.parametrize("opts", [Options(), Options(steering="normal"),
                                  Options(compensation="off"),
                                  Options(objective="jz", compensation="on")])
def test_controller_with_the_readable_layer_gives_the_same_run(opts: Options) -> None:
    """Closed loop (plant in-process, DLC at 80 km/h, 3 s): a twin controller whose lower
    layer is ``ActuationReference`` is fed the same sensor frames; every command and
    every diagnostic of the lower layer is equal bit for bit."""
    man = build_dlc(speed_mps=80.0 / 3.6)
    plant = Plant(VehicleParams.load("default"), vx0=80.0 / 3.6, actuators="hardware")
    cal = Calibration.load("default")
    ctl, twin = Controller(cal, opts), Controller(cal, opts)
    twin.actuation = ActuationReference(cal, steering=opts.steering,
                                        compensate_dynamics=opts.compensates)
    for _ in range(300):
        s = plant.sensors()
        out, want = ctl.step(copy.deepcopy(s), man.reference), twin.step(s, man.reference)
        for name in ("torque_nm", "steer_rad"):
            assert _bits(getattr(out.commands, name)) == _bits(getattr(want.commands, name))
        d, w = out.diagnostics, want.diagnostics
        for name in ("steer_target_rad", "slip_angle_rad", "f_alloc", "achieved"):
            assert _bits(getattr(d, name)) == _bits(getattr(w, name))
        assert d.errors == w.errors
        plant.command(torque_nm=out.commands.torque_nm, steer_rad=out.commands.steer_rad)
        plant.advance(0.01)


def test_arrays_and_float_scalars_take_the_one_call_path(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """The controller's inputs (float64 (4,) arrays, float or numpy scalars) never reach
    the method-by-method fallback, so the tests above do compare the kernel."""
    act = Actuation(CAL)

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("fallback taken")

    monkeypatch.setattr(ActuationReference, "step", refuse)
    rng = np.random.default_rng(5)
    last = Commands()
    for k in range(8):
        tq, st_, *_ = act.step(*_period(rng, k, last))
        last = Commands(torque_nm=np.nan_to_num(tq), steer_rad=np.nan_to_num(st_))
