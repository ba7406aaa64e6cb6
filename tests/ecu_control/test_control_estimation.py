"""Signal conditioning (ecu/estimation.py) against the analytic responses of its filters.

Oracles: closed-form step, ramp and frequency responses of first-order discrete filters;
the variance of white noise through a first-order filter, sigma^2 (1 - a) / (1 + a); the
steady error of a biased rate in a complementary filter, a b Ts / (1 - a); and the plant's
kinematics (a = v_dot + w x v), which a complementary filter must pass without delay.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import replace

import numpy as np
import pytest

from ecu.calibration import Calibration
from ecu.estimation import (
    Complementary,
    HighPass,
    LowPass,
    SignalConditioner,
    WheelSpeedObserver,
    lowpass_delay_s,
    smoothing_factor,
)
from plant import Plant, VehicleParams

TS = 0.01


def test_lowpass_step_response_is_one_minus_a_to_the_k() -> None:
    """Oracle: y_k = 1 - a^k after a unit step at k = 1 (the filter starts at its first input)."""
    f = LowPass(0.05, TS)
    a = smoothing_factor(0.05, TS)
    assert f(0.0) == 0.0
    for k in range(1, 60):
        assert f(1.0) == pytest.approx(1.0 - a**k, abs=1e-12)


@pytest.mark.parametrize("fc_hz", [2.0, 10.0, 25.0])
def test_lowpass_frequency_response_and_delay(fc_hz: float) -> None:
    """Oracle: H(e^jwT) = (1 - a) / (1 - a e^-jwT): the steady-state response to a sine
    (amplitude and phase, from its Fourier coefficient over whole periods) within 1e-3;
    and a ramp's steady lag equals the documented delay a Ts / (1 - a) exactly."""
    tau = 1.0 / (2.0 * math.pi * fc_hz)
    a = smoothing_factor(tau, TS)
    for f_hz in (0.5, fc_hz, 2.0 * fc_hz if 2 * fc_hz < 50 else 40.0):
        w = 2.0 * math.pi * f_hz
        h = (1.0 - a) / (1.0 - a * cmath.exp(-1j * w * TS))
        filt = LowPass(tau, TS)
        n = 4000
        k = np.arange(n)
        y = np.array([filt(math.sin(w * i * TS)) for i in range(n)])
        tail = slice(n // 2, n)  # 20 s: a whole number of periods at every test frequency
        # response to sin = Im(e^jwt): coefficient of e^jwt is H / (2j)
        coef = 2j * np.mean(y[tail] * np.exp(-1j * w * k[tail] * TS))
        assert abs(coef - h) < 1e-3, (f_hz, coef, h)
    filt = LowPass(tau, TS)
    for k in range(2000):
        y_ramp = filt(k * TS)
    assert (1999 * TS - y_ramp) == pytest.approx(lowpass_delay_s(tau, TS), rel=1e-9)


def test_complementary_passes_a_consistent_signal_without_delay() -> None:
    """Oracle: psi = integral of r with r = 0.4 sin(2 pi 0.5 t): the estimate fed the exact
    psi and r follows psi to the trapezoid rule's error, at most Ts^3 max|r''| / 12 per step
    times the filter memory a / (1 - a) (6.6e-6 rad); a lag of only 1 ms would be 4e-4."""
    f = Complementary(0.2, TS, angle=True)
    w = 2 * math.pi * 0.5
    worst = 0.0
    for k in range(1000):
        t = k * TS
        psi = 0.4 / w * (1.0 - math.cos(w * t))
        est = f(psi, 0.4 * math.sin(w * t))
        worst = max(worst, abs(est - psi))
    a = smoothing_factor(0.2, TS)
    assert worst < TS**3 * 0.4 * w**2 / 12.0 * a / (1.0 - a)


def test_complementary_noise_and_step_and_bias() -> None:
    """Oracles: (1) white measurement noise sigma leaves with std sigma sqrt((1-a)/(1+a))
    (N = 40000, within 3 %); (2) a step in the measurement is followed as 1 - a^k; (3) a
    constant rate bias b gives the steady error a b Ts / (1 - a) (about b T)."""
    tau = 0.2
    a = smoothing_factor(tau, TS)
    rng = np.random.default_rng(1)
    f = Complementary(tau, TS)
    f(0.0, 0.0)
    out = np.array([f(v, 0.0) for v in 0.01 * rng.standard_normal(40000)])
    assert out[100:].std() / (0.01 * math.sqrt((1 - a) / (1 + a))) == pytest.approx(1.0, abs=0.03)
    f = Complementary(tau, TS)
    f(0.0, 0.0)
    for k in range(1, 100):
        assert f(1.0, 0.0) == pytest.approx(1.0 - a**k, abs=1e-12)
    f = Complementary(tau, TS)
    b = 0.0017
    f(0.0, b)
    for _ in range(3000):
        x = f(0.0, b)
    assert x == pytest.approx(a * b * TS / (1 - a), rel=1e-9)
    assert x == pytest.approx(b * tau, rel=0.03)


def test_heading_innovation_wraps_but_estimate_is_continuous() -> None:
    """A heading measured across +-pi (wrapped by the INS) gives a continuous estimate."""
    f = Complementary(0.2, TS, angle=True)
    r = 0.5
    psi = math.pi - 0.2
    est = []
    for k in range(100):
        true = psi + r * k * TS
        meas = (true + math.pi) % (2 * math.pi) - math.pi
        est.append(f(meas, r) - true)
    assert max(abs(e) for e in est) < 1e-9


def test_highpass_removes_an_offset_and_passes_the_ride_mode() -> None:
    """Oracles: a constant offset c decays as c a^k; a 1.4 Hz sine (ride mode) passes with
    gain |1 - (1-a)/(1 - a e^-jwT)| (above 0.99) and no delay."""
    tau = 2.0
    a = smoothing_factor(tau, TS)
    f = HighPass(tau, TS)
    for k in range(1, 500):
        assert f(0.05) == pytest.approx(0.05 * a**k, rel=1e-9)
    w = 2 * math.pi * 1.4
    g = abs(1.0 - (1.0 - a) / (1.0 - a * cmath.exp(-1j * w * TS)))
    f = HighPass(tau, TS)
    y = np.array([f(math.sin(w * k * TS)) for k in range(6000)])
    assert y[3000:].max() == pytest.approx(g, rel=5e-3)
    assert g > 0.99


def test_conditioner_follows_the_plant_kinematics_with_ideal_sensors() -> None:
    """Oracle: the plant's own kinematics. With ideal sensors (truth) in a slalom-like steer
    the conditioned heading, vx and position stay within 1e-5 rad, 5 mm/s, 5 mm of the
    truth: the complementary filters add no lag to consistent signals. vy within 20 mm/s:
    the reported a_y is sum(Fy)/m of the whole car, which differs from v_y_dot + r v_x of
    the reference point by (m_s h'/m) times the body's roll acceleration (plant.md)."""
    cal = Calibration.load("default")
    cond = SignalConditioner(replace(cal, yaw_rate_filter_hz=0.0))
    p = Plant(VehicleParams.load("default"), sensors="ideal")
    worst = np.zeros(5)
    for k in range(600):
        d = math.radians(2.0) * math.sin(2 * math.pi * k * TS / 2.7)
        p.command(torque_nm=[60.0] * 4, steer_rad=[d, d, 0.0, 0.0])
        p.advance(TS)
        s = p.sensors()
        c = cond.apply(s)
        err = np.abs([c.heading_rad - s.heading_rad, c.vx_mps - s.vx_mps, c.vy_mps - s.vy_mps,
                      c.x_m - s.x_m, c.y_m - s.y_m])
        worst = np.maximum(worst, err)
    assert worst[0] < 1e-5 and worst[1] < 5e-3 and worst[2] < 2e-2, worst
    assert worst[3] < 5e-3 and worst[4] < 5e-3, worst


def test_conditioner_reduces_ins_jitter_of_realistic_sensors() -> None:
    """With realistic sensors the sample-to-sample steps of the conditioned heading, vy and
    y are at least 3x smaller (RMS) than those of the raw INS signals, and their offset from
    the truth is no larger than the raw signals' plus the documented bias leak."""
    cal = Calibration.load("default")
    cond = SignalConditioner(cal)
    p = Plant(VehicleParams.load("default"), sensors="realistic", seed=2)
    raw, filt, truth = [], [], []
    for k in range(800):
        d = math.radians(1.5) * math.sin(2 * math.pi * k * TS / 2.7)
        p.command(torque_nm=[60.0] * 4, steer_rad=[d, d, 0.0, 0.0])
        p.advance(TS)
        s = p.sensors()
        c = cond.apply(s)
        st = p.state
        raw.append([s.heading_rad, s.vy_mps, s.y_m])
        filt.append([c.heading_rad, c.vy_mps, c.y_m])
        truth.append([st.yaw, st.vy, st.y])
    raw_a, filt_a, truth_a = (np.array(v)[100:] for v in (raw, filt, truth))
    jitter = lambda v: np.sqrt(np.mean(np.diff(v - truth_a, axis=0) ** 2, axis=0))  # noqa: E731
    assert np.all(jitter(filt_a) * 3.0 < jitter(raw_a)), (jitter(filt_a), jitter(raw_a))
    leak = np.array([cal.heading_filter_tau_s * 0.0017 * 4, cal.velocity_filter_tau_s * 0.2,
                     0.01])
    off_raw = np.abs(np.mean(raw_a - truth_a, axis=0))
    off_filt = np.abs(np.mean(filt_a - truth_a, axis=0))
    assert np.all(off_filt <= off_raw + leak), (off_filt, off_raw)


def test_wheel_speed_observer_zero_time_constant_is_the_encoder() -> None:
    """T_obs = 0: the estimate is the encoder speed, bit for bit (the shipped default)."""
    obs = WheelSpeedObserver(0.0, TS)
    rng = np.random.default_rng(3)
    for _ in range(20):
        enc = rng.normal(60.0, 1.0, 4).tolist()
        assert obs(enc, rng.normal(0.0, 50.0, 4).tolist()) == enc


def test_wheel_speed_observer_passes_the_wheel_dynamics_without_delay() -> None:
    """Oracle: eq. (4), I_w omega_dot = T - r Fx, with T and Fx linear in time, integrates
    exactly by the trapezoid rule; an encoder that reads that wheel noise-free leaves the
    innovation at zero, so the estimate equals it (no lag) whatever the gain."""
    iw, r = 1.2, 0.31
    obs = WheelSpeedObserver(0.03, TS)
    omega0 = np.array([60.0, 61.0, 59.0, 62.0])
    t_slope = np.array([2000.0, -1500.0, 800.0, 0.0])  # N m/s
    fx_slope = np.array([3000.0, -2000.0, 1000.0, -500.0])  # N/s

    def wdot(t: float) -> np.ndarray:
        return (t_slope * t - r * fx_slope * t) / iw

    def omega(t: float) -> np.ndarray:
        return omega0 + 0.5 * (t_slope - r * fx_slope) / iw * t * t

    for k in range(50):
        t = k * TS
        est = obs(omega(t).tolist(), wdot(t).tolist())
        assert est == pytest.approx(omega(t).tolist(), abs=1e-9)


def test_wheel_speed_observer_noise_and_unexplained_step() -> None:
    """Oracles: white encoder noise reaches the estimate with variance ratio (1 - a)/(1 + a);
    a step the model does not explain decays as a^k (first order, time constant T_obs)."""
    tau = 0.015
    a = smoothing_factor(tau, TS)
    obs = WheelSpeedObserver(tau, TS)
    rng = np.random.default_rng(7)
    n, sigma = 40000, 0.05
    est = np.array([obs((60.0 + rng.normal(0.0, sigma, 4)).tolist(), [0.0] * 4)
                    for _ in range(n)])[200:]
    ratio = est.var(axis=0) / sigma**2
    assert ratio == pytest.approx([(1.0 - a) / (1.0 + a)] * 4, rel=0.05)
    obs.reset()
    obs([60.0] * 4, [0.0] * 4)
    for k in range(1, 20):
        est_k = obs([61.0] * 4, [0.0] * 4)
        assert est_k == pytest.approx([61.0 - a**k] * 4, abs=1e-12)
