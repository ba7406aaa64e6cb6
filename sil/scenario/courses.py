"""The cone courses at the handling limit: the ISO 3888-1 double lane change family, the slalom.

Their geometry is fixed at a design point (speed and friction, ``maneuver_model``) so the
cones do not move with the run speed; each is a C2 path y = f(x) made of quintic
smoothsteps (``sil.scenario.paths``) whose peak curvature asks for a chosen share of the
friction there. Conventions and reasoning in ``docs/maneuvers.md``.
"""

from __future__ import annotations

import math

import numpy as np

from sil.scenario.geometry import Lane
from sil.scenario.maneuver_model import (
    BODY_FRONT_M,
    BODY_REAR_M,
    BODY_WIDTH_M,
    DEFAULT_SPEED_MPS,
    DESIGN_MU,
    DESIGN_SPEED_MPS,
    GRAVITY_MPS2,
    Maneuver,
)
from sil.scenario.paths import (
    GraphFn,
    footprint_clearance,
    path_from_graph,
    quintic_length_for_curvature,
    smoothstep5,
)

#: Peak friction demand v^2 kappa / (mu g) of the limit references: the middle of the bands
#: the handling-limit study asks for (DLC 0.90-0.97, slalom 0.90-0.95).
DLC_PEAK_DEMAND = 0.935
SLALOM_PEAK_DEMAND = 0.925
_TRANSITIONS = ("demand", "gentle", "limit")
_DLC_NAMES = {"demand": "dlc", "gentle": "dlc-gentle", "limit": "dlc-limit"}


def dlc_lanes(
    vehicle_width_m: float = BODY_WIDTH_M,
    course_start_m: float = 0.0,
    offset_m: float = 3.5,
    offset_convention: str = "edge",
) -> list[Lane]:
    """The three ISO 3888-1 gates as (x_start, x_end, y_low, y_high).

    Lane widths 1.1w+0.25 (15 m), 1.2w+0.25 (25 m), 1.3w+0.25 (15 m) with gaps of
    30 m and 25 m, and a 15 m free exit section (125 m in all). Lane 1 is
    centred on y = 0. ``offset_convention="edge"``: lane 3's right-hand edge
    (y_low) lies ``offset_m`` left of lane 1's right-hand edge; ``"centre"``:
    lane 3's centre lies ``offset_m`` left of lane 1's centre. Lane 5 shares
    lane 1's right-hand edge in both conventions.
    """
    w = vehicle_width_m
    wa, wb, wc = 1.1 * w + 0.25, 1.2 * w + 0.25, 1.3 * w + 0.25
    if offset_convention == "edge":
        yb_low = -wa / 2.0 + offset_m
    elif offset_convention == "centre":
        yb_low = offset_m - wb / 2.0
    else:
        raise ValueError(f"offset_convention must be 'edge' or 'centre', not {offset_convention!r}")
    x = course_start_m
    return [
        (x, x + 15.0, -wa / 2.0, wa / 2.0),
        (x + 45.0, x + 70.0, yb_low, yb_low + wb),
        (x + 95.0, x + 110.0, -wa / 2.0, -wa / 2.0 + wc),
    ]


def _cones_along(lanes: list[Lane], max_spacing_m: float) -> np.ndarray:
    cones = []
    for x0, x1, ylo, yhi in lanes:
        n = math.ceil((x1 - x0) / max_spacing_m)
        for xc in np.linspace(x0, x1, n + 1):
            cones.append((xc, ylo))
            cones.append((xc, yhi))
    return np.array(cones, dtype=float)


def build_dlc(
    speed_mps: float = DEFAULT_SPEED_MPS,
    vehicle_width_m: float = BODY_WIDTH_M,
    lead_in_m: float = 40.0,
    run_out_m: float = 40.0,
    offset_m: float = 3.5,
    offset_convention: str = "edge",
    clearance_m: float = 0.05,
    cone_spacing_m: float = 3.0,
    body_front_m: float = BODY_FRONT_M,
    body_rear_m: float = BODY_REAR_M,
    transitions: str = "demand",
    peak_demand: float = DLC_PEAK_DEMAND,
    design_speed_mps: float = DESIGN_SPEED_MPS,
    design_mu: float = DESIGN_MU,
) -> Maneuver:
    """ISO 3888-1 double lane change with a smooth path through the lane centres.

    The course starts at x = ``lead_in_m``. Each lane change is a quintic smoothstep
    (C2: curvature continuous) between lane centres over its gap, extended by a length e
    into both neighbouring gates. ``transitions`` picks e:

    * ``"demand"`` ("dlc", the handling-limit DLC): each lane change gets the length at
      which its peak curvature asks for ``peak_demand`` of the friction at the design
      point, v_d^2 kappa_max = peak_demand mu_d g (v_d = ``design_speed_mps``,
      mu_d = ``design_mu``); the reference car's body must then still clear every gate
      edge by ``clearance_m`` (else ValueError);
    * ``"gentle"`` ("dlc-gentle"): e as large as the body clearance ``clearance_m`` allows
      (bisection): about 0.5 g at 80 km/h;
    * ``"limit"`` ("dlc-limit"): e = 0, each lane change confined to its ISO gap, beyond
      the friction limit at 80 km/h (``clearance_m`` only reported).

    Cones stand on both edges of every gate, at most ``cone_spacing_m`` apart, ends
    included. The geometry does not depend on ``speed_mps`` (only the reference speed and
    the duration do).
    """
    if transitions not in _TRANSITIONS:
        raise ValueError(f"transitions must be one of {', '.join(_TRANSITIONS)}, "
                         f"not {transitions!r}")
    lanes = dlc_lanes(vehicle_width_m, lead_in_m, offset_m, offset_convention)
    centres = [0.5 * (lo + hi) for _, _, lo, hi in lanes]
    x_c = lead_in_m
    gaps = [(x_c + 15.0, x_c + 45.0), (x_c + 70.0, x_c + 95.0)]
    steps = [centres[1] - centres[0], centres[2] - centres[1]]

    def make(ext: tuple[float, float]) -> GraphFn:
        def fn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            y = np.full_like(np.asarray(x, dtype=float), centres[0])
            y1 = np.zeros_like(y)
            y2 = np.zeros_like(y)
            for (g0, g1), h, e in zip(gaps, steps, ext, strict=True):
                length = g1 - g0 + 2.0 * e
                s, d1, d2 = smoothstep5((x - (g0 - e)) / length)
                y = y + h * s
                y1 = y1 + h * d1 / length
                y2 = y2 + h * d2 / length**2
            return y, y1, y2

        return fn

    x_start, x_end = -10.0, x_c + 125.0 + run_out_m + 40.0
    dims = (body_front_m, body_rear_m, vehicle_width_m)
    ext = [0.0, 0.0]
    if transitions == "gentle":
        for i in range(2):
            lo, hi = 0.0, 12.0  # e <= 12 m keeps the two transitions apart in the 25 m gate

            def clearance(e: float, i: int = i) -> float:
                trial = list(ext)
                trial[i] = e
                return footprint_clearance(make((trial[0], trial[1])), x_start, x_end, lanes,
                                            *dims)

            if clearance(0.0) < clearance_m:
                raise ValueError(
                    f"vehicle width {vehicle_width_m} m with clearance {clearance_m} m "
                    "does not fit the ISO gates even with transitions confined to the gaps"
                )
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                if clearance(mid) >= clearance_m:
                    lo = mid
                else:
                    hi = mid
            ext[i] = lo
    elif transitions == "demand":
        if not (peak_demand > 0.0 and design_speed_mps > 0.0 and design_mu > 0.0):
            raise ValueError("need a positive peak demand, design speed and design friction")
        kappa = peak_demand * design_mu * GRAVITY_MPS2 / design_speed_mps**2
        for i, ((g0, g1), h) in enumerate(zip(gaps, steps, strict=True)):
            ext[i] = 0.5 * (quintic_length_for_curvature(h, kappa) - (g1 - g0))
        if min(ext) < 0.0 or ext[1] > 12.0:
            raise ValueError(f"a peak demand of {peak_demand} does not fit the ISO course "
                             f"(extensions {ext[0]:.2f} / {ext[1]:.2f} m)")
    fn = make((ext[0], ext[1]))
    body_clearance = footprint_clearance(fn, x_start, x_end, lanes, *dims)
    if transitions == "demand" and body_clearance < clearance_m:
        raise ValueError(f"a peak demand of {peak_demand} leaves the reference car "
                         f"{body_clearance:.3f} m to the gates, less than {clearance_m} m")
    ref = path_from_graph(fn, x_start, x_end, speed_mps)
    peak_ay = float(np.max(np.abs(ref.curvature_1pm))) * speed_mps**2
    first = ref.x_m < 0.5 * (gaps[0][1] + gaps[1][0])  # before the middle of gate 3
    peak_ay_1 = float(np.max(np.abs(ref.curvature_1pm[first]))) * speed_mps**2
    peak_ay_2 = float(np.max(np.abs(ref.curvature_1pm[~first]))) * speed_mps**2
    # curvature rate along the path and the lateral jerk v^3 dkappa/ds it asks for
    dkds = float(np.max(np.abs(np.diff(ref.curvature_1pm) / np.diff(ref.s_m))))
    kind = {
        "demand": (f"lane changes {gaps[0][1] - gaps[0][0] + 2 * ext[0]:.2f} m / "
                   f"{gaps[1][1] - gaps[1][0] + 2 * ext[1]:.2f} m long, peak demand "
                   f"{peak_demand:g} mu g at {design_speed_mps * 3.6:.0f} km/h, "
                   f"mu = {design_mu:g} (handling limit)"),
        "gentle": f"transitions stretched {ext[0]:.2f} m / {ext[1]:.2f} m into the gates",
        "limit": "transitions confined to the 30 m / 25 m gaps (beyond the limit)",
    }[transitions]
    return Maneuver(
        name=_DLC_NAMES[transitions],
        reference=ref,
        duration_s=(x_c + 125.0 + run_out_m) / speed_mps,
        speed_mps=speed_mps,
        cones=_cones_along(lanes, cone_spacing_m),
        lanes=lanes,
        description=(
            f"ISO 3888-1 double lane change at {speed_mps * 3.6:.0f} km/h, body width "
            f"{vehicle_width_m} m, offset {offset_m} m ({offset_convention} convention); "
            f"{kind}; reference peak lateral acceleration {peak_ay:.2f} m/s^2 "
            f"({peak_ay / GRAVITY_MPS2:.2f} g)"
        ),
        vehicle_width_m=vehicle_width_m,
        body_front_m=body_front_m,
        body_rear_m=body_rear_m,
        course_x_m=(x_c, x_c + 125.0),
        params={
            "transition_extension_1_m": ext[0],
            "transition_extension_2_m": ext[1],
            "lane_change_1_m": gaps[0][1] - gaps[0][0] + 2.0 * ext[0],
            "lane_change_2_m": gaps[1][1] - gaps[1][0] + 2.0 * ext[1],
            "peak_lateral_acceleration_mps2": peak_ay,
            "peak_lateral_acceleration_1_mps2": peak_ay_1,
            "peak_lateral_acceleration_2_mps2": peak_ay_2,
            "peak_demand_at_design_mu": peak_ay / (design_mu * GRAVITY_MPS2),
            "peak_curvature_rate_1pm2": dkds,
            "peak_lateral_jerk_mps3": dkds * speed_mps**3,
            "offset_m": offset_m,
            "clearance_m": clearance_m,
            "reference_body_clearance_m": body_clearance,
        },
    )


def build_dlc_gentle(**kwargs: float | str) -> Maneuver:
    """The gentle ISO 3888-1 double lane change (0.5 g): ``build_dlc(transitions="gentle")``."""
    if "transitions" in kwargs:
        raise TypeError("build_dlc_gentle always stretches; use build_dlc(transitions=...)")
    return build_dlc(transitions="gentle", **kwargs)  # type: ignore[arg-type]


def build_dlc_limit(**kwargs: float | str) -> Maneuver:
    """ISO 3888-1 double lane change beyond the limit: ``build_dlc(transitions="limit")``.

    Same gates and cones as "dlc"; each lane change is a quintic smoothstep between lane
    centres confined to its ISO gap (30 m, 25 m). At 80 km/h its peak lateral acceleration
    is about 1.14 g and 1.56 g, beyond mu = 1: the car cannot follow it exactly.
    Keyword arguments are those of :func:`build_dlc` (except ``transitions``).
    """
    if "transitions" in kwargs:
        raise TypeError("build_dlc_limit never stretches; use build_dlc(transitions=...)")
    return build_dlc(transitions="limit", **kwargs)  # type: ignore[arg-type]


def build_slalom(
    speed_mps: float = DEFAULT_SPEED_MPS,
    vehicle_width_m: float = BODY_WIDTH_M,
    lead_in_m: float = 40.0,
    run_out_m: float = 40.0,
    n_cones: int = 10,
    spacing_m: float = 30.0,
    amplitude_m: float | None = None,
    fade_spacings: float = 2.0,
    body_front_m: float = BODY_FRONT_M,
    body_rear_m: float = BODY_REAR_M,
    peak_demand: float = SLALOM_PEAK_DEMAND,
    design_speed_mps: float = DESIGN_SPEED_MPS,
    design_mu: float = DESIGN_MU,
) -> Maneuver:
    """Slalom: ``n_cones`` cones on y = 0, ``spacing_m`` apart, path y = A env(x) cos(pi (x-x1)/D).

    The path leaves y = 0 at x = ``lead_in_m``; the first cone stands
    ``fade_spacings`` spacings later. It passes left of the first cone
    (y = +A), right of the second, and so on. env is a quintic smoothstep
    rising over the ``fade_spacings * D`` before the first cone and falling
    over as long after the last, so the path is C2 (continuous curvature);
    with the default two spacings the fade's peak curvature is within 2 % of
    the steady A (pi/D)^2 (one spacing: +31 %). Steering period 2 D / v
    (2.7 s at 80 km/h, 30 m). ``amplitude_m=None`` (default) takes the amplitude whose
    overall peak curvature (fades included) asks for ``peak_demand`` of the friction at the
    design point: v_d^2 kappa_max = peak_demand mu_d g (bisection); the geometry does not
    depend on ``speed_mps``.
    """
    if n_cones < 2 or fade_spacings <= 0.0:
        raise ValueError("a slalom needs at least two cones and a positive fade length")
    d = spacing_m
    fade = fade_spacings * d
    x1 = lead_in_m + fade
    xn = x1 + (n_cones - 1) * d
    k = math.pi / d
    amp = [0.0 if amplitude_m is None else float(amplitude_m)]

    def fn(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = amp[0]
        x = np.asarray(x, dtype=float)
        e_in, e_in1, e_in2 = smoothstep5((x - (x1 - fade)) / fade)
        e_out, e_out1, e_out2 = smoothstep5((x - xn) / fade)
        env = e_in - e_out
        env1 = (e_in1 - e_out1) / fade
        env2 = (e_in2 - e_out2) / fade**2
        c = np.cos(k * (x - x1))
        sn = np.sin(k * (x - x1))
        y = a * env * c
        y1 = a * (env1 * c - env * k * sn)
        y2 = a * (env2 * c - 2.0 * env1 * k * sn - env * k**2 * c)
        return y, y1, y2

    x_start, x_end = -10.0, xn + fade + run_out_m + 40.0
    if amplitude_m is None:
        if not (peak_demand > 0.0 and design_speed_mps > 0.0 and design_mu > 0.0):
            raise ValueError("need a positive peak demand, design speed and design friction")
        kappa = peak_demand * design_mu * GRAVITY_MPS2 / design_speed_mps**2
        xs = np.arange(x1 - fade, xn + fade, 0.01)
        lo, hi = 0.0, 2.0 * kappa / k**2 + 1.0
        for _ in range(60):
            amp[0] = 0.5 * (lo + hi)
            _, y1, y2 = fn(xs)
            if np.max(np.abs(y2) / (1.0 + y1**2) ** 1.5) > kappa:
                hi = amp[0]
            else:
                lo = amp[0]
        amp[0] = lo
    a = amp[0]
    ref = path_from_graph(fn, x_start, x_end, speed_mps)
    peak_ay = float(np.max(np.abs(ref.curvature_1pm))) * speed_mps**2
    cones = np.column_stack([x1 + d * np.arange(n_cones), np.zeros(n_cones)])
    return Maneuver(
        name="slalom",
        reference=ref,
        duration_s=(xn + fade + run_out_m) / speed_mps,
        speed_mps=speed_mps,
        cones=cones,
        lanes=[],
        description=(
            f"slalom at {speed_mps * 3.6:.0f} km/h: {n_cones} cones {d:g} m apart on y = 0, "
            f"path amplitude {a:g} m (left of cone 1), steering period "
            f"{2 * d / speed_mps:.2f} s, steady peak lateral acceleration "
            f"{a * k**2 * speed_mps**2:.2f} m/s^2 (overall {peak_ay:.2f} m/s^2)"
        ),
        vehicle_width_m=vehicle_width_m,
        body_front_m=body_front_m,
        body_rear_m=body_rear_m,
        course_x_m=(float(x1), float(xn)),
        params={
            "amplitude_m": a,
            "spacing_m": d,
            "n_cones": float(n_cones),
            "fade_m": fade,
            "peak_lateral_acceleration_mps2": peak_ay,
            "steady_peak_lateral_acceleration_mps2": a * k**2 * speed_mps**2,
            "peak_demand_at_design_mu": peak_ay / (design_mu * GRAVITY_MPS2),
            "near_side_cone_clearance_m": a - vehicle_width_m / 2.0,
        },
    )
