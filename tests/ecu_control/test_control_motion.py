"""Upper layer (eqs. 12-15): reference projection, signs, feed-forward and anti-windup."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from ctl_paths import circle_path, straight_path

from ecu.calibration import G_MPS2, Calibration
from ecu.motion import MotionController, PathTracker
from ecu.reference import YawRateReference

CAL = Calibration.load("default")
M = CAL.mass_kg


def _resist(v: float) -> float:
    drag = 0.5 * CAL.air_density_kg_m3 * CAL.drag_area_m2 * v * v
    return M * G_MPS2 * CAL.rolling_resistance + drag


def test_projection_straight_signs() -> None:
    """Oracle: geometry of a straight line along +x: s = x, e_y = y (left of path positive)."""
    tr = PathTracker(straight_path())
    p = tr.project(10.3, 1.5)
    assert p.s_m == pytest.approx(10.3) and p.e_y_m == pytest.approx(1.5)
    p = tr.project(10.8, -0.4)
    assert p.s_m == pytest.approx(10.8) and p.e_y_m == pytest.approx(-0.4)


def test_projection_circle_follows_locally() -> None:
    """Oracle: circle geometry: a point at radius R + d outside a left circle is d to the
    right (e_y = -d, within the chord sag ds^2/(8R)); s advances with the arc angle, and the
    local search keeps up when the car moves 0.3 m per step."""
    R = 50.0
    tr = PathTracker(circle_path(R, 16.7, lead_m=30.0))
    d = 0.7
    for k in range(400):
        th = 0.3 * k / R
        px, py = (R + d) * math.sin(th), R - (R + d) * math.cos(th)
        p = tr.project(px, py)
        assert p.e_y_m == pytest.approx(-d, abs=0.5**2 / (8 * R) + 1e-9)
        assert p.s_m == pytest.approx(30.0 + R * th, abs=0.02)
        assert p.curvature_1pm == pytest.approx(1.0 / R)


def test_on_path_steady_state_is_pure_feed_forward() -> None:
    """Oracle: eqs. (1)-(3) in a steady turn on the path (zero errors): Fx = rolling + drag
    resistance, Fy = m v^2 kappa (centripetal), Mz = 0; integrators stay at zero."""
    R, v = 50.0, 16.7
    ref = circle_path(R, v)
    mc = MotionController(CAL)
    th = 1.0
    out = mc.step(ref, 0.0, R * math.sin(th), R * (1 - math.cos(th)), th, v, 0.0, v / R, 1.0)
    assert out.fy_n == pytest.approx(M * v * v / R, rel=1e-3)
    assert out.fx_n == pytest.approx(_resist(v), rel=1e-6)
    assert out.mz_nm == pytest.approx(0.0, abs=1e-6)
    assert out.yaw_rate_ref_rad_s == pytest.approx(v / R, rel=1e-3)
    assert abs(out.e_y_m) < 1e-2 and abs(out.e_phi_rad) < 1e-2


def test_sign_conventions() -> None:
    """Oracle: ISO frame signs: car left of the path -> rightward (negative) Fy; car too slow ->
    positive Fx; yaw rate above the reference -> negative Mz; heading left of the path gives
    e_phi < 0 (paper sign phi_ref - phi)."""
    ref = straight_path(speed_mps=20.0)
    mc = MotionController(CAL)
    out = mc.step(ref, 0.0, 10.0, 0.5, 0.0, 20.0, 0.0, 0.0, 1.0)
    assert out.fy_n < 0.0 and out.e_y_m == pytest.approx(0.5)
    mc.reset()
    out = mc.step(ref, 0.0, 10.0, 0.0, 0.0, 18.0, 0.0, 0.0, 1.0)
    assert out.fx_n == pytest.approx(_resist(18.0) + CAL.speed_kp * 2.0 + CAL.speed_ki * 2.0 * 0.01)
    mc.reset()
    out = mc.step(ref, 0.0, 10.0, 0.0, 0.05, 20.0, 0.0, 0.1, 1.0)
    assert out.mz_nm < 0.0 and out.e_phi_rad == pytest.approx(-0.05)


def test_integrators_accumulate_like_the_pi_law() -> None:
    """Oracle: the PI law with a constant error e for n periods: ki e n dT added to kp e."""
    ref = straight_path(speed_mps=20.0)
    mc = MotionController(CAL)
    for _ in range(50):
        out = mc.step(ref, 0.0, 10.0, 0.0, 0.0, 19.0, 0.0, 0.02, 1.0)
    fx_expect = _resist(19.0) + CAL.speed_kp * 1.0 + CAL.speed_ki * 1.0 * 50 * CAL.period_s
    assert out.fx_n == pytest.approx(fx_expect, rel=1e-9)
    mz_expect = -CAL.yaw_kp * 0.02 - CAL.yaw_ki * 0.02 * 50 * CAL.period_s
    assert out.mz_nm == pytest.approx(mz_expect, rel=1e-9)


def test_anti_windup_clamps_and_recovers() -> None:
    """Oracle: conditional integration: while the demand is saturated at mu m g the integrator
    does not grow, so after the error reverses the demand leaves saturation at once."""
    ref = straight_path(speed_mps=30.0)
    mc = MotionController(CAL)
    lim = CAL.mu_nominal * M * G_MPS2
    for _ in range(1000):  # 10 s of a 20 m/s speed error
        out = mc.step(ref, 0.0, 10.0, 0.0, 0.0, 10.0, 0.0, 0.0, 1.0)
        assert out.fx_n <= lim + 1e-9
    assert out.fx_n == pytest.approx(lim)
    assert CAL.speed_ki * mc.int_speed < lim  # not wound up beyond the saturation level
    out = mc.step(ref, 0.0, 10.0, 0.0, 0.0, 31.0, 0.0, 0.0, 1.0)  # now too fast
    assert out.fx_n < 0.6 * lim


def test_allocation_shortfall_freezes_integrator() -> None:
    """Oracle: conditional integration: if the allocation delivered less Mz than asked, in the
    direction the yaw error pushes, the yaw integral does not move."""
    ref = straight_path(speed_mps=20.0)
    mc = MotionController(CAL)
    args = (ref, 0.0, 10.0, 0.0, 0.0, 20.0, 0.0, -0.05, 1.0)
    mc.step(*args, achieved=(0, 0, 0.0), last_demand=(0, 0, 2000.0))
    assert mc.int_yaw == 0.0
    mc.step(*args, achieved=(0, 0, 1999.0), last_demand=(0, 0, 2000.0))
    assert mc.int_yaw == pytest.approx(0.05 * CAL.period_s)


def test_yaw_rate_reference_zero_sideslip_demand() -> None:
    """Oracle: eqs. (2)-(3) with zero sideslip: Fy = m v w_ref, Mz = I_z dw_ref/dt on a ramp
    (slope 0.4 rad/s per s), and the reference is read at cycle time."""
    t = np.array([0.0, 0.5, 1.5, 10.0])
    w = np.array([0.0, 0.0, 0.4, 0.4])
    ref = YawRateReference(t, w, np.full(4, 22.22))
    mc = MotionController(CAL)
    out = mc.step(ref, 1.0, 0.0, 0.0, 0.0, 22.22, 0.0, 0.2, 1.0)
    assert out.yaw_rate_ref_rad_s == pytest.approx(0.2)
    assert out.fy_n == pytest.approx(M * 22.22 * 0.2)
    assert out.mz_nm == pytest.approx(CAL.yaw_inertia_kgm2 * 0.4)


def test_heading_term() -> None:
    """Oracle: definition of the heading term: w_ref shifts by heading_kp * e_phi."""
    cal = replace(CAL, heading_kp=2.0)
    ref = straight_path(speed_mps=20.0)
    out = MotionController(cal).step(ref, 0.0, 10.0, 0.0, 0.1, 20.0, 0.0, 0.0, 1.0)
    assert out.yaw_rate_ref_rad_s == pytest.approx(-0.2)


def test_compiled_projection_equals_the_python_reference() -> None:
    """Oracle: ``PathTracker.project_reference`` (plain Python lists): the compiled
    projection gives the same PathPoint, bit for bit, along a wandering drive of a DLC-like
    path and a circle, from the first (global) search on, and after a reset."""
    from sil.scenario.maneuvers import build_dlc

    rng = np.random.default_rng(3)
    for ref in (build_dlc(speed_mps=22.2).reference, circle_path(40.0, 16.7, lead_m=30.0)):
        fast = PathTracker(ref, smoothing_s=0.3)
        slow = PathTracker(ref, smoothing_s=0.3)
        xs, ys = np.asarray(ref.x_m), np.asarray(ref.y_m)
        for k in range(0, len(xs) - 1, max(1, len(xs) // 300)):
            if k == len(xs) // 2:
                fast.reset()
                slow.reset()
            px = float(xs[k] + rng.normal(0.0, 0.5))
            py = float(ys[k] + rng.normal(0.0, 0.5))
            assert fast.project(px, py) == slow.project_reference(px, py)
            assert (fast.seg, fast.table.i) == (slow.seg, slow.table.i)


@pytest.mark.parametrize("mu", [1.0, 0.3])
def test_compiled_path_laws_equal_the_python_reference(mu: float) -> None:
    """Oracle: ``MotionController.step_reference`` (plain Python): the compiled laws give
    the same demand, errors and integrator states, bit for bit, on noisy states along a
    path, with and without the previous allocation (saturating at the low mu), and after
    a reset."""
    ref = circle_path(60.0, 20.0, lead_m=30.0)
    fast, slow = MotionController(CAL), MotionController(CAL)
    rng = np.random.default_rng(int(10 * mu))
    xs, ys = np.asarray(ref.x_m), np.asarray(ref.y_m)
    heading = np.asarray(ref.heading_rad)
    for k in range(0, len(xs) - 1, max(1, len(xs) // 300)):
        if k == len(xs) // 2:
            fast.reset()
            slow.reset()
        args = (ref, 0.01 * k, float(xs[k] + rng.normal(0, 0.3)),
                float(ys[k] + rng.normal(0, 0.3)), float(heading[k] + rng.normal(0, 0.05)),
                float(rng.uniform(-1.0, 25.0)), float(rng.normal(0, 0.5)),
                float(rng.normal(0, 0.3)), mu)
        prev = ((tuple(rng.normal(0, 8000, 3)), tuple(rng.normal(0, 8000, 3)))
                if k % 3 else (None, None))
        assert fast.step(*args, *prev) == slow.step_reference(*args, *prev)
        assert (fast.int_speed, fast.int_yaw) == (slow.int_speed, slow.int_yaw)
