"""The reversal rule's force tolerance (``compensation_reversal_force_n``).

Oracles: the ECU's forward brush model (``ecu.tire.brush_forces``, eq. 10), whose lateral
force differentiated numerically in tan(alpha) gives the local cornering stiffness the
tolerance divides by; the rule's decision at its exact boundary; the declared actuator
model stepped with the layer's own commands on a dithering target (the force error of
the held command, by the forward brush model, against the tolerance); the CAN contract's
steering resolution for the shipped value.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dbc.limits import STEER_LSB_DEG
from dbc.types import Commands
from ecu.actuation import Actuation, ActuationReference
from ecu.calibration import Calibration
from ecu.tire import BrushTire, brush_forces

CAL = Calibration.load("default")
EPS_N = 10.0


def _lateral_force(tan_alpha: float, fz: float, mu: float) -> float:
    return float(-brush_forces(np.array(0.0), np.array(math.atan(tan_alpha)), fz, mu,
                               CAL.cs_per_fz, CAL.ca_per_fz)[1])


def _stiffness_fd(tan_alpha: float, fz: float, mu: float) -> float:
    """dFy / d tan(alpha) of the forward brush model, central difference."""
    h = 1e-7
    return (_lateral_force(tan_alpha + h, fz, mu) - _lateral_force(tan_alpha - h, fz, mu)) \
        / (2.0 * h)


@pytest.mark.parametrize("fz", [700.0, 3000.0, 6000.0])
@pytest.mark.parametrize("share", [0.05, 0.3, 0.6, 0.75, 0.78])
def test_tolerance_is_the_force_over_the_local_cornering_stiffness(fz: float,
                                                                   share: float) -> None:
    """Pure lateral slip at a share of the sliding slip: tol = eps / (dFy / d tan alpha)."""
    mu = CAL.mu_nominal
    tan_alpha = share * 3.0 * mu / CAL.ca_per_fz  # full sliding at tan(alpha) = 3 mu / C_a
    fy = _lateral_force(tan_alpha, fz, mu)
    assert fy / (mu * fz) < CAL.inverse_util_max
    layer = ActuationReference(replace(CAL, compensation_reversal_force_n=EPS_N))
    f = np.zeros(8)
    f[1::2] = fy
    layer.reversal_tolerances(f, np.full(4, fz), mu)
    want = EPS_N / _stiffness_fd(tan_alpha, fz, mu)
    assert layer._rev_tol_s == pytest.approx([want] * 4, rel=1e-5)


def test_beyond_the_inverse_cap_the_tolerance_is_the_caps() -> None:
    """The inverse turns no force beyond ``inverse_util_max`` into slip angle; the tolerance
    stops growing there too (the forward model's stiffness at that utilisation)."""
    mu, fz = CAL.mu_nominal, 4000.0
    u_cap = CAL.inverse_util_max
    g = 1.0 - (1.0 - u_cap) ** (1.0 / 3.0)  # brush: u = 1 - (1 - g)^3
    tan_cap = g * 3.0 * mu / CAL.ca_per_fz
    assert _lateral_force(tan_cap, fz, mu) / (mu * fz) == pytest.approx(u_cap, rel=1e-9)
    layer = ActuationReference(replace(CAL, compensation_reversal_force_n=EPS_N))
    f = np.zeros(8)
    f[1::2] = np.array([0.99, 1.0, 1.2, 3.0]) * mu * fz
    layer.reversal_tolerances(f, np.full(4, fz), mu)
    want = EPS_N / _stiffness_fd(tan_cap, fz, mu)
    assert layer._rev_tol_s == pytest.approx([want] * 4, rel=1e-4)


def test_zero_force_tolerance_is_no_tolerance_and_torque_uses_the_radius() -> None:
    layer = ActuationReference(replace(CAL, compensation_reversal_force_n=0.0))
    layer.reversal_tolerances(np.full(8, 2000.0), np.full(4, 3000.0), 1.0)
    assert layer._rev_tol_s == [0.0] * 4
    with pytest.raises(ValueError):
        ActuationReference(replace(CAL, compensation_reversal_force_n=-1.0))


def test_compiled_tolerances_equal_the_readable_ones() -> None:
    rng = np.random.default_rng(3)
    cal = replace(CAL, compensation_reversal_force_n=EPS_N)
    ref, act = ActuationReference(cal), Actuation(cal)
    import ecu.actuation._kernel as kn
    for _ in range(200):
        fz = rng.uniform(50.0, 8000.0, 4)
        f = rng.normal(0.0, 1.0, 8) * np.repeat(fz, 2) * rng.uniform(0.0, 1.5)
        mu = float(rng.uniform(0.2, 1.2))
        ref.reversal_tolerances(f, fz, mu)
        act.reversal_tolerances(f, fz, mu)
        assert act._state[kn.S_REV_TOL_S].tolist() == ref._rev_tol_s


def test_decision_at_the_exact_boundary() -> None:
    """Turn back only if that lowers the horizon's squared error sum by strictly more than
    the margin; without a margin, the former rule."""
    keep = ActuationReference.keeps_direction
    assert keep(-1.0, 0.0, 0.5, 2.0, 2.25, 0.25)            # gain == margin: hold
    assert not keep(-1.0, 0.0, 0.5, 2.0, 2.2500001, 0.25)   # gain above it: turn
    assert not keep(1.0, 0.0, 0.5, 2.0, 100.0, 0.25)        # not a reversal
    assert keep(-1.0, 0.0, 0.5, 2.0, 2.0) and not keep(-1.0, 0.0, 0.5, 2.0, 2.1)


def _dither_run(eps_n: float, amplitude_n: float, half_period: int = 2,
                periods: int = 300) -> tuple[int, float]:
    """A light wheel (Fz_hat 700 N, Fy 180 N) whose allocated Fy is a square wave of +-amplitude
    (``half_period`` periods each side); the layer's commands committed to its own declared actuator
    model, the measured angle that model. Returns the command reversals (both steps above 0.05 deg,
    the metric's rule) of the second half, and the largest force error there of the actuator
    model against the target angle, by the forward brush model."""
    cal = replace(CAL, compensation_reversal_force_n=eps_n)
    layer = ActuationReference(cal, steering="normal")
    fz = np.full(4, 700.0)
    mu = cal.mu_nominal
    last = Commands(torque_nm=np.zeros(4), steer_rad=np.zeros(4))
    meas = np.zeros(4)
    cmds, errs = [], []
    tire = BrushTire.from_calibration(cal)
    for k in range(periods):
        f = np.zeros(8)
        f[1::2] = 180.0 + amplitude_n * (1.0 if (k // half_period) % 2 else -1.0)
        tq, st, road, alpha, _ = layer.step(f, 0.0, fz, mu, 22.0, 0.0, 0.0, np.zeros(4),
                                            np.zeros(4), meas, np.full(4, 22.0 / 0.3), last)
        layer.commit(tq, st)
        last = Commands(torque_nm=tq, steer_rad=st)
        meas = np.array(layer._est_steer)
        cmds.append(st[0])
        # the force the model's angle gives against the allocated one
        fy_model = tire.forces(0.0, road[0] + alpha[0] - meas[0], fz[0], mu)[1]
        errs.append(abs(float(fy_model) - float(f[1])))
    c = np.array(cmds[periods // 2:])
    d = np.diff(c)
    big = np.abs(d) > math.radians(0.05)
    rev = int(np.count_nonzero((d[1:] * d[:-1] < 0) & big[1:] & big[:-1]))
    return rev, max(errs[periods // 2:])


def test_a_force_dither_below_the_tolerance_does_not_reverse_the_steering() -> None:
    """+-4 N at 25 Hz on a 700 N wheel (0.02 deg of slip angle): eq. (24) reverses the
    command every other period; with a 10 N tolerance it holds, and the actuator model's
    angle stays within the force asked for by about the tolerance (the 100 ms actuator
    cannot follow 25 Hz either way: turning gains less than the tolerance)."""
    rev0, err0 = _dither_run(0.0, 4.0)
    rev, err = _dither_run(EPS_N, 4.0)
    assert rev0 > 40
    assert rev == 0
    assert err < err0 + EPS_N


def test_a_move_the_actuator_can_follow_is_followed() -> None:
    """+-60 N at 2.5 Hz (20 periods a side, 7 turns in the second half): the command still
    turns back with the target, and the force error is the untolerated rule's within the
    tolerance."""
    rev0, err0 = _dither_run(0.0, 60.0, half_period=20)
    rev, err = _dither_run(EPS_N, 60.0, half_period=20)
    assert rev0 >= 7 and rev >= 5
    assert err < err0 + EPS_N


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_shipped_tolerance_is_one_steering_lsb_on_a_linear_tire_at_the_mean_load(
        preset: str) -> None:
    cal = Calibration.load(preset)
    want = cal.ca_per_fz * float(np.mean(cal.static_fz_n)) * math.radians(STEER_LSB_DEG)
    assert cal.compensation_reversal_force_n == pytest.approx(round(want, 2), abs=1e-9)
