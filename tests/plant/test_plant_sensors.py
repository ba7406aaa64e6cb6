"""The realistic sensor model (plant/sensors.py) against its specification.

Oracles: the Gaussian sampling distributions of mean, standard deviation and variance
(tolerances of 4 standard errors of each estimator) for noise, bias and Gauss-Markov drift
with the preset TOML's numbers; closed-form tooth-edge times of a wheel turning at constant
speed for the encoder; equality for ideal sensors and for the same seed.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from dbc.types import Sensors
from plant import Plant, VehicleParams
from plant.sensors import ChannelSpec, SensorConfigError, SensorModel, SensorSpec, WheelSpeedSpec

PRESET = Path(__file__).resolve().parents[2] / "plant" / "presets" / "default.toml"
SPEC = VehicleParams.load("default").sensor_spec
assert SPEC is not None
GROUPS = ("accel", "gyro", "ins_roll_pitch", "ins_heading", "ins_velocity", "ins_position",
          "susp_travel", "steer", "torque", "wheel_load")
FIELDS = {"accel": ("ax_mps2", "ay_mps2", "az_mps2"),
          "gyro": ("yaw_rate_rad_s", "roll_rate_rad_s", "pitch_rate_rad_s"),
          "ins_roll_pitch": ("roll_rad", "pitch_rad"), "ins_heading": ("heading_rad",),
          "ins_velocity": ("vx_mps", "vy_mps"), "ins_position": ("x_m", "y_m"),
          "susp_travel": ("susp_travel_m",), "steer": ("steer_rad",), "torque": ("torque_nm",),
          "wheel_load": ("wheel_load_n",)}
DT = 0.01


def only(group: str, **keep: float) -> SensorSpec:
    """The preset's spec of one group with only the named error terms (others zero)."""
    base = getattr(SPEC, group)
    zero = ChannelSpec(part=base.part)
    ch = replace(zero, **{k: getattr(base, k) if v is None else v for k, v in keep.items()})
    empty = SensorSpec(wheel_speed=WheelSpeedSpec())
    return replace(empty, **{group: ch})


def errors(model: SensorModel, group: str, n: int, truth: Sensors | None = None) -> np.ndarray:
    """Measurement minus truth, (n, channels), at rest (every true value zero)."""
    truth = truth or Sensors()
    rows = []
    for k in range(n):
        m = model.measure(k * DT, truth)
        rows.append(np.hstack([np.atleast_1d(getattr(m, f)) - np.atleast_1d(getattr(truth, f))
                               for f in FIELDS[group]]))
    return np.array(rows)


@pytest.mark.parametrize("group", GROUPS)
def test_white_noise_sigma_and_mean_match_toml(group: str) -> None:
    """Oracle: sample mean and std of N = 10000 white samples; std within 4 sigma/sqrt(2N),
    mean within 4 sigma/sqrt(N) of zero. The IMU's sigma is density x sqrt(pi/2 x bandwidth)."""
    base = getattr(SPEC, group)
    keep = ({"noise_density": None, "bandwidth_hz": None} if base.noise_density
            else {"white_sigma": None})
    spec = only(group, **keep)
    sigma = getattr(spec, group).sample_sigma
    if group in ("accel", "gyro"):
        assert sigma == pytest.approx(base.noise_density * math.sqrt(0.5 * math.pi * 46.0))
    if sigma == 0.0:
        pytest.skip(f"{group} has no white noise in the preset")
    n = 10000
    e = errors(SensorModel(spec, seed=11), group, n)
    for c in range(e.shape[1]):
        assert abs(e[:, c].std() / sigma - 1.0) < 4.0 / math.sqrt(2 * n), (group, c)
        assert abs(e[:, c].mean()) < 4.0 * sigma / math.sqrt(n), (group, c)


@pytest.mark.parametrize("group", [g for g in GROUPS if getattr(SPEC, g).bias_sigma > 0.0])
def test_bias_constant_in_a_run_and_distributed_as_toml(group: str) -> None:
    """Oracle: the bias is constant within a run (exactly), and over 2000 seeds its std is
    bias_sigma within 4/sqrt(2 x 2000 x channels) and its mean zero within 4 standard errors."""
    spec = only(group, bias_sigma=None)
    sigma = getattr(spec, group).bias_sigma
    first = []
    for seed in range(2000):
        e = errors(SensorModel(spec, seed=seed), group, 3)
        assert np.array_equal(e[0], e[1]) and np.array_equal(e[0], e[2])
        first.append(e[0])
    b = np.array(first).ravel()
    assert abs(b.std() / sigma - 1.0) < 4.0 / math.sqrt(2 * b.size)
    assert abs(b.mean()) < 4.0 * sigma / math.sqrt(b.size)


@pytest.mark.parametrize("group", [g for g in GROUPS if getattr(SPEC, g).drift_sigma > 0.0])
def test_drift_is_gauss_markov_with_toml_sigma_and_tau(group: str) -> None:
    """Oracle: a stationary first-order Gauss-Markov process. Over 300 seeds its value at
    t = 0 and at t = 1 s has std drift_sigma (stationary from the start); within one long
    run the 10 ms increments have variance 2 sigma^2 (1 - exp(-dt/tau)) (N = 15000, 4 s.e.)."""
    spec = only(group, drift_sigma=None, drift_tau_s=None)
    ch = getattr(spec, group)
    at0, at5 = [], []
    for seed in range(300):
        m = SensorModel(spec, seed=seed)
        at0.append(errors(m, group, 1)[0])
        e5 = m.measure(1.0, Sensors())  # the Gauss-Markov update is exact for any step
        at5.append(np.hstack([np.atleast_1d(getattr(e5, f)) for f in FIELDS[group]]))
    for vals in (np.array(at0).ravel(), np.array(at5).ravel()):
        assert abs(vals.std() / ch.drift_sigma - 1.0) < 4.0 / math.sqrt(2 * vals.size)
    n = 15000
    d = np.diff(errors(SensorModel(spec, seed=5), group, n), axis=0)
    expected = 2.0 * ch.drift_sigma**2 * (1.0 - math.exp(-DT / ch.drift_tau_s))
    for c in range(d.shape[1]):
        assert abs(d[:, c].var() / expected - 1.0) < 4.0 * math.sqrt(2.0 / n)


def test_resolution_rounds_to_the_lsb() -> None:
    """Oracle: the part's resolution: every output is an integer multiple of the LSB."""
    spec = only("gyro", white_sigma=0.01, resolution=None)
    res = spec.gyro.resolution
    e = errors(SensorModel(spec, seed=2), "gyro", 200)
    np.testing.assert_allclose(e / res, np.round(e / res), atol=1e-9)


def test_heading_error_rotates_the_velocity_and_attitude_error_leaks_gravity() -> None:
    """Oracle: the INS's frame change v_body = R(-psi_hat) v_ground with psi_hat = psi + e_h
    (vy gets -e_h vx, vx gets +e_h vy), and the IMU's gravity removal with the INS attitude
    (ay gets -g e_roll, ax gets +g e_pitch), to first order in the errors."""
    spec = replace(only("ins_heading", bias_sigma=0.01), ins_roll_pitch=ChannelSpec(
        bias_sigma=0.005))
    truth = Sensors(vx_mps=20.0, vy_mps=0.5)
    m = SensorModel(spec, seed=4).measure(0.0, truth)
    e_h = m.heading_rad
    assert abs(e_h) > 1e-4
    assert m.vy_mps - 0.5 == pytest.approx(-e_h * 20.0, rel=1e-9)
    assert m.vx_mps - 20.0 == pytest.approx(e_h * 0.5, rel=1e-9)
    assert m.ay_mps2 == pytest.approx(-9.81 * m.roll_rad, rel=1e-9)
    assert m.ax_mps2 == pytest.approx(9.81 * m.pitch_rad, rel=1e-9)


# ---- wheel-speed encoder ----

def _encoder(method: str, timer_s: float) -> SensorModel:
    ws = WheelSpeedSpec(teeth=48, method=method, window_s=DT, timer_resolution_s=timer_s)
    return SensorModel(SensorSpec(wheel_speed=ws), seed=0)


@pytest.mark.parametrize("omega", [74.56, 13.3, 3.1, -20.0])
def test_period_method_is_exact_against_closed_form_edge_times(omega: float) -> None:
    """Oracle: a wheel at constant speed omega, starting half a pitch past edge 0, crosses
    edge j at t_j = (j - 1/2) p / omega (p = 2 pi / 48). The capture timer floors each edge
    time to 1 us; the period method reports (J_k - J_ref) p / (T(J_k) - T(J_ref)) with J_k
    the last edge before publication k and J_ref the last edge reported before."""
    p, r = 2.0 * math.pi / 48, 1e-6
    m = _encoder("period", r)
    omega_v = np.full(4, omega)
    stamp = lambda t: math.floor(t / r + 1e-9) * r  # noqa: E731
    sgn = 1 if omega > 0 else -1

    def edge_time(j: int) -> float:
        return (j - 0.5) * p / omega if sgn > 0 else (j + 0.5) * p / omega

    j_ref = 0
    expected_prev = omega
    for k in range(0, 300):
        t = k * DT
        got = m.measure(t, Sensors(wheel_speed_rad_s=omega_v)).wheel_speed_rad_s
        if k == 0:
            np.testing.assert_array_equal(got, omega_v)  # the unit was running before
            continue
        theta = 0.5 * p + omega * t  # angle now
        j_now = math.floor(theta / p) if sgn > 0 else math.ceil(theta / p) - 1
        if j_now != j_ref:
            expected = (j_now - j_ref) * p / (stamp(edge_time(j_now)) - stamp(edge_time(j_ref)))
            j_ref = j_now
        else:
            expected = expected_prev
            t_last = stamp(edge_time(j_ref))
            cap = p / (t - t_last)
            expected = math.copysign(min(abs(expected), cap), expected)
        np.testing.assert_allclose(got, expected, rtol=1e-12, err_msg=f"k={k}")
        expected_prev = expected
    # resolution of the method: within one timer tick over the window at speed
    if abs(omega) > 50.0:
        assert abs(got[0] - omega) < abs(omega) * 2 * r / (5 * p / abs(omega))


def test_count_method_is_edges_per_window() -> None:
    """Oracle: counting: (J_k - J_{k-1}) p / 10 ms, quantised to p / 10 ms = 13.09 rad/s."""
    p = 2.0 * math.pi / 48
    m = _encoder("count", 0.0)
    omega = 74.56
    m.measure(0.0, Sensors(wheel_speed_rad_s=np.full(4, omega)))
    j_prev = 0
    for k in range(1, 200):
        got = m.measure(k * DT, Sensors(wheel_speed_rad_s=np.full(4, omega))).wheel_speed_rad_s
        j = math.floor((0.5 * p + omega * k * DT) / p)
        np.testing.assert_allclose(got, (j - j_prev) * p / DT, rtol=1e-12)
        j_prev = j


def test_stopped_wheel_decays_to_zero() -> None:
    """Oracle: with no edge the reported speed is at most p / (time since the last edge),
    so a wheel that stops reads below 0.07 rad/s 2 s later, falling, never negative."""
    p = 2.0 * math.pi / 48
    m = _encoder("period", 1e-6)
    t = 0.0
    for k in range(100):
        t = k * DT
        m.measure(t, Sensors(wheel_speed_rad_s=np.full(4, 20.0)))
    vals = []
    for k in range(100, 300):
        t = k * DT
        vals.append(m.measure(t, Sensors(wheel_speed_rad_s=np.zeros(4))).wheel_speed_rad_s[0])
    assert min(vals) >= 0.0
    assert all(b <= a for a, b in itertools.pairwise(vals))
    assert vals[-1] <= p / (t - 1.0) < 0.07


def test_tone_wheel_pitch_error_averages_over_a_window() -> None:
    """Oracle: with per-tooth edge errors e_j (sigma s) the period method's angle over a
    window is wrong by e_J - e_ref: at constant speed omega over ~n pitches the relative
    error has std s sqrt(2) / (n p); the sample std of 2000 windows is within 25 % of it."""
    spec = SensorSpec(wheel_speed=replace(SPEC.wheel_speed, timer_resolution_s=0.0))
    s = spec.wheel_speed.tooth_pitch_error_sigma_rad
    omega = 74.56
    m = SensorModel(spec, seed=8)
    vals = np.array([m.measure(k * DT, Sensors(wheel_speed_rad_s=np.full(4, omega)))
                     .wheel_speed_rad_s for k in range(2001)])[1:]
    rel = vals / omega - 1.0
    n_pitch = omega * DT / spec.wheel_speed.pitch_rad
    expected = s * math.sqrt(2.0) / (n_pitch * spec.wheel_speed.pitch_rad)
    assert abs(rel.std() / expected - 1.0) < 0.25


# ---- plant integration ----

def _drive(plant: Plant, n: int) -> list[Sensors]:
    out = []
    for k in range(n):
        d = math.radians(2.0) * math.sin(2 * math.pi * k * DT / 2.5)
        plant.command(torque_nm=[60.0] * 4, steer_rad=[d, d, 0.0, 0.0])
        plant.advance(DT)
        out.append(plant.sensors())
    return out


def _same(a: Sensors, b: Sensors) -> bool:
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name)) for f in fields(Sensors))


def test_same_seed_same_frames_different_seed_differs() -> None:
    """Oracle: determinism: two plants with seed 3 give identical frames; seed 4 differs."""
    params = VehicleParams.load("default")
    a = _drive(Plant(params, sensors="realistic", seed=3), 200)
    b = _drive(Plant(params, sensors="realistic", seed=3), 200)
    c = _drive(Plant(params, sensors="realistic", seed=4), 200)
    assert all(_same(x, y) for x, y in zip(a, b, strict=True))
    assert not any(_same(x, y) for x, y in zip(a, c, strict=True))


def test_ideal_sensors_equal_truth() -> None:
    """Oracle: the plant's own state: ideal sensors report it unchanged."""
    p = Plant(VehicleParams.load("default"), sensors="ideal")
    _drive(p, 150)
    s, st = p.sensors(), p.state
    pairs = {"ax_mps2": st.ax, "ay_mps2": st.ay, "az_mps2": st.az, "yaw_rate_rad_s": st.yaw_rate,
             "roll_rate_rad_s": st.roll_rate, "pitch_rate_rad_s": st.pitch_rate,
             "roll_rad": st.roll, "pitch_rad": st.pitch, "heading_rad": st.yaw,
             "vx_mps": st.vx, "vy_mps": st.vy, "x_m": st.x, "y_m": st.y,
             "wheel_speed_rad_s": st.wheel_speed, "steer_rad": st.steer_actuator,
             "susp_travel_m": st.susp_travel, "torque_nm": st.torque, "wheel_load_n": st.fz}
    for name, value in pairs.items():
        assert np.array_equal(getattr(s, name), value), name


def test_one_measurement_per_plant_time() -> None:
    """Oracle: determinism: reading twice without advancing gives the same frame (no new
    noise drawn), so a second reader of the same instant sees what the bus saw."""
    p = Plant(VehicleParams.load("default"), sensors="realistic", seed=1)
    _drive(p, 20)
    assert _same(p.sensors(), p.sensors())
    q = Plant(VehicleParams.load("default"), sensors="realistic", seed=1)
    for k in range(20):
        d = math.radians(2.0) * math.sin(2 * math.pi * k * DT / 2.5)
        q.command(torque_nm=[60.0] * 4, steer_rad=[d, d, 0.0, 0.0])
        q.advance(DT)
        for _ in range(3):
            q.sensors()
    assert _same(p.sensors(), q.sensors())


def test_realistic_measurements_stay_near_truth_while_driving() -> None:
    """Oracle: the error budget of the preset: while driving, every measured signal stays
    within 6 sigma (white + bias + drift combined, plus one LSB) of the truth; wheel speeds
    within 0.5 %."""
    p = Plant(VehicleParams.load("default"), sensors="realistic", seed=9)
    q = Plant(VehicleParams.load("default"), sensors="ideal")
    for _ in range(300):
        for plant in (p, q):
            plant.command(torque_nm=[60.0] * 4, steer_rad=[0.03, 0.03, 0.0, 0.0])
            plant.advance(DT)
        s, t = p.sensors(), q.sensors()
        for group, names in FIELDS.items():
            ch = getattr(SPEC, group)
            bound = 6.0 * math.sqrt(ch.sample_sigma**2 + ch.bias_sigma**2 + ch.drift_sigma**2)
            bound += ch.resolution
            if group in ("accel", "ins_velocity"):
                bound += 9.81 * 6 * SPEC.ins_roll_pitch.drift_sigma + 25.0 * 6 * (
                    SPEC.ins_heading.drift_sigma + SPEC.ins_heading.bias_sigma)
            for n in names:
                err = np.abs(np.atleast_1d(getattr(s, n)) - np.atleast_1d(getattr(t, n)))
                assert err.max() <= bound, (n, err.max(), bound)
        np.testing.assert_allclose(s.wheel_speed_rad_s, t.wheel_speed_rad_s, rtol=5e-3)


def test_realistic_needs_a_sensors_section(tmp_path: Path) -> None:
    """A preset without [sensors] runs ideal sensors only; asking for realistic is an error."""
    text = PRESET.read_text()
    path = tmp_path / "nosensors.toml"
    path.write_text(text[: text.index("[sensors.")])
    params = VehicleParams.load(path)
    assert params.sensor_spec is None
    Plant(params, sensors="ideal")
    with pytest.raises(ValueError, match="no \\[sensors\\] section"):
        Plant(params, sensors="realistic")
    with pytest.raises(ValueError, match="sensor mode"):
        Plant(params, sensors="noisy")


# ---- the TOML section ----

@pytest.mark.parametrize(
    "old,new,key",
    [
        ("bias_sigma_mps2 = 0.049", "bias_sigma_mps2 = -0.049", "sensors.accel.bias_sigma_mps2"),
        ("bias_sigma_mps2 = 0.049", 'bias_sigma_mps2 = "0.049"', "sensors.accel.bias_sigma_mps2"),
        ("bias_sigma_mps2 = 0.049", "bias_sigma_mps2 = true", "sensors.accel.bias_sigma_mps2"),
        ("bias_sigma_mps2 = 0.049", "bias_sigma_mps = 0.049", "sensors.accel.bias_sigma_mps"),
        ("bias_sigma_mps2 = 0.049", "bias_sigma_mps2 = nan", "sensors.accel.bias_sigma_mps2"),
        ("drift_tau_s = 100.0                    # assumed: correlation",
         "drift_tau_s = 0.0 # correlation", "sensors.accel.drift_tau_s"),
        ("teeth = 48", "teeth = 0", "sensors.wheel_speed.teeth"),
        ("teeth = 48", "teeth = 48.5", "sensors.wheel_speed.teeth"),
        ('method = "period"', 'method = "edges"', "sensors.wheel_speed.method"),
        ("window_s = 0.010", "window_s = 0.0", "sensors.wheel_speed.window_s"),
        ("[sensors.steer]", "[sensors.steering]", "sensors.steering"),
        ('part = "in-wheel motor', 'part = 3\nx = "', "sensors.torque.part"),
    ],
)
def test_bad_sensor_section_names_file_and_key(tmp_path: Path, old: str, new: str,
                                               key: str) -> None:
    """Bad key, type or a negative sigma: SensorConfigError naming the file and the key."""
    text = PRESET.read_text()
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(SensorConfigError) as exc:
        VehicleParams.load(path)
    msg = str(exc.value)
    assert str(path) in msg and key in msg, msg
    assert "\n" not in msg


def test_presets_name_their_parts() -> None:
    """Every group of both presets names the part its numbers come from."""
    for name in ("default", "paper"):
        spec = VehicleParams.load(name).sensor_spec
        assert spec is not None
        for group in (*GROUPS, "wheel_speed"):
            assert getattr(spec, group).part, (name, group)
        assert spec.wheel_speed.teeth == 48 and spec.wheel_speed.method == "period"


# --- the compiled hot paths against their readable forms ------------------------------------
def test_analogue_kernel_is_bit_identical_to_numpy_reference() -> None:
    """Oracle: ``_analogue_reference`` (the numpy form of the module docstring's model) on
    the preset's channel parameters, random truths and normals, with and without drift
    advance: the same bits, and the drift state advanced alike."""
    from plant.sensors import _N, _analogue, _analogue_reference

    model = SensorModel(SPEC, seed=5)
    model.measure(0.0, Sensors())
    model.measure(DT, Sensors())  # phi and q of a 10 ms step
    rng = np.random.default_rng(11)
    drift_ref = rng.standard_normal(_N)
    drift_fast = drift_ref.copy()
    for k in range(300):
        y_true = rng.standard_normal(_N) * rng.choice([1e-3, 1.0, 30.0, 5e3])
        n = rng.standard_normal(2 * _N)
        advance = k % 7 != 0
        args = (model._bias, None, model._phi, model._q, model._white, model._quantised,
                model._res_safe, advance)
        want = _analogue_reference(y_true, n, *args[:1], drift_ref, *args[2:])
        got = _analogue(y_true, n, *args[:1], drift_fast, *args[2:])
        assert got.tobytes() == want.tobytes()
        assert drift_fast.tobytes() == drift_ref.tobytes()


def test_plant_state_snapshot_equals_dataclass_construction() -> None:
    """``Plant._build_state`` (one copy, views) equals the field-by-field dataclass build,
    value for value and type for type, along a manoeuvre; a snapshot never changes after
    later steps."""
    plant = Plant(VehicleParams.load("default"), vx0=20.0)
    old = None
    for k in range(40):
        plant.command(torque_nm=[80.0 * math.sin(k / 5)] * 4,
                      steer_rad=[0.03 * math.sin(k / 7), 0.03 * math.sin(k / 7), 0.0, 0.0])
        plant.advance(0.01)
        fast, ref = plant._build_state(), plant._build_state_reference()
        assert [f.name for f in fields(fast)] == list(vars(fast))
        for f in fields(ref):
            a, b = getattr(fast, f.name), getattr(ref, f.name)
            assert type(a) is type(b), f.name
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), f.name
        if old is not None:
            assert old[1].tobytes() == old[0].wheel_speed.tobytes()
        old = (fast, fast.wheel_speed.copy())


@pytest.mark.parametrize("method", ["period", "count"])
def test_encoder_kernel_is_bit_identical_to_python_reference(method: str) -> None:
    """Oracle: ``_wheel_speeds_reference`` (the encoder wheel by wheel in Python) run side by
    side on the same seed: wheels accelerating, braking to a stop, standing and reversing,
    with the preset's tooth-pitch errors and capture-timer resolution."""
    spec = replace(SPEC, wheel_speed=replace(SPEC.wheel_speed, method=method))
    fast, ref = SensorModel(spec, seed=9), SensorModel(spec, seed=9)
    rng = np.random.default_rng(4)
    omega = np.array([60.0, 60.0, 60.0, 60.0])
    for k in range(1500):
        phase = (k // 150) % 4
        if phase == 0:
            omega = omega + rng.normal(0.0, 2.0, 4)
        elif phase == 1:
            omega = np.maximum(omega - 3.0, 0.0)
        elif phase == 2:
            omega = np.where(rng.random(4) < 0.5, 0.0, rng.normal(0.0, 0.3, 4))
        else:
            omega = omega - 0.4
        t = k * DT
        dt = 0.0 if k == 0 else DT
        got = fast._wheel_speeds(t, dt, omega)
        want = ref._wheel_speeds_reference(t, dt, omega)
        fast._t_last = ref._t_last = t
        assert got.tobytes() == want.tobytes(), k
    for name in ("_angle", "_omega_last", "_edge_index", "_edge_time", "_ref_index",
                 "_ref_time"):
        assert getattr(fast, name).tobytes() == getattr(ref, name).tobytes(), name
