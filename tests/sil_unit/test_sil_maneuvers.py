"""Maneuver geometry: ISO 3888-1 gates, path smoothness, slalom period, circle, step profile."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecu import reference as ecu_reference
from ecu.reference import PathReference, YawRateReference
from sil.scenario import maneuvers
from sil.scenario.maneuvers import build, dlc_lanes
from sil.scenario.metrics import cones_struck, lane_excursion

V80 = 80.0 / 3.6


def _fd_heading_curvature(ref: PathReference) -> tuple[np.ndarray, np.ndarray]:
    """Heading at chord midpoints and curvature at interior samples, from x, y alone."""
    dx, dy = np.diff(ref.x_m), np.diff(ref.y_m)
    heading_mid = np.unwrap(np.arctan2(dy, dx))
    ds = np.diff(ref.s_m)
    kappa = np.diff(heading_mid) / (0.5 * (ds[1:] + ds[:-1]))
    return heading_mid, kappa


@pytest.mark.parametrize("width", [1.75, 2.0])
def test_dlc_gate_widths_and_lengths_follow_iso_3888_1(width: float) -> None:
    """Oracle: ISO 3888-1 table (NOTES.md section 4): 15 m at 1.1w+0.25, 30 m gap,
    25 m at 1.2w+0.25, 25 m gap, 15 m at 1.3w+0.25, 15 m exit; 125 m in all."""
    man = build("dlc", vehicle_width_m=width, lead_in_m=40.0)
    (a0, a1, alo, ahi), (b0, b1, blo, bhi), (c0, c1, clo, chi) = man.lanes
    assert (a1 - a0, b0 - a1, b1 - b0, c0 - b1, c1 - c0) == pytest.approx((15, 30, 25, 25, 15))
    assert ahi - alo == pytest.approx(1.1 * width + 0.25)
    assert bhi - blo == pytest.approx(1.2 * width + 0.25)
    assert chi - clo == pytest.approx(1.3 * width + 0.25)
    assert man.course_x_m == pytest.approx((40.0, 165.0))
    assert a0 == pytest.approx(40.0)
    # edge convention: lane 3's right edge 3.5 m left of lane 1's; lane 5 shares lane 1's
    assert blo - alo == pytest.approx(3.5)
    assert clo == pytest.approx(alo)
    assert (alo + ahi) / 2 == pytest.approx(0.0)


def test_dlc_centre_convention_offsets_lane_centres() -> None:
    """Oracle: the definition of the centre-to-centre convention."""
    lanes = dlc_lanes(1.75, 0.0, 3.5, "centre")
    centres = [(lo + hi) / 2 for _, _, lo, hi in lanes]
    assert centres[1] - centres[0] == pytest.approx(3.5)
    with pytest.raises(ValueError):
        dlc_lanes(1.75, 0.0, 3.5, "middle")


@pytest.mark.parametrize("name", ["dlc", "dlc-gentle"])
@pytest.mark.parametrize("convention", ["edge", "centre"])
def test_dlc_reference_passes_inside_every_gate(name: str, convention: str) -> None:
    """Oracle: the gate bounds. Inside every gate the reference CG keeps half a body
    width from both edges and reaches the lane centre; the reference car's body (heading
    along the path) strikes no cone and keeps the clearance to every gate edge."""
    man = build(name, offset_convention=convention)
    ref = man.reference
    assert isinstance(ref, PathReference)
    for x0, x1, lo, hi in man.lanes:
        inside = (ref.x_m >= x0) & (ref.x_m <= x1)
        assert inside.sum() > 100
        y = ref.y_m[inside]
        assert np.all(y > lo + man.vehicle_width_m / 2) and np.all(y < hi - man.vehicle_width_m / 2)
        # the path reaches the lane centre inside every gate
        assert np.min(np.abs(y - (lo + hi) / 2)) < 1e-6
    dims = (man.body_front_m, man.body_rear_m, man.vehicle_width_m)
    assert cones_struck(ref.x_m, ref.y_m, ref.heading_rad, man.cones, *dims).size == 0
    exc = lane_excursion(ref.x_m, ref.y_m, ref.heading_rad, man.lanes, *dims)
    assert np.max(exc) <= -man.params["clearance_m"] + 1e-3


def test_dlc_cones_stand_on_gate_edges() -> None:
    """Oracle: gate bounds; at most 3 m between neighbouring cones along an edge."""
    man = build("dlc")
    for x0, x1, lo, hi in man.lanes:
        for edge in (lo, hi):
            xs = np.sort(man.cones[(np.abs(man.cones[:, 1] - edge) < 1e-9)
                                   & (man.cones[:, 0] >= x0) & (man.cones[:, 0] <= x1), 0])
            assert xs[0] == pytest.approx(x0) and xs[-1] == pytest.approx(x1)
            assert np.max(np.diff(xs)) <= 3.0 + 1e-9


@pytest.mark.parametrize(("name", "kappa_atol"), [("dlc", 2e-4), ("dlc-gentle", 5e-5),
                                                 ("dlc-limit", 3e-4), ("slalom", 5e-5),
                                                 ("circle", 5e-5)])
def test_heading_and_curvature_match_finite_differences_of_xy(name: str,
                                                              kappa_atol: float) -> None:
    """Independent oracle: heading = atan2(dy, dx) and curvature = d heading / ds from
    finite differences of the sampled x, y; arc length = chord length. The difference
    quotient's error where dkappa/ds jumps (the ends of a quintic, C2 not C3) is about
    ds x |jump| / 4: 0.1 m x 1.3e-2 /m^2 / 4 = 3e-4 /m for the dlc-limit's 25 m gap,
    0.1 x 6e-3 / 4 = 1.5e-4 /m for the dlc's 32.4 m lane change, below 5e-5 /m for the
    gentler paths."""
    ref = build(name).reference
    assert isinstance(ref, PathReference)
    chord = np.hypot(np.diff(ref.x_m), np.diff(ref.y_m))
    np.testing.assert_allclose(chord, np.diff(ref.s_m), atol=2e-5)
    heading_mid, kappa_fd = _fd_heading_curvature(ref)
    heading_at_mid = 0.5 * (ref.heading_rad[1:] + ref.heading_rad[:-1])
    np.testing.assert_allclose(heading_mid, heading_at_mid, atol=5e-5)
    np.testing.assert_allclose(kappa_fd, ref.curvature_1pm[1:-1], atol=kappa_atol)


@pytest.mark.parametrize(("name", "dk_max"), [("dlc", 6.5e-4), ("dlc-gentle", 5e-4),
                                             ("slalom", 5e-4), ("circle", 5e-4)])
def test_paths_start_straight_and_have_continuous_curvature(name: str, dk_max: float) -> None:
    """Oracle: C2 construction: zero offset and curvature on the first 15 m; curvature
    changes per 0.1 m sample bounded by the quintic's largest third derivative
    (h S3(0) / L^3: 2e-3 /m^2 for dlc-gentle, 3.41 x 60 / 32.39^3 = 6.0e-3 /m^2 for dlc),
    far below the ~2e-2 /m jump of a C1 (cosine) blend."""
    man = build(name)
    ref = man.reference
    assert isinstance(ref, PathReference)
    start = ref.s_m < 15.0
    assert np.all(np.abs(ref.y_m[start]) < 1e-12)
    assert np.all(np.abs(ref.curvature_1pm[start]) < 1e-12)
    assert np.max(np.abs(np.diff(ref.curvature_1pm))) < dk_max
    assert np.all(ref.speed_mps == man.speed_mps)


def test_dlc_gentle_peak_lateral_acceleration_is_below_friction() -> None:
    """Oracle: mu g = 9.81 m/s^2; the gentle reference alone must not demand more than 0.7 g."""
    man = build("dlc-gentle")
    ref = man.reference
    assert isinstance(ref, PathReference)
    ay = np.max(np.abs(ref.curvature_1pm)) * V80**2
    assert 3.0 < ay < 0.7 * 9.81
    assert man.params["peak_lateral_acceleration_mps2"] == pytest.approx(ay)


def test_slalom_cones_and_alternating_passes() -> None:
    """Oracle: 10 cones 30 m apart on y = 0; the path is at +A, -A, ... at the cones."""
    man = build("slalom", amplitude_m=1.25)
    ref = man.reference
    assert isinstance(ref, PathReference)
    assert man.cones.shape == (10, 2)
    np.testing.assert_allclose(np.diff(man.cones[:, 0]), 30.0)
    np.testing.assert_allclose(man.cones[:, 1], 0.0)
    y_at = np.interp(man.cones[:, 0], ref.x_m, ref.y_m)
    np.testing.assert_allclose(y_at, 1.25 * (-1.0) ** np.arange(10), atol=1e-4)
    dims = (man.body_front_m, man.body_rear_m, man.vehicle_width_m)
    assert cones_struck(ref.x_m, ref.y_m, ref.heading_rad, man.cones, *dims).size == 0


def test_slalom_steering_period_is_2_7_s_at_80_kmh() -> None:
    """Oracle: period = 2 x 30 m / 22.22 m/s = 2.70 s (NOTES.md section 4), measured from
    the time between curvature zero crossings along the path at the reference speed."""
    man = build("slalom")
    ref = man.reference
    assert isinstance(ref, PathReference)
    t = ref.s_m / man.speed_mps
    k = ref.curvature_1pm
    x0, x1 = man.course_x_m
    sel = (ref.x_m > x0) & (ref.x_m < x1)
    idx = np.flatnonzero(sel[:-1] & (np.sign(k[:-1]) != np.sign(k[1:])))
    tz = t[idx] - k[idx] * (t[idx + 1] - t[idx]) / (k[idx + 1] - k[idx])
    period = 2.0 * float(np.mean(np.diff(tz)))
    assert period == pytest.approx(2.7, rel=0.01)


def test_slalom_fade_keeps_curvature_near_steady_value() -> None:
    """Oracle: steady peak curvature A (pi/D)^2 of the cosine; the fade adds at most 5 %."""
    man = build("slalom", amplitude_m=1.25)
    ref = man.reference
    assert isinstance(ref, PathReference)
    steady = 1.25 * (math.pi / 30.0) ** 2
    assert np.max(np.abs(ref.curvature_1pm)) == pytest.approx(steady, rel=0.05)


def test_circle_points_lie_on_the_circle() -> None:
    """Oracle: plane geometry: after the clothoid every point is R from the centre
    p + R n found from one point and its heading; curvature 1/R."""
    man = build("circle", speed_mps=60 / 3.6, radius_m=50.0, lead_in_m=20.0, entry_m=20.0)
    ref = man.reference
    assert isinstance(ref, PathReference)
    arc = ref.x_m > -1e9
    arc &= ref.s_m > 10.0 + 20.0 + 20.0 + 1.0  # path starts 10 m behind the car
    i = int(np.flatnonzero(arc)[0])
    cx = ref.x_m[i] - 50.0 * math.sin(ref.heading_rad[i])
    cy = ref.y_m[i] + 50.0 * math.cos(ref.heading_rad[i])
    r = np.hypot(ref.x_m[arc] - cx, ref.y_m[arc] - cy)
    np.testing.assert_allclose(r, 50.0, atol=1e-3)
    np.testing.assert_allclose(ref.curvature_1pm[arc], 1 / 50.0)
    assert ref.s_m[-1] > man.speed_mps * man.duration_s


def test_step_yaw_profile_reaches_22_deg_s_at_1_s() -> None:
    """Oracle: the paper's definition: 80 km/h, 22 deg/s reached at 1 s, held."""
    man = build("step-yaw")
    ref = man.reference
    assert isinstance(ref, YawRateReference)
    target = math.radians(22.0)
    at = np.interp([0.0, 0.5, 0.99, 1.0, 3.0, 5.0], ref.t_s, ref.yaw_rate_rad_s)
    np.testing.assert_allclose(at, [0, 0, 0, target, target, target], atol=1e-12)
    assert man.speed_mps == pytest.approx(V80)
    assert man.duration_s == pytest.approx(5.0)
    assert man.steady_window_s == pytest.approx((3.0, 5.0))


@pytest.mark.parametrize("name", maneuvers.NAMES)
def test_references_round_trip_through_the_ecu_file_format(name: str, tmp_path) -> None:
    """Oracle: ecu.reference.load(save(x)) == x (the launcher-to-ECU path)."""
    man = build(name)
    path = tmp_path / "ref.json"
    ecu_reference.save(man.reference, path)
    back = ecu_reference.load(path)
    assert back.kind == man.reference.kind
    for col in ("s_m", "x_m", "y_m", "curvature_1pm", "t_s", "yaw_rate_rad_s"):
        if hasattr(man.reference, col):
            np.testing.assert_array_equal(getattr(back, col), getattr(man.reference, col))


def test_unknown_maneuver_and_impossible_gates_are_rejected() -> None:
    """Oracle: the API contract: unknown names and infeasible widths raise ValueError."""
    with pytest.raises(ValueError):
        build("moose")
    with pytest.raises(ValueError):
        build("dlc", clearance_m=0.5)


# ---------------------------------------------------------------------------
# dlc-limit: the same ISO course, lane changes confined to the gaps


def test_dlc_limit_has_the_dlc_course_and_cones() -> None:
    """Oracle: ISO 3888-1 (NOTES.md section 4): the course does not depend on the path, so
    gates, cones, course span and duration equal those of "dlc-gentle"; only the path
    differs."""
    a, b = build("dlc-gentle"), build("dlc-limit")
    assert b.name == "dlc-limit"
    assert b.lanes == a.lanes
    np.testing.assert_array_equal(b.cones, a.cones)
    assert b.course_x_m == a.course_x_m and b.duration_s == a.duration_s
    assert isinstance(a.reference, PathReference) and isinstance(b.reference, PathReference)
    y_b = np.interp(a.reference.x_m, b.reference.x_m, b.reference.y_m)
    assert np.max(np.abs(y_b - a.reference.y_m)) > 0.5


@pytest.mark.parametrize("convention", ["edge", "centre"])
def test_dlc_limit_is_on_the_lane_centres_throughout_every_gate(convention: str) -> None:
    """Oracle: the definition (no stretching): over each whole gate the path lies on the lane
    centre with zero heading and curvature; inside each gap it moves monotonically between
    the two centres, halfway at mid-gap; the reference car strikes no cone, stays inside
    every gate, with the clearance it reports."""
    man = build("dlc-limit", offset_convention=convention)
    ref = man.reference
    assert isinstance(ref, PathReference)
    centres = [(lo + hi) / 2 for _, _, lo, hi in man.lanes]
    for (x0, x1, _, _), yc in zip(man.lanes, centres, strict=True):
        inside = (ref.x_m >= x0) & (ref.x_m <= x1)
        assert inside.sum() > 140
        np.testing.assert_allclose(ref.y_m[inside], yc, atol=1e-9)
        assert np.all(np.abs(ref.heading_rad[inside]) < 1e-6)
        assert np.all(np.abs(ref.curvature_1pm[inside]) < 1e-6)
    gaps = ((man.lanes[0][1], man.lanes[1][0]), (man.lanes[1][1], man.lanes[2][0]))
    for k, (g0, g1) in enumerate(gaps):
        gap = (ref.x_m > g0) & (ref.x_m < g1)
        step = np.diff(ref.y_m[gap]) * np.sign(centres[k + 1] - centres[k])
        assert np.all(step > 0.0)
        mid = np.interp(0.5 * (g0 + g1), ref.x_m, ref.y_m)
        assert mid == pytest.approx(0.5 * (centres[k] + centres[k + 1]), abs=1e-3)
    dims = (man.body_front_m, man.body_rear_m, man.vehicle_width_m)
    assert cones_struck(ref.x_m, ref.y_m, ref.heading_rad, man.cones, *dims).size == 0
    exc = lane_excursion(ref.x_m, ref.y_m, ref.heading_rad, man.lanes, *dims)
    assert np.max(exc) < 0.0
    assert np.max(exc) == pytest.approx(-man.params["reference_body_clearance_m"], abs=0.01)


def test_dlc_limit_peak_lateral_acceleration_is_the_quintic_over_the_gap_beyond_mu() -> None:
    """Analytic oracle: a quintic smoothstep of height h over L peaks at y'' = h 10/sqrt(3)/L^2
    (at u* = (3 - sqrt 3)/6, where y' = h S'(u*)/L); curvature y'' / (1 + y'^2)^1.5, peak
    a_y = v^2 x that. For w = 1.75 m (3.5875 m over 30 m, 3.4125 m over 25 m): about 1.14 g
    and 1.56 g, both beyond mu g = 9.81 m/s^2, while "dlc-gentle" stays below 0.7 g."""
    man = build("dlc-limit")
    centres = [(lo + hi) / 2 for _, _, lo, hi in man.lanes]
    u = (3.0 - math.sqrt(3.0)) / 6.0
    s1 = 30.0 * u**2 * (1.0 - u) ** 2
    expected = []
    for h, length in ((centres[1] - centres[0], 30.0), (centres[2] - centres[1], 25.0)):
        y2 = abs(h) * 10.0 / math.sqrt(3.0) / length**2
        y1 = abs(h) * s1 / length
        expected.append(y2 / (1.0 + y1**2) ** 1.5 * V80**2)
    assert man.params["peak_lateral_acceleration_1_mps2"] == pytest.approx(expected[0], rel=0.01)
    assert man.params["peak_lateral_acceleration_2_mps2"] == pytest.approx(expected[1], rel=0.01)
    assert 1.1 * 9.81 < expected[0] < expected[1] < 1.65 * 9.81
    assert man.params["peak_lateral_acceleration_mps2"] == pytest.approx(max(expected), rel=0.01)
    assert build("dlc-gentle").params["peak_lateral_acceleration_mps2"] < 0.7 * 9.81


def test_dlc_limit_is_c2_with_the_quintic_jerk_bound() -> None:
    """Oracle: C2 construction: straight first 15 m; curvature change per 0.1 m sample at
    most h S'''(0) / L^3 x 0.1 m = 3.41 x 60 / 25^3 x 0.1 = 1.3e-3 /m (the 25 m gap), with
    no jump of a C1 blend (~2e-2 /m)."""
    ref = build("dlc-limit").reference
    assert isinstance(ref, PathReference)
    start = ref.s_m < 15.0
    assert np.all(np.abs(ref.y_m[start]) < 1e-12)
    assert np.max(np.abs(np.diff(ref.curvature_1pm))) < 1.4e-3


def test_dlc_limit_refuses_stretching() -> None:
    """Oracle: "dlc-limit" is by definition unstretched; build_dlc(transitions="limit") is
    the same."""
    with pytest.raises(TypeError):
        maneuvers.build_dlc_limit(transitions="gentle")
    a, b = maneuvers.build_dlc(transitions="limit").reference, build("dlc-limit").reference
    assert isinstance(a, PathReference) and isinstance(b, PathReference)
    np.testing.assert_array_equal(a.y_m, b.y_m)
    assert "dlc-limit" in maneuvers.NAMES


@pytest.mark.parametrize("name", maneuvers.NAMES)
def test_a_run_config_drives_each_maneuver_at_the_speed_its_builder_uses(name: str) -> None:
    """Oracle: the maneuver builder's own default speed (built without a speed), so a
    RunConfig made in code, the CLI and the builder agree; the circle's 60 km/h keeps its
    50 m radius at 0.57 g, inside the friction limit."""
    from sil.rig.config import RunConfig

    cfg = RunConfig(maneuver=name)
    assert cfg.speed_mps == pytest.approx(build(name).speed_mps, rel=1e-12)
    assert RunConfig(maneuver=name, speed_kmh=70.0).speed_kmh == 70.0
    assert cfg.speed_kmh == (60.0 if name == "circle" else 80.0)
