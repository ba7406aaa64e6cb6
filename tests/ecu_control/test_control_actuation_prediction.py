"""The reversal rule's target prediction (``aim_prediction``, ``_aim_prediction``).

Oracles: a quadratic target is its own least-squares quadratic, so its value, rate and
acceleration at the newest target are the analytic ones; ``numpy.polyfit`` (a second
implementation of the same fit) on arbitrary targets; a ramp has no acceleration, so the
quadratic prediction is the mean-rate one and the rule's decision is today's; and on a
target that really follows a quadratic the rule with the quadratic prediction decides as
the same rule simulated against the true future targets.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ecu.actuation import Actuation, ActuationReference
from ecu.actuation import _kernel as kernel
from ecu.calibration import Calibration

CAL = Calibration.load("default")
PREDICT = ActuationReference.aim_prediction


def _aims(values: np.ndarray) -> list[list[float]]:
    """One wheel's targets (oldest first) as the reference's held aims, all four wheels."""
    return [[float(v)] * 4 for v in values]


def _both(values: np.ndarray, quadratic: bool) -> tuple[float, float, float]:
    """The readable and the compiled prediction, equal bit for bit."""
    ref = PREDICT(_aims(values), 2, quadratic)
    arr = np.repeat(np.asarray(values, dtype=float)[:, None], 4, axis=1)
    fast = kernel._aim_prediction(arr, len(values), 2, quadratic)
    assert tuple(fast) == ref
    return ref


@pytest.mark.parametrize("m", [3, 4, 7, 11])
def test_a_quadratic_target_is_predicted_exactly(m: int) -> None:
    """y_k = p + q k + r k^2 (k = 0 .. m - 1): at k = m - 1 the value p + q k + r k^2,
    the rate q + 2 r k per period, the acceleration 2 r."""
    p, q, r = 0.031, -0.0042, 0.00037
    k = np.arange(m, dtype=float)
    t0, v, a = _both(p + q * k + r * k * k, True)
    n = m - 1
    assert t0 == pytest.approx(p + q * n + r * n * n, rel=1e-12, abs=1e-15)
    assert v == pytest.approx(q + 2.0 * r * n, rel=1e-11, abs=1e-15)
    assert a == pytest.approx(2.0 * r, rel=1e-10)


def test_arbitrary_targets_against_polyfit() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        m = int(rng.integers(3, 16))
        y = rng.normal(0.0, rng.choice([0.01, 1.0, 500.0]), m)
        c2, c1, c0 = np.polyfit(np.arange(m, dtype=float) - (m - 1), y, 2)
        t0, v, a = _both(y, True)
        scale = float(np.max(np.abs(y)))
        assert t0 == pytest.approx(c0, abs=1e-11 * scale)
        assert v == pytest.approx(c1, abs=1e-11 * scale)
        assert a == pytest.approx(2.0 * c2, abs=1e-11 * scale)


@pytest.mark.parametrize("m", [1, 2])
def test_fewer_than_three_targets_and_the_off_value_are_the_mean_rate(m: int) -> None:
    """Below three targets there is no curvature to fit; with the key off the prediction
    is the newest target and ``aim_rate``, as the rule has always had it."""
    y = np.array([0.2, 0.5, -0.1, 0.7])
    for values, quadratic in ((y[:m], True), (y, False)):
        aims = _aims(values)
        assert _both(values, quadratic) == (aims[-1][2], ActuationReference.aim_rate(aims, 2),
                                            0.0)


def test_a_ramp_keeps_todays_decision() -> None:
    """On a ramp the quadratic's acceleration vanishes (to rounding) and its rate is the
    ramp's, so over a grid of candidate commands the horizon costs and the decision equal
    the mean-rate rule's."""
    ref = ActuationReference(CAL.declare_actuators("hardware"))
    n = 10
    ramp = 0.01 + 0.0021 * np.arange(n + 1)
    aims = _aims(ramp)
    t0q, vq, aq = PREDICT(aims, 0, True)
    t0m, vm, am = PREDICT(aims, 0, False)
    assert abs(aq) < 1e-15 and vq == pytest.approx(vm, rel=1e-12)
    assert t0q == pytest.approx(t0m, rel=1e-12)
    prev, step = float(ramp[-1]) + 0.004, 0.002
    decisions = total = 0
    for x0 in np.linspace(float(ramp[-1]) - 0.01, float(ramp[-1]) + 0.03, 21):
        for u in np.linspace(prev - 0.004, prev, 11)[:-1]:
            cq = [ref.steer_horizon_cost(c, x0, t0q, vq, n, aq) for c in (u, prev)]
            cm = [ref.steer_horizon_cost(c, x0, t0m, vm, n, am) for c in (u, prev)]
            assert cq == pytest.approx(cm, rel=1e-9, abs=1e-18)
            held = ref.keeps_direction(float(u), prev, step, *cq)
            assert held == ref.keeps_direction(float(u), prev, step, *cm)
            decisions += held
            total += 1
    assert 0 < decisions < total  # the grid spans both answers


def _true_future_cost(ref: ActuationReference, u0: float, x0: float,
                      future: np.ndarray) -> float:
    """The horizon cost written out against the real future targets (no prediction)."""
    x = ref.predict_steer(x0, u0)
    cost = (x - future[0]) ** 2
    prev = u0
    for t in future[1:]:
        u = ref.steer_policy(x, float(t), prev)
        x = ref.predict_steer(x, u)
        cost += (x - t) ** 2
        prev = u
    return cost


def test_on_a_slowing_target_the_quadratic_decides_as_the_future_would() -> None:
    """Targets on a parabola that slows down (rate falling to zero and beyond) and a
    candidate reversal of the command: the quadratic rule's decision is the decision the
    same rule takes knowing the future targets, on every case; the mean-rate rule, which
    sees the target run on, differs on some of them."""
    ref = ActuationReference(CAL.declare_actuators("hardware"))
    n = 10
    rng = np.random.default_rng(11)
    agree_mean = 0
    cases = 0
    for _ in range(300):
        v0 = float(rng.uniform(0.0005, 0.004))
        r = -float(rng.uniform(0.00002, 0.0004))
        k = np.arange(2 * n + 1, dtype=float)
        traj = 0.02 + v0 * k + 0.5 * r * k * k
        held, future = traj[: n + 1], traj[n: 2 * n]
        aims = _aims(held)
        x0 = float(held[-1] - rng.uniform(0.0, 0.003))
        prev = float(held[-1] + rng.uniform(0.0, 0.006))
        u = prev - float(rng.uniform(0.0001, ref.lim_rate_steer))
        step = 0.001
        truth = ref.keeps_direction(u, prev, step, _true_future_cost(ref, u, x0, future),
                                    _true_future_cost(ref, prev, x0, future))
        t0, v, a = PREDICT(aims, 0, True)
        quad = ref.keeps_direction(u, prev, step, ref.steer_horizon_cost(u, x0, t0, v, n, a),
                                   ref.steer_horizon_cost(prev, x0, t0, v, n, a))
        t0, v, a = PREDICT(aims, 0, False)
        mean = ref.keeps_direction(u, prev, step, ref.steer_horizon_cost(u, x0, t0, v, n),
                                   ref.steer_horizon_cost(prev, x0, t0, v, n))
        assert quad == truth
        agree_mean += mean == truth
        cases += 1
    assert agree_mean < cases


def test_the_keys_reach_the_compiled_layer() -> None:
    cal = replace(CAL, compensation_steer_reversal_quadratic=1,
                  compensation_torque_reversal_quadratic=0)
    sw = Actuation(cal)._switches
    assert (sw[kernel.I_QUADRATIC_STEER], sw[kernel.I_QUADRATIC_TORQUE]) == (1, 0)
    assert math.isfinite(float(sw.sum()))
