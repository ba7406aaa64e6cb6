"""Acceptance tests 1-4, 6, 8-10: the whole vehicle against analytic oracles."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from plant import Plant, VehicleParams
from plant.params import GRAVITY_MPS2 as G

PRESETS = ["default", "paper"]


def _hold_speed(p: Plant, v_ref: float, steer: list[float], seconds: float) -> None:
    """Drive with a speed-holding P controller on torque (10 ms command period)."""
    par = p.params
    for _ in range(round(seconds / 0.01)):
        st = p.state
        drag = 0.5 * par.air_density_kg_m3 * par.drag_coefficient * par.frontal_area_m2 * st.vx**2
        f = 3000.0 * (v_ref - st.vx) + drag + par.rolling_coefficient * par.mass_kg * G
        p.command(torque_nm=[0.25 * f * par.wheel_radius_m] * 4, steer_rad=steer)
        p.advance(0.01)


@pytest.mark.parametrize("name", PRESETS)
def test_1_static_equilibrium(name):
    """Oracle: statics: sum Fz = m g (0.1 %), front axle share = b/L, rear = a/L."""
    par = VehicleParams.load(name)
    p = Plant(par, vx0=0.0)
    p.advance(2.0)
    fz = p.state.fz
    weight = par.mass_kg * G
    assert abs(fz.sum() / weight - 1.0) < 1e-3
    assert math.isclose((fz[0] + fz[1]) / weight, par.b_m / par.wheelbase_m, rel_tol=1e-3)
    assert math.isclose((fz[2] + fz[3]) / weight, par.a_m / par.wheelbase_m, rel_tol=1e-3)


@pytest.mark.parametrize("name", PRESETS)
def test_2_steady_cornering_load_transfer_and_roll(name):
    """Oracle: roll moment balance of the whole car about the ground line:
    (Fz_R - Fz_L) B/2 = (m_s h + 4 m_u r) a_y + m_s g h' phi  (3 %), and the roll-axis
    result phi_susp = m_s a_y h' / (K_phi - m_s g h')  (5 %), phi_susp being the body roll
    relative to the axles (K-weighted (s_R - s_L)/B), since K_phi is the suspension's."""
    par = VehicleParams.load(name)
    p = Plant(par, vx0=15.0)
    d = math.radians(2.5)
    _hold_speed(p, 15.0, [d, d, 0.0, 0.0], 8.0)
    st = p.state
    assert st.ay > 0.3 * G  # a real left turn at the handling range
    ms, hp, b_half = par.sprung_kg, par.roll_arm_m, 0.5 * par.track_m
    lt = (st.fz[1] + st.fz[3] - st.fz[0] - st.fz[2]) * b_half
    moment = (ms * par.cg_height_m + 4 * par.unsprung_per_wheel_kg * par.wheel_radius_m) * st.ay
    moment += ms * G * hp * st.roll
    assert abs(lt / moment - 1.0) < 0.03
    kf, kr = par.roll_stiffness_front_nm_per_rad, par.roll_stiffness_rear_nm_per_rad
    s = st.susp_travel
    phi_susp = (kf * (s[1] - s[0]) + kr * (s[3] - s[2])) / (2 * b_half * (kf + kr))
    phi_oracle = ms * st.ay * hp / (kf + kr - ms * G * hp)
    assert abs(phi_susp / phi_oracle - 1.0) < 0.05
    assert st.roll > 0.0  # left turn: body rolls to the right (ISO: positive roll)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize(("torque", "v0"), [(-400.0, 22.0), (300.0, 8.0)])
def test_3_longitudinal_load_transfer(name, torque, v0):
    """Oracle: pitch moment balance about the ground: dFz_front L = -m a_x h_cg
    (h_cg composite CG height of sprung and unsprung masses) - h F_drag + m_s g h theta
    (CG shift of the pitched sprung mass), within 3 %."""
    par = VehicleParams.load(name)
    p = Plant(par, vx0=v0)
    p.command(torque_nm=[torque] * 4, steer_rad=[0.0] * 4)
    p.advance(2.5)  # pitch, heave and bump-steer jacking settled
    st = p.state
    m, L, h = par.mass_kg, par.wheelbase_m, par.cg_height_m
    h_cg = (par.sprung_kg * h + 4 * par.unsprung_per_wheel_kg * par.wheel_radius_m) / m
    drag = 0.5 * par.air_density_kg_m3 * par.drag_coefficient * par.frontal_area_m2 * st.vx**2
    oracle = (-m * st.ax * h_cg - h * drag + par.sprung_kg * G * h * st.pitch) / L
    d_front = st.fz[0] + st.fz[1] - 2 * par.static_wheel_load_n(0)
    assert abs(st.ax) > 2.0
    assert abs(d_front / oracle - 1.0) < 0.03


def test_4_kinematic_yaw_rate_and_mirror_symmetry():
    """Oracle: low-speed kinematics r = V tan(delta)/L (3 %); mirror symmetry of the model
    (left/right swap flips y, yaw, roll, lateral forces) to 1e-9."""
    par = VehicleParams.load("default")
    res = []
    for sign in (1.0, -1.0):
        p = Plant(par, vx0=5.0)
        d = sign * math.radians(1.0)
        _hold_speed(p, 5.0, [d, d, 0.0, 0.0], 5.0)
        res.append(p.state)
        st = p.state
        assert abs(st.yaw_rate / (st.vx * math.tan(d) / par.wheelbase_m) - 1.0) < 0.03
    a, b = res
    for f in ("x", "vx", "pitch", "heave"):
        assert abs(getattr(a, f) - getattr(b, f)) < 1e-9
    for f in ("y", "yaw", "vy", "yaw_rate", "roll"):
        assert abs(getattr(a, f) + getattr(b, f)) < 1e-9
    swap = [1, 0, 3, 2]
    assert np.allclose(a.fz, b.fz[swap], rtol=0, atol=1e-9)
    assert np.allclose(a.fy, -b.fy[swap], rtol=0, atol=1e-9)
    assert np.allclose(a.steer, -b.steer[swap], rtol=0, atol=1e-9)


@pytest.mark.parametrize("speed", [10.0, 22.22])
@pytest.mark.parametrize(("wheel", "axle"), [(0, "front"), (2, "rear")])
def test_6_relaxation_length(speed, wheel, axle):
    """Oracle: first-order lag with tau = sigma/V: after a toe step (equal and opposite on
    one axle, so the body does not move) the lateral force reaches 63 % of its new steady
    value after rolling sigma (10 %), at two speeds."""
    par = VehicleParams.load("default")
    sigma = getattr(par, f"relaxation_y_{axle}_m")
    dt = 1e-4
    p = Plant(par, vx0=speed, actuators="ideal", dt=dt)
    p.advance(0.02)
    f0, x0 = p.state.fy[wheel], p.state.x
    toe = [0.0] * 4
    toe[wheel], toe[wheel + 1] = math.radians(0.2), -math.radians(0.2)
    p.command(steer_rad=toe)
    xs, fs = [], []
    for _ in range(round(8 * sigma / speed / dt)):
        p.advance(dt)
        xs.append(p.state.x - x0)
        fs.append(p.state.fy[wheel] - f0)
    frac = np.array(fs) / fs[-1]
    k = int(np.argmax(frac >= 1 - math.exp(-1)))
    dist = np.interp(1 - math.exp(-1), frac[k - 1 : k + 1], xs[k - 1 : k + 1])
    assert abs(dist / sigma - 1.0) < 0.10


def test_8_standstill_and_launch():
    """Oracle: a car at rest with no input stays at rest (|v| < 1e-3 m/s for 10 s), also after
    being braked to a stop; 0 -> 80 km/h works with drive torque, without NaN."""
    par = VehicleParams.load("default")
    p = Plant(par, vx0=0.0)
    p.advance(10.0)
    st = p.state
    assert math.hypot(st.vx, st.vy) < 1e-3 and abs(st.yaw_rate) < 1e-6
    # braked to a stop, brake released: no creep, no chatter
    p = Plant(par, vx0=3.0)
    p.command(torque_nm=[-300.0] * 4, steer_rad=[0.0] * 4)
    p.advance(3.0)
    p.command(torque_nm=[0.0] * 4)
    v = []
    for _ in range(1000):
        p.advance(0.01)
        v.append(p.state.vx)
    assert max(abs(x) for x in v[100:]) < 1e-3
    # launch
    p = Plant(par, vx0=0.0)
    p.command(torque_nm=[400.0] * 4, steer_rad=[0.0] * 4)
    for _ in range(1500):
        p.advance(0.01)
        st = p.state
        assert np.all(np.isfinite(st.fx)) and np.all(np.isfinite(st.fz))
        if st.vx >= 80 / 3.6:
            break
    assert st.vx >= 80 / 3.6 and st.t < 15.0


def _lane_change(dt: float):
    p = Plant(VehicleParams.load("default"), vx0=22.22, dt=dt)
    for k in range(500):
        t = k * 0.01
        d = math.radians(2.5) * math.sin(2 * math.pi * t / 2.5) if t < 2.5 else 0.0
        p.command(torque_nm=[60.0] * 4, steer_rad=[d, d, 0.3 * d, 0.3 * d])
        p.advance(0.01)
    return p.state


def test_9_convergence_when_step_halves():
    """Oracle: convergence of the integrator: halving dt moves the end point < 1 cm."""
    a, b = _lane_change(0.001), _lane_change(0.0005)
    assert abs(a.y) > 2.0  # the manoeuvre really moved the car sideways
    assert math.hypot(a.x - b.x, a.y - b.y) < 0.01


@pytest.mark.parametrize("tire", ["brush", "magic-formula"])
@pytest.mark.parametrize(
    ("name", "phase"), [("default", -1.0), ("default", 1.0), ("paper", -1.0)]
)
def test_10_friction_bounds_lateral_acceleration(name, phase, tire):
    """Oracle: friction bounds the tire forces under an aggressive four-wheel steer step
    (35 deg demand, counter- or in-phase rear) at 80 km/h, mu = 1, hardware actuators.
    Brush: Coulomb, |a_y| = |sum Fy|/m <= mu g (5 % margin for heave transients). Magic
    Formula: at every step |fy_i| <= D_y(Fz_i) = (p_dy1 + p_dy2 dfz) mu Fz_i and the wheel
    fx reach the body's y axis at most with |fx_i|, so m |a_y| <= sum D_y,i + |fx_i|."""
    par = dataclasses.replace(VehicleParams.load(name), tire_model=tire)
    p = Plant(par, vx0=80 / 3.6, mu=1.0)
    d = math.radians(35.0)
    p.command(torque_nm=[0.0] * 4, steer_rad=[d, d, phase * d, phase * d])
    ay_max = 0.0
    c = par.magic_formula
    for _ in range(3000):
        p.advance(0.001)
        st = p.state
        ay_max = max(ay_max, abs(st.ay))
        assert np.all(st.fz >= 0.0)
        if tire == "magic-formula":
            d_y = np.maximum(c.p_dy1 + c.p_dy2 * (st.fz - c.fz0_n) / c.fz0_n, 0.0) * st.fz
            assert np.all(np.abs(st.fy) <= d_y * (1 + 1e-12) + 1e-9)
            assert par.mass_kg * abs(st.ay) <= np.sum(d_y + np.abs(st.fx)) * (1 + 1e-9)
    assert ay_max > 0.8 * G  # really at the limit
    if tire == "brush":
        assert ay_max <= 1.05 * G


@pytest.mark.parametrize("tire", ["magic_formula", "brush"])
def test_scratch_rows_carry_nothing_between_steps(tire):
    """The step kernel's per-corner scratch array is reused across the steps of one ``run``
    call: n steps in one call equal n calls of one step each (a fresh scratch array per
    step), bit for bit, through cornering, braking and a standstill."""
    from plant import layout as L  # noqa: N812
    from plant.model import run
    from plant.tire import MODEL_BRUSH, MODEL_MAGIC_FORMULA

    params = VehicleParams.load("default")
    p = params.vector()
    p[L.P_TIRE_MODEL] = MODEL_MAGIC_FORMULA if tire == "magic_formula" else MODEL_BRUSH
    base = Plant(params, vx0=15.0)
    s1, o1 = base._s.copy(), base._o.copy()
    s2, o2 = base._s.copy(), base._o.copy()
    torque = np.array([300.0, 300.0, -900.0, -900.0])
    steer = np.array([0.08, 0.07, -0.02, -0.02])
    for k in range(6):
        t, d = torque * (-1) ** k, steer * (1 - k / 3)
        run(s1, p, t, d, 0.9, True, True, 0.001, 200, o1)
        for _ in range(200):
            run(s2, p, t, d, 0.9, True, True, 0.001, 1, o2)
        assert s1.tobytes() == s2.tobytes() and o1.tobytes() == o2.tobytes(), k
