"""Lower layer: eq. (4) torque, eq. (35)/(37) steering, eq. (24) compensation."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecu.actuation import Actuation, ActuationReference, compensate, compensation_gain
from ecu.calibration import Calibration
from ecu.tire import BrushTire

CAL = Calibration.load("default")


def test_torque_from_wheel_dynamics() -> None:
    """Oracle: eq. (4) for a free-rolling wheel (omega = v/r): T = fx r + I_w a_x / r."""
    act = Actuation(CAL)
    t = act.wheel_torque(np.array([1000.0, -500.0, 0.0, 200.0]), 3.0)
    spin = CAL.wheel_inertia_kgm2 * 3.0 / CAL.wheel_radius_m
    fx = np.array([1000.0, -500.0, 0.0, 200.0])
    np.testing.assert_allclose(t, fx * CAL.wheel_radius_m + spin)


def test_geometric_angles_eq35() -> None:
    """Oracle: eq. (35) written out per wheel (FL: atan((vy + a w)/(vx - B/2 w)), etc.)."""
    act = Actuation(CAL)
    vx, vy, w = 20.0, 0.4, 0.3
    a, b, hb = CAL.a_m, CAL.b_m, CAL.track_m / 2
    expect = [
        math.atan((vy + a * w) / (vx - hb * w)),
        math.atan((vy + a * w) / (vx + hb * w)),
        math.atan((vy - b * w) / (vx - hb * w)),
        math.atan((vy - b * w) / (vx + hb * w)),
    ]
    np.testing.assert_allclose(act.geometric_angles(vx, vy, w), expect, rtol=1e-12)


def test_inverse_table_round_trip_through_steering() -> None:
    """Oracle: the forward brush model (eq. 10): the slip angle that the lower layer derives
    from an allocated (fx, fy) gives back that fy at the estimated load."""
    act = Actuation(CAL)
    tire = BrushTire.from_calibration(CAL)
    fz = np.array([3800.0, 3300.0, 2600.0, 2400.0])
    f = np.array([300.0, 2500.0, -200.0, -1800.0, 0.0, 1200.0, 100.0, 900.0])
    alpha = act.slip_angles(f, fz, 1.0)
    kappa, _ = tire.slip_for(f[0::2], f[1::2], fz, 1.0)
    _, fy = tire.forces(kappa, alpha, fz, 1.0)
    np.testing.assert_allclose(fy, f[1::2], atol=0.01 * fz.max())
    assert alpha[0] < 0 < alpha[1]  # positive fy needs negative alpha (ISO, eq. 10 sign)


@settings(max_examples=50, deadline=None)
@given(
    travel=st.lists(st.floats(-0.08, 0.08), min_size=4, max_size=4),
    alpha=st.lists(st.floats(-0.1, 0.1), min_size=4, max_size=4),
)
def test_bump_steer_feed_forward_realises_target(travel: list[float], alpha: list[float]) -> None:
    """Oracle: the contract's bump-steer law road = actuator + g_i * jounce: with "ff" the road
    wheel lands on the eq. (35) target; with "normal" it misses by exactly the bump steer."""
    tr = np.array(travel)
    al = np.array(alpha)
    ff = Actuation(CAL, steering="ff")
    nm = Actuation(CAL, steering="normal")
    road, act_ff = ff.steer_targets(al, 20.0, 0.1, 0.2, tr)
    road_n, act_n = nm.steer_targets(al, 20.0, 0.1, 0.2, tr)
    bump = CAL.bump_steer_rad_per_m * tr
    np.testing.assert_allclose(np.array(act_ff) + bump, road, atol=1e-15)
    np.testing.assert_allclose(np.array(act_n) + bump - road_n, bump, atol=1e-15)


def test_bump_steer_sign_left_turn() -> None:
    """Oracle: section IV.D: in a left turn the right wheels compress and the left extend,
    both adding positive (left) steer, so the ff command is SMALLER than the target."""
    ff = Actuation(CAL, steering="ff")
    road, act = ff.steer_targets(np.zeros(4), 20.0, 0.0, 0.2, np.array([-0.03, 0.03, -0.03, 0.03]))
    assert all(act[i] < road[i] for i in range(4))


@settings(max_examples=50, deadline=None)
@given(
    u0=st.floats(-10.0, 10.0), ucmd=st.floats(-10.0, 10.0), tau=st.floats(0.005, 0.2)
)
def test_compensation_inverts_first_order_lag(u0: float, ucmd: float, tau: float) -> None:
    """Oracle: the first-order actuator of eq. (21): fed the eq. (24) input for one period
    it arrives exactly at u_cmd."""
    dT = 0.01
    ui = compensate(ucmd, u0, compensation_gain(tau, dT))
    e = math.exp(-dT / tau)
    assert e * u0 + (1 - e) * ui == pytest.approx(ucmd, abs=1e-9)


def test_compensation_uses_actuator_time_constants() -> None:
    """Oracle: eq. (24) with Table I's tau: steer 100 ms, drive 15 ms (also regen braking
    within R), brake 60 ms for the part beyond the regen capacity R. (Lags only, no
    residual lag: the paper's one-period inverse, not clipped by an actuator rate.)"""
    cal = replace(CAL.declare_actuators("lag-only"), compensation_steer_tau_s=0.0)
    act = Actuation(cal, compensate_dynamics=True)
    z = np.zeros(4)
    ws = np.full(4, 60.0)
    gd = 1 / (1 - math.exp(-0.01 / CAL.tau_drive_s))
    gb = 1 / (1 - math.exp(-0.01 / CAL.tau_brake_s))
    tq, stc = act.commands([100.0, -100.0, -900.0, 0.0], [0.01, 0.0, 0.0, 0.0], z, z, ws)
    assert tq[0] == pytest.approx(100.0 * gd)
    assert tq[1] == pytest.approx(-100.0 * gd)
    R = CAL.regen_limit_nm
    assert tq[2] == pytest.approx(-R + (-900.0 + R) * gb)
    assert stc[0] == pytest.approx(0.01 / (1 - math.exp(-0.01 / CAL.tau_steer_s)))
    plain = Actuation(cal, compensate_dynamics=False)
    tq, stc = plain.commands([100.0, -100.0, 0.0, 0.0], [0.01, 0, 0, 0], np.ones(4), np.ones(4))
    np.testing.assert_array_equal(tq, [100.0, -100.0, 0.0, 0.0])


def test_regen_capacity_fades_at_standstill() -> None:
    """Oracle: the plant's documented regen law R = limit min(1, |omega r| / fade)."""
    act = Actuation(CAL)
    assert act.regen_capacity_nm(0.0) == 0.0
    half = 0.5 * CAL.regen_fade_mps / CAL.wheel_radius_m
    assert act.regen_capacity_nm(half) == pytest.approx(0.5 * CAL.regen_limit_nm)
    assert act.regen_capacity_nm(-100.0) == CAL.regen_limit_nm


def test_compensation_switch_is_independent_of_the_objective() -> None:
    """The eq. (24) switch: "auto" follows the objective (the paper's pairing jd + eq. 24),
    "on" / "off" override it for either objective, and the controller passes it through."""
    from ecu import Controller, Options

    assert Options(objective="jd").compensates and not Options(objective="jz").compensates
    for objective in ("jz", "jd"):
        assert Options(objective=objective, compensation="on").compensates
        assert not Options(objective=objective, compensation="off").compensates
        for comp in ("on", "off"):
            ctl = Controller(CAL, Options(objective=objective, compensation=comp))
            assert ctl.actuation.compensate_dynamics is (comp == "on")
            from ecu.allocation.objectives import DynamicsObjective
            assert isinstance(ctl.allocator.objective, DynamicsObjective) is (objective == "jd")
    with pytest.raises(ValueError):
        Options(compensation="yes")


@pytest.mark.parametrize("model", ["rate-only", "ideal"])
def test_no_compensation_when_the_calibration_declares_no_lag(model: str) -> None:
    """Oracle: with zero declared time constants eq. (24) has nothing to undo (gain 1), so
    the command is the desired actuator output itself, whatever the measured state; the
    allocation's actuator time constants (eq. 22) are zero too."""
    cal = CAL.declare_actuators(model)
    assert (cal.tau_drive_s, cal.tau_brake_s, cal.tau_steer_s) == (0.0, 0.0, 0.0)
    act = Actuation(cal, compensate_dynamics=True)
    assert act.gain_steer == act.gain_drive == act.gain_brake == 1.0
    desired_t, desired_s = [120.0, -80.0, -300.0, 0.0], [0.004, -0.002, 0.001, 0.0]
    for meas_t, meas_s in ((np.zeros(4), np.zeros(4)), (np.full(4, 50.0), np.full(4, 0.003))):
        tq, stc = act.commands(desired_t, desired_s, meas_t, meas_s, np.full(4, 60.0))
        np.testing.assert_allclose(tq, desired_t, atol=1e-12)
        np.testing.assert_allclose(stc, desired_s, atol=1e-12)
        act.commit(tq, stc)


def test_declared_models_follow_the_plant_modes() -> None:
    """Oracle: the plant's own actuator modes (plant.actuators.MODE_FLAGS): each declared
    model keeps the calibration's lags exactly where the plant has a lag, and its actuator
    rate limits exactly where the plant has a rate limit."""
    from plant.actuators import MODE_FLAGS

    for name, (lag, rate) in MODE_FLAGS.items():
        cal = CAL.declare_actuators(name)
        assert cal.actuator_model == name
        assert (cal.tau_steer_s > 0.0) is lag and (cal.tau_drive_s > 0.0) is lag
        assert (cal.actuator_steer_rate_rad_s > 0.0) is rate
        assert (cal.actuator_torque_rate_nm_s > 0.0) is rate
    with pytest.raises(ValueError):
        CAL.declare_actuators("magic")


def test_residual_lag_gain() -> None:
    """Oracle: a first-order lag tau fed u = x + g (r - x) for one period moves the share
    1 - exp(-dT/tau_r) of the way to r, i.e. it behaves as a lag tau_r; g never drops below 1."""
    dT, tau, tau_r = 0.01, 0.1, 0.03
    g = compensation_gain(tau, dT, tau_r)
    x, r = 0.2, 1.0
    e = math.exp(-dT / tau)
    x1 = e * x + (1 - e) * (x + g * (r - x))
    assert (x1 - x) / (r - x) == pytest.approx(1 - math.exp(-dT / tau_r))
    assert compensation_gain(0.015, dT, 0.03) == 1.0  # residual slower than the actuator
    assert compensation_gain(tau, dT, 0.0) == pytest.approx(1 / (1 - e))


def test_observer_follows_the_declared_actuator_without_measurement() -> None:
    """Oracle: the declared first-order steering lag simulated in closed form. Fed the
    compensated commands it produces, the model reaches the target along the residual lag;
    with the measurement equal to that model the observer never departs from it, and the
    command sequence has no reversal (a ramp up, then settling)."""
    cal = replace(CAL.declare_actuators("lag-only"), actuator_observer_gain=0.2)
    act = Actuation(cal)
    e = math.exp(-cal.period_s / cal.tau_steer_s)
    x = 0.0
    cmds = []
    for _ in range(40):
        _, stc = act.commands([0.0] * 4, [0.01] * 4, np.zeros(4), np.full(4, x), np.full(4, 60.0))
        act.commit(np.zeros(4), stc)
        cmds.append(float(stc[0]))
        x = e * x + (1 - e) * float(stc[0])
    assert x == pytest.approx(0.01, rel=1e-4)
    d = np.diff(cmds)
    assert np.all(d[1:] * d[:-1] >= -1e-18)


def _steer_run(cal: Calibration, targets: list[float], noise: np.ndarray | None = None
               ) -> list[float]:
    """Front-left steer commands for a target sequence, the plant being the declared
    first-order lag simulated in closed form and measured with additive ``noise``."""
    act = Actuation(cal)
    e = math.exp(-cal.period_s / cal.tau_steer_s)
    x = 0.0
    out = []
    for k, tgt in enumerate(targets):
        meas = x + (0.0 if noise is None else float(noise[k]))
        _, stc = act.commands([0.0] * 4, [tgt] * 4, np.zeros(4), np.full(4, meas),
                              np.full(4, 60.0))
        act.commit(np.zeros(4), stc)
        out.append(float(stc[0]))
        x = e * x + (1 - e) * float(stc[0])
    return out


def test_steer_taps_cancel_the_period_two_content_of_the_target() -> None:
    """Oracle: eq. (24) on an exact actuator model gives u_k = g t_k - (g - 1) t_{k-1}, so a
    target alternating by +-e around c alternates the command by (2 g - 1) e; the mean of
    two successive targets is c for every k, so with two taps the command settles without
    a reversal."""
    base = replace(CAL.declare_actuators("lag-only"), actuator_observer_gain=0.0,
                   compensation_steer_split_s=0.0)
    g = compensation_gain(base.tau_steer_s, base.period_s)
    e, c = 1e-4, 0.01
    tgt = [c] * 5 + [c + e * (-1) ** k for k in range(60)]
    one = np.array(_steer_run(replace(base, compensation_steer_taps=1), tgt))
    assert np.ptp(one[-10:]) / 2 == pytest.approx((2 * g - 1) * e, rel=1e-6)
    two = np.array(_steer_run(replace(base, compensation_steer_taps=2), tgt))
    assert np.ptp(two[-40:]) < 1e-12


def test_steer_taps_delay_a_ramp_by_half_a_period() -> None:
    """Oracle: the two-tap mean of a ramp r k is r (k - 1/2); eq. (24) on the exact model
    then puts the actuator on that delayed ramp one period later."""
    cal = replace(CAL.declare_actuators("lag-only"), actuator_observer_gain=0.0,
                  compensation_steer_taps=2, compensation_steer_split_s=0.0)
    act = Actuation(cal)
    e = math.exp(-cal.period_s / cal.tau_steer_s)
    rate, x = 1e-3, 0.0
    for k in range(30):
        _, stc = act.commands([0.0] * 4, [rate * k] * 4, np.zeros(4), np.full(4, x),
                              np.full(4, 60.0))
        act.commit(np.zeros(4), stc)
        x = e * x + (1 - e) * float(stc[0])
    assert x == pytest.approx(rate * (29 - 0.5), rel=1e-9)


def test_measurement_noise_reaches_the_command_through_the_observer_gain() -> None:
    """Oracle: with a constant target the exact model predicts the target every period, so
    the estimate is target + k (d + n) and the command target - (g - 1) k (d + n), d the
    actuator's answer to that command, d' = a (1 - k) d - a k n (a = exp(-dT/tau)): the
    command's standard deviation is (g - 1) k sigma sqrt(1 + a^2 k^2 / (1 - a^2 (1 - k)^2)),
    0.48 sigma for k = 0.05, 5.3 sigma for 0.5."""
    rng = np.random.default_rng(1)
    sigma = 1e-4
    noise = rng.normal(0.0, sigma, 4000)
    for k in (0.05, 0.5):
        cal = replace(CAL.declare_actuators("lag-only"), actuator_observer_gain=k)
        g = compensation_gain(cal.tau_steer_s, cal.period_s)
        a = math.exp(-cal.period_s / cal.tau_steer_s)
        expect = (g - 1) * k * sigma * math.sqrt(1 + (a * k) ** 2 / (1 - (a * (1 - k)) ** 2))
        u = np.array(_steer_run(cal, [0.0] * 4000, noise))
        assert np.std(u[100:]) == pytest.approx(expect, rel=0.05)


def _slip_setup(vx: float = 20.0) -> Actuation:
    act = Actuation(CAL)
    act.steer_targets(np.zeros(4), vx, 0.0, 0.0, np.zeros(4))  # straight: wheel vx = vx
    return act


def test_slip_limits_follow_the_tire_models_full_sliding() -> None:
    """Oracle: the brush model is in full sliding in pure slip where Cs |sigma_x| = 3 mu,
    sigma_x = kappa / (1 + kappa): kappa = s / (1 - s) driving, -s / (1 + s) braking,
    s = 3 mu / Cs; the brush force there is mu Fz (and no more beyond)."""
    from ecu.tire import brush_force

    act = _slip_setup()
    s = 3 * CAL.mu_nominal / CAL.cs_per_fz
    assert act.kappa_drive_max == pytest.approx(s / (1 - s))
    assert act.kappa_brake_min == pytest.approx(-s / (1 + s))
    for k in (act.kappa_drive_max, act.kappa_brake_min):
        fx, _ = brush_force(k, 0.0, 3000.0, CAL.mu_nominal, CAL.cs_per_fz, CAL.ca_per_fz)
        assert abs(fx) == pytest.approx(CAL.mu_nominal * 3000.0, rel=1e-9)


def test_slip_limiter_exact_boundary_and_proportional_cut() -> None:
    """At the slip limit exactly: no correction; beyond it: the torque falls by gain x the
    wheel-speed excess, never past zero, and only on the side that spins (drive) or locks
    (brake) the wheel."""
    act = _slip_setup(20.0)
    r = CAL.wheel_radius_m
    w_hi = 20.0 * (1 + act.kappa_drive_max) / r
    w_lo = 20.0 * (1 + act.kappa_brake_min) / r
    k = CAL.slip_control_gain_nm_s
    assert k > 0.0
    ws = np.array([w_hi, w_hi + 1.0, w_lo - 1.0, w_hi + 1e3])
    out = act.limit_slip([300.0, 300.0, -300.0, 300.0], ws)
    assert out[0] == 300.0  # on the limit
    assert out[1] == pytest.approx(300.0 - k * 1.0)
    assert out[2] == pytest.approx(-300.0 + k * 1.0)
    assert out[3] == 0.0  # cut to zero, not reversed
    # braking a spinning wheel, driving a locking one: untouched
    assert act.limit_slip([-300.0, 300.0, 0.0, 0.0], np.array([w_hi + 5, w_lo - 5, 0, 0])
                          )[:2] == [-300.0, 300.0]


def test_steering_window_centre_by_compensation() -> None:
    """Compensating a declared lag: the actuator model's state; not compensating a lagging
    actuator: the limiter's last command; an actuator without lag: the measurement."""
    from dbc.types import Commands

    meas = np.full(4, 0.01)
    last = Commands(torque_nm=np.zeros(4), steer_rad=np.full(4, 0.03))
    comp = Actuation(CAL.declare_actuators("hardware"), compensate_dynamics=True)
    assert np.allclose(comp.window_steer_rad(meas, last), meas)  # no model state yet
    comp.commands([0.0] * 4, [0.02] * 4, np.zeros(4), meas, np.full(4, 60.0), last)
    comp.commit(np.zeros(4), np.full(4, 0.05))
    est = comp.window_steer_rad(meas, last)
    assert np.allclose(est, comp.predict_steer(0.01, 0.05))
    plain = Actuation(CAL.declare_actuators("hardware"), compensate_dynamics=False)
    assert np.allclose(plain.window_steer_rad(meas, last), 0.03)
    ideal = Actuation(CAL.declare_actuators("ideal"), compensate_dynamics=False)
    assert np.allclose(ideal.window_steer_rad(meas, last), meas)


def test_torque_taps_cancel_the_period_two_content() -> None:
    """Oracle as for the steering: with an exact motor model, a torque target alternating by
    +-e gives a command alternating by (2 g - 1) e with one tap and a constant one with
    two."""
    def run(taps: int) -> np.ndarray:
        cal = replace(CAL.declare_actuators("lag-only"), actuator_observer_gain=0.0,
                      compensation_torque_taps=taps, compensation_torque_split_s=0.0)
        act = Actuation(cal)
        e = math.exp(-cal.period_s / cal.tau_drive_s)
        x, out = 0.0, []
        for k in range(60):
            tgt = 100.0 + (0.0 if k < 5 else 2.0 * (-1) ** k)
            tq, _ = act.commands([tgt] * 4, [0.0] * 4, np.full(4, x), np.zeros(4),
                                 np.full(4, 60.0))
            act.commit(tq, np.zeros(4))
            out.append(float(tq[0]))
            x = e * x + (1 - e) * float(tq[0])
        return np.array(out)

    g = compensation_gain(CAL.tau_drive_s, CAL.period_s)
    assert np.ptp(run(1)[-10:]) / 2 == pytest.approx((2 * g - 1) * 2.0, rel=1e-6)
    assert np.ptp(run(2)[-40:]) < 1e-9


def _split_run(cls: type, split_s: float, targets: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """Front-left steer commands and the actuator angle after each period for a target
    sequence: exact declared lag (simulated in closed form), no rate limits, observer gain
    0, one tap, so that eq. (24) alone would put the actuator on the target one period later."""
    cal = replace(CAL.declare_actuators("lag-only"), actuator_observer_gain=0.0,
                  compensation_steer_taps=1, compensation_steer_split_s=split_s)
    act = cls(cal)
    e = math.exp(-cal.period_s / cal.tau_steer_s)
    x, cmds, pos = 0.0, [], []
    for tgt in targets:
        _, stc = act.commands([0.0] * 4, [tgt] * 4, np.zeros(4), np.full(4, x),
                              np.full(4, 60.0))
        act.commit(np.zeros(4), stc)
        cmds.append(float(stc[0]))
        x = e * x + (1 - e) * float(stc[0])
        pos.append(x)
    return np.array(cmds), np.array(pos)


@pytest.mark.parametrize("cls", [Actuation, ActuationReference])
def test_split_target_step_response_in_closed_form(cls: type) -> None:
    """Oracle: the split target's step response written out. For a unit step at k = 0 (from
    rest) the slow part is r_s,k = 1 - c^(k+1), the rest c^(k+1), and the declared lag's
    response to it q_k = (1 - a) c (a^(k+1) - c^(k+1)) / (a - c); eq. (24) on the exact
    model puts the actuator on r_s + q one period later. Without the split (0 s) the
    actuator is on the step after one period (the paper's one-period inverse)."""
    dT, tau, ts = CAL.period_s, CAL.tau_steer_s, 0.02
    a, c = math.exp(-dT / tau), math.exp(-dT / ts)
    n = 40
    tgt = [0.0] + [0.01] * n
    _, pos = _split_run(cls, ts, tgt)
    k = np.arange(n)
    want = 1 - c ** (k + 1) + (1 - a) * c * (a ** (k + 1) - c ** (k + 1)) / (a - c)
    np.testing.assert_allclose(pos[1:] / 0.01, want, rtol=1e-9, atol=1e-12)
    _, plain = _split_run(cls, 0.0, tgt)
    np.testing.assert_allclose(plain[1:], 0.01, rtol=1e-12)


def test_split_target_follows_a_ramp_without_lag() -> None:
    """Oracle: on a ramp the slow part lags by c / (1 - c) periods and the declared lag's
    response to the rest (a constant rho c / (1 - c)) makes it up exactly, so the actuator
    ends on the ramp one period late, as with eq. (24) alone; a residual lag tau_r instead
    leaves about tau_r x the rate behind."""
    rho, n = 1e-3, 250
    tgt = [rho * k for k in range(n)]
    _, pos = _split_run(Actuation, 0.02, tgt)
    assert pos[-1] == pytest.approx(rho * (n - 1), rel=1e-9)


def test_split_target_gain_at_the_nyquist_frequency() -> None:
    """Oracle: the transfer function from target to command, H(z) = (g - (g - 1) / z) T(z)
    with T = L_s + L_a (1 - L_s), L_s = (1 - c) / (1 - c / z), L_a = (1 - a) / (1 - a / z),
    at z = -1: a target alternating by +-e gives a command alternating by |H(-1)| e
    (2 g - 1 = 20 without the split, 5.6 with 20 ms)."""
    dT, tau, ts, e = CAL.period_s, CAL.tau_steer_s, 0.02, 1e-4
    a, c = math.exp(-dT / tau), math.exp(-dT / ts)
    g = compensation_gain(tau, dT)
    ls, la = (1 - c) / (1 + c), (1 - a) / (1 + a)
    h = (2 * g - 1) * (ls + la * (1 - ls))
    tgt = [0.01 + e * (-1) ** k for k in range(400)]
    cmds, _ = _split_run(Actuation, ts, tgt)
    assert np.ptp(cmds[-10:]) / 2 == pytest.approx(h * e, rel=1e-6)
    cmds, _ = _split_run(Actuation, 0.0, tgt)
    assert np.ptp(cmds[-10:]) / 2 == pytest.approx((2 * g - 1) * e, rel=1e-6)


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_n_period_inverse_is_a_residual_lag(n: int) -> None:
    """Oracle: the constant command that takes a first-order lag from x to r in N periods,
    u = x + (r - x) / (1 - a^N) (a = exp(-dT / tau)), applied afresh each period (receding
    horizon), is the residual lag tau_r with 1 - exp(-dT / tau_r) = (1 - a) / (1 - a^N);
    N = 1 is eq. (24). Checked by simulating the N periods and against compensation_gain."""
    dT, tau = CAL.period_s, CAL.tau_steer_s
    a = math.exp(-dT / tau)
    g_n = 1.0 / (1.0 - a ** n)
    x, r = 0.1, 1.0
    u = x + g_n * (r - x)
    xs = x
    for _ in range(n):
        xs = a * xs + (1 - a) * u
    assert xs == pytest.approx(r, rel=1e-12)
    tau_r = -dT / math.log(1.0 - (1.0 - a) / (1.0 - a ** n)) if n > 1 else 0.0
    assert compensation_gain(tau, dT, tau_r) == pytest.approx(g_n, rel=1e-12)


@pytest.mark.parametrize("preset", ["default", "paper"])
def test_shipped_split_is_one_period_and_absent_key_means_none(preset: str,
                                                               tmp_path: Path) -> None:
    """The rule that picks the split: one control period. A calibration written without the
    key keeps the whole target led (0 s: eq. 24 as before)."""
    cal = Calibration.load(preset)
    assert cal.compensation_steer_split_s == cal.period_s
    src = (Path(__file__).parents[2] / "ecu" / "calibration" / f"{preset}.toml").read_text()
    lines = [ln for ln in src.splitlines(keepends=True)
             if not ln.startswith("compensation_steer_split_s")]
    path = tmp_path / f"{preset}_nosplit.toml"
    path.write_text("".join(lines))
    assert Calibration.load(path).compensation_steer_split_s == 0.0
