"""The paper's test maneuvers: references the ECU tracks plus the cone layout.

``build(name)`` returns a :class:`Maneuver` for "step-yaw", "dlc", "dlc-gentle",
"dlc-limit", "slalom" or "circle". Path maneuvers start on the x axis heading +x; the
vehicle starts at the origin. Geometry, conventions and the reasoning behind each choice
are in ``docs/maneuvers.md``; the short version:

* step-yaw: yaw-rate profile, 0 until ``step_time_s - ramp_s``, then a linear
  ramp reaching the target (22 deg/s) exactly at ``step_time_s`` (1.0 s), held.
* dlc: ISO 3888-1 gates from the body width w; lane 3 offset 3.5 m measured
  between the right-hand (y_low) cone lines of lane 1 and lane 3; lane 5 shares
  lane 1's right-hand cone line. The path goes through the lane centres with
  quintic (C2) lane changes whose length makes their peak curvature ask for
  0.935 mu g at 80 km/h, mu = 1 (the handling limit, feasible); the geometry is fixed
  at that design point, so the demand scales with v^2 at other speeds.
* dlc-gentle: the same course, each lane change stretched into the adjacent gates as
  far as the reference car's own body footprint still clears every gate by
  ``clearance_m`` (0.50 g).
* dlc-limit: the same course, each lane change confined to its ISO gap (30 m, 25 m):
  1.14 g and 1.56 g at 80 km/h, beyond mu = 1, so no car can follow it exactly.
* slalom: 10 cones on y = 0, 30 m apart; the path is a cosine of amplitude
  ``amplitude_m`` peaking at each cone (left of cone 1, right of cone 2, ...),
  faded in and out with a C2 envelope over two cone spacings; by default the
  amplitude asks for 0.925 mu g at 80 km/h (1.64 m).
* circle: straight lead-in, clothoid entry (curvature linear in s), constant
  radius (left turn for a positive radius).
"""

from __future__ import annotations

from collections.abc import Callable

from sil.scenario.courses import (
    DLC_PEAK_DEMAND,
    SLALOM_PEAK_DEMAND,
    build_dlc,
    build_dlc_gentle,
    build_dlc_limit,
    build_slalom,
    dlc_lanes,
)
from sil.scenario.free_maneuvers import build_circle, build_step_yaw
from sil.scenario.maneuver_model import BODY_WIDTH_M, Maneuver

# The maneuvers' stable import path: the record (maneuver_model), the builders and their
# constants (courses, free_maneuvers); the path blocks are sil.scenario.paths.
__all__ = [
    "DLC_PEAK_DEMAND",
    "NAMES",
    "SLALOM_PEAK_DEMAND",
    "Maneuver",
    "build",
    "build_circle",
    "build_dlc",
    "build_dlc_gentle",
    "build_dlc_limit",
    "build_slalom",
    "build_step_yaw",
    "dlc_lanes",
]


_BUILDERS: dict[str, Callable[..., Maneuver]] = {
    "step-yaw": build_step_yaw,
    "dlc": build_dlc,
    "dlc-gentle": build_dlc_gentle,
    "dlc-limit": build_dlc_limit,
    "slalom": build_slalom,
    "circle": build_circle,
}

NAMES: tuple[str, ...] = tuple(_BUILDERS)


def build(
    name: str,
    speed_mps: float | None = None,
    vehicle_width_m: float = BODY_WIDTH_M,
    **kwargs: float | int | str,
) -> Maneuver:
    """Build a maneuver by name; ``speed_mps`` defaults to 80 km/h (60 km/h for "circle").

    Extra keyword arguments go to the maneuver's builder (``build_dlc`` etc.),
    e.g. ``lead_in_m``, ``offset_convention``, ``amplitude_m``, ``radius_m``.
    """
    try:
        builder = _BUILDERS[name]
    except KeyError:
        raise ValueError(f"unknown maneuver {name!r}; choose from {', '.join(NAMES)}") from None
    if speed_mps is not None:
        kwargs["speed_mps"] = speed_mps
    return builder(vehicle_width_m=vehicle_width_m, **kwargs)
