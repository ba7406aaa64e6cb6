"""Lower layer against its own limits: the torque target split and the reversal rule.

Oracles: the split's step response written out in closed form (as for the steering split);
eq. (24) as the exact one-period inverse of the declared lag (so a one-period horizon never
prefers holding); the two-period horizon cost written out by hand; and a ramp whose target
slows for one period, where the one-period inverse's reversal is g dt - (g - 1) dx and the
held command's model error is (1 - a) times the refused step.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from dbc.types import Commands
from ecu.actuation import Actuation, ActuationReference, compensation_gain
from ecu.actuation import _kernel as kernel
from ecu.calibration import Calibration

CAL = Calibration.load("default")


def _lag_only(**kw: object) -> Calibration:
    """Declared lag without an actuator rate, observer gain 0, one tap, no steering split:
    eq. (24) on the exact model puts the actuator on the target one period later."""
    base = dict(actuator_observer_gain=0.0, compensation_steer_taps=1,
                compensation_torque_taps=1, compensation_steer_split_s=0.0)
    base.update(kw)
    return replace(CAL.declare_actuators("lag-only"), **base)


@pytest.mark.parametrize("cls", [Actuation, ActuationReference])
def test_torque_split_step_response_in_closed_form(cls: type) -> None:
    """Oracle: for a unit step of a motor torque target (above -R, so the motor's lag a)
    the slow part is 1 - c^(k+1), the lag's response to the rest
    (1 - a) c (a^(k+1) - c^(k+1)) / (a - c); eq. (24) puts the motor on their sum one
    period later. Without the split the motor is on the step after one period."""
    dT, tau, ts = CAL.period_s, CAL.tau_drive_s, 0.02
    a, c = math.exp(-dT / tau), math.exp(-dT / ts)

    def run(split_s: float) -> np.ndarray:
        act = cls(_lag_only(compensation_torque_split_s=split_s))
        x, pos = 0.0, []
        for tgt in [0.0] + [100.0] * 30:
            tq, _ = act.commands([tgt] * 4, [0.0] * 4, np.full(4, x), np.zeros(4),
                                 np.full(4, 60.0))
            act.commit(tq, np.zeros(4))
            x = a * x + (1 - a) * float(tq[0])
            pos.append(x)
        return np.array(pos)

    k = np.arange(30)
    want = 1 - c ** (k + 1) + (1 - a) * c * (a ** (k + 1) - c ** (k + 1)) / (a - c)
    np.testing.assert_allclose(run(ts)[1:] / 100.0, want, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(run(0.0)[1:], 100.0, rtol=1e-12)


def test_torque_split_uses_the_friction_brakes_lag_beyond_the_motor() -> None:
    """Oracle: a braking target beyond -R is followed by the friction brake: the split's
    q then decays with the brake's lag a_b = exp(-dT / tau_brake), one step of it by hand."""
    ref = ActuationReference(_lag_only(compensation_torque_split_s=0.02))
    dT = CAL.period_s
    c, ab = math.exp(-dT / 0.02), math.exp(-dT / CAL.tau_brake_s)
    regen = [600.0] * 4
    ref.split_torque_target([0.0] * 4, regen)
    out = ref.split_torque_target([-1000.0] * 4, regen)
    rs = (1 - c) * -1000.0
    assert out[0] == pytest.approx(rs + (1 - ab) * (-1000.0 - rs), rel=1e-12)


def _steer_run(n: int, targets: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """Front-left steer commands and actuator angles (exact declared lag, the limiter's
    window around the last command) for a target sequence with reversal horizon n."""
    cal = _lag_only(compensation_steer_reversal_periods=n)
    act = Actuation(cal)
    a, ls = math.exp(-cal.period_s / cal.tau_steer_s), cal.steer_rate_rad_per_period
    x, last, cmds, pos = 0.0, None, [], []
    for t in targets:
        _, st = act.commands([0.0] * 4, [t] * 4, np.zeros(4), np.full(4, x),
                             np.full(4, 60.0), last)
        if last is not None:
            st = np.clip(st, last.steer_rad - ls, last.steer_rad + ls)
        act.commit(np.zeros(4), st)
        last = Commands(torque_nm=np.zeros(4), steer_rad=st.copy())
        cmds.append(float(st[0]))
        x = a * x + (1 - a) * float(st[0])
        pos.append(x)
    return np.array(cmds), np.array(pos)


def test_one_period_horizon_is_eq24() -> None:
    """Oracle: eq. (24) is the exact one-period inverse of the declared lag, and the model's
    next angle grows with the command, so over one period the reversal eq. (24) asks for
    (or the limiter's nearest) is always closer than holding: horizon 1 = no rule, bit for
    bit, on a target that reverses at the limiter's rate and below it."""
    tgt = [math.radians(4.0) * math.sin(2 * math.pi * 1.0 * 0.01 * k)
           + math.radians(0.02) * (-1) ** k for k in range(200)]
    off, _ = _steer_run(0, tgt)
    one, _ = _steer_run(1, tgt)
    assert off.tolist() == one.tolist()
    d = np.diff(off)
    assert np.count_nonzero(d[1:] * d[:-1] < 0) > 20  # the rule had reversals to judge


def test_two_period_horizon_cost_by_hand() -> None:
    """Oracle: the two-period cost written out: x1 = a x0 + (1 - a) u0, the policy's next
    command u1 = clip(x1 + g (t0 + v - x1), u0 +- l), x2 = a x1 + (1 - a) u1,
    cost = (x1 - t0)^2 + (x2 - t0 - v)^2; the compiled form agrees bit for bit."""
    ref = ActuationReference(_lag_only())
    a, g, lim = ref.lag_steer, ref.gain_steer, ref.lim_rate_steer
    x0, t0, v = 0.010, 0.014, 0.006
    for u0 in (0.04, 0.05, 0.052):
        x1 = a * x0 + (1 - a) * u0
        u1 = min(max(x1 + g * (t0 + v - x1), u0 - lim), u0 + lim)
        x2 = a * x1 + (1 - a) * u1
        want = (x1 - t0) ** 2 + (x2 - t0 - v) ** 2
        got = ref.steer_horizon_cost(u0, x0, t0, v, 2)
        assert got == pytest.approx(want, rel=1e-12)
        params = Actuation(_lag_only())._params
        assert kernel._horizon_cost(u0, x0, t0, v, 0.0, 2, 0.0, False, params) == got


def test_a_target_that_slows_for_one_period_is_held_not_turned_back() -> None:
    """Oracle: on a ramp of rate v the one-period inverse steps the command by v; when the
    target steps by v - e for one period the command steps by g (v - e) - (g - 1) v =
    v - g e, a reversal for g e > v, and back at the limiter's rate after it. With the rule
    (horizon tau / dT) the command holds instead: the model then leads the target by
    exactly (1 - a)(g e - v), and is back on the ramp with less squared error than after
    the reversal."""
    v, e = math.radians(0.3), math.radians(0.05)
    tgt = [v * k - (e if k >= 40 else 0.0) for k in range(60)]
    cal = _lag_only()
    a, g = math.exp(-cal.period_s / cal.tau_steer_s), compensation_gain(cal.tau_steer_s,
                                                                          cal.period_s)
    turn, pos_turn = _steer_run(0, tgt)
    hold, pos_hold = _steer_run(10, tgt)
    assert turn[40] - turn[39] == pytest.approx(v - g * e, rel=1e-9)  # -0.225 deg
    assert (turn[39] - turn[38]) * (turn[40] - turn[39]) < 0
    assert hold[40] == hold[39]
    d = np.diff(hold[30:])
    assert not np.any((d[1:] * d[:-1] < 0) & (np.abs(d[1:]) > math.radians(0.05))
                      & (np.abs(d[:-1]) > math.radians(0.05)))
    tg = np.array(tgt)
    assert pos_hold[40] - tg[40] == pytest.approx((1 - a) * (g * e - v), rel=1e-9)
    err_turn = np.sum((pos_turn[40:52] - tg[40:52]) ** 2)
    err_hold = np.sum((pos_hold[40:52] - tg[40:52]) ** 2)
    assert err_hold < err_turn
    np.testing.assert_allclose(pos_hold[45:], tg[45:], atol=1e-12)


def test_keeps_direction_exact_boundaries() -> None:
    """Held only against the last step and only when turning back is not strictly better."""
    kd = ActuationReference.keeps_direction
    assert kd(0.9, 1.0, 0.1, 1.0, 1.0)  # equal costs: hold
    assert not kd(0.9, 1.0, 0.1, 0.999, 1.0)  # strictly better: turn back
    assert not kd(1.1, 1.0, 0.1, 5.0, 1.0)  # same direction: never held
    assert not kd(0.9, 1.0, 0.0, 5.0, 1.0)  # no last step: no direction to keep


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_shipped_limit_aware_keys_and_absent_keys_mean_none(preset: str,
                                                            tmp_path: Path) -> None:
    """The rules that pick the shipped values: the steering reversal horizon = the declared
    steering lag in periods, rounded up (100 ms: 10), the torque one = the slower torque
    actuator's (the friction brake, 60 ms: 6), both judged against the quadratic target
    prediction (with the mean-rate one the torque rule was measured without effect), the
    torque split one period as the steering's. A calibration without the keys behaves as
    before (0: no rule, no split, the mean rate)."""
    cal = Calibration.load(preset)
    dT = cal.period_s
    assert cal.compensation_steer_reversal_periods == math.ceil(cal.tau_steer_s / dT - 1e-9)
    slower = max(cal.tau_drive_s, cal.tau_brake_s)
    assert cal.compensation_torque_reversal_periods == math.ceil(slower / dT - 1e-9)
    assert (cal.compensation_steer_reversal_quadratic,
            cal.compensation_torque_reversal_quadratic) == (1, 1)
    assert cal.compensation_torque_split_s == pytest.approx(dT)
    keys = ("compensation_steer_reversal_periods", "compensation_torque_reversal_periods",
            "compensation_torque_split_s", "compensation_steer_reversal_quadratic",
            "compensation_torque_reversal_quadratic")
    src = (Path(__file__).parents[2] / "ecu" / "calibration" / f"{preset}.toml").read_text()
    lines = [ln for ln in src.splitlines(keepends=True) if not ln.startswith(keys)]
    path = tmp_path / f"{preset}_without.toml"
    path.write_text("".join(lines))
    bare = Calibration.load(path)
    assert (bare.compensation_steer_reversal_periods, bare.compensation_torque_reversal_periods,
            bare.compensation_torque_split_s, bare.compensation_steer_reversal_quadratic,
            bare.compensation_torque_reversal_quadratic) == (0, 0, 0.0, 0, 0)
