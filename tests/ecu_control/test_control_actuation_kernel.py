"""The compiled lower layer (``Actuation``) against its readable form (``ActuationReference``).

Oracle: ``ActuationReference``, the plain-Python eq. (4)/(24)/(35) code, stepped side by side
with the compiled class on random closed-loop-like sequences (observer start, target
averages, target splits, regen split, actuator-rate and limiter-window clips, the reversal
rule, slip caps, resets), with and
without compensation and with both steering modes. Equal bit for bit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dbc.types import Commands
from ecu.actuation import Actuation, ActuationReference
from ecu.calibration import Calibration

CAL = Calibration.load("default")


@pytest.mark.parametrize("compensate", [True, False])
@pytest.mark.parametrize("steering", ["ff", "normal"])
@pytest.mark.parametrize("taps", [1, 2, 3])
@pytest.mark.parametrize("split_s", [0.0, 0.04])
@pytest.mark.parametrize("limit_aware", [(0, 0, 0.0), (3, 4, 0.02)])
def test_compiled_actuation_equals_the_reference(compensate: bool, steering: str,
                                                 taps: int, split_s: float,
                                                 limit_aware: tuple[int, int, float]) -> None:
    """limit_aware: steering and torque reversal horizons (periods), torque split (s)."""
    n_s, n_t, split_t = limit_aware
    cal = replace(CAL, compensation_steer_taps=taps, compensation_torque_taps=taps,
                  compensation_steer_split_s=split_s, compensation_steer_reversal_periods=n_s,
                  compensation_torque_reversal_periods=n_t,
                  compensation_torque_split_s=split_t)
    fast = Actuation(cal, steering=steering, compensate_dynamics=compensate)
    ref = ActuationReference(cal, steering=steering, compensate_dynamics=compensate)
    rng = np.random.default_rng(taps + 10 * compensate)
    last = Commands()
    fz = CAL.static_fz_n
    for k in range(400):
        if k == 200:
            fast.reset()
            ref.reset()
        f = rng.normal(0.0, 2500.0, 8)
        fz_k = fz * rng.uniform(0.3, 1.5, 4)
        mu = float(rng.uniform(0.3, 1.1))
        assert np.array_equal(fast.slip_angles(f, fz_k, mu), ref.slip_angles(f, fz_k, mu))
        alpha = ref.slip_angles(f, fz_k, mu)
        vx, vy = float(rng.uniform(0.5, 30)), float(rng.normal(0, 0.5))
        r = float(rng.normal(0, 0.3))
        travel = rng.normal(0.0, 0.02, 4)
        assert fast.steer_targets(alpha, vx, vy, r, travel) == \
            ref.steer_targets(alpha, vx, vy, r, travel)
        _, steer_act = ref.steer_targets(alpha, vx, vy, r, travel)
        torque = ref.wheel_torque(f[0::2], float(rng.normal(0, 3)))
        t_meas = rng.uniform(-1300.0, 1300.0, 4)
        s_meas = rng.uniform(-0.6, 0.6, 4)
        ws = rng.uniform(-5.0, 90.0, 4) if k % 7 else None
        cmd = last if k % 5 else None
        got = fast.commands(torque, steer_act, t_meas, s_meas, ws, cmd)
        want = ref.commands(torque, steer_act, t_meas, s_meas, ws, cmd)
        assert got[0].tolist() == want[0].tolist() and got[1].tolist() == want[1].tolist()
        assert np.array_equal(fast.window_steer_rad(s_meas, cmd),
                              ref.window_steer_rad(s_meas, cmd))
        out_t = np.clip(got[0] + rng.normal(0, 50, 4), -1250, 1250)
        out_s = np.clip(got[1] + rng.normal(0, 0.005, 4), -0.6, 0.6)
        fast.commit(out_t, out_s)
        ref.commit(out_t, out_s)
        last = Commands(torque_nm=out_t, steer_rad=out_s)


def test_a_custom_slip_angle_function_is_used_as_given() -> None:
    calls = []

    def fn(fy, fz, mu, fx):
        calls.append(1)
        return np.zeros(4)

    act = Actuation(CAL, slip_angle_fn=fn)
    assert np.array_equal(act.slip_angles(np.ones(8), CAL.static_fz_n, 1.0), np.zeros(4))
    assert calls == [1]
