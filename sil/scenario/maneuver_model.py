"""What a maneuver is: the :class:`Maneuver` record, the reference car's body, the design point.

Every builder (``sil.scenario.courses`` for the cone courses, ``sil.scenario.free_maneuvers``
for step-yaw and circle) returns a :class:`Maneuver`; metrics, plots, the rig and the cache
read it. Kept apart from the builders so that readers of a maneuver do not import them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ecu.reference import PathReference, YawRateReference
from sil.scenario.geometry import Lane
from sil.scenario.speeds import DEFAULT_SPEED_KMH

#: Body dimensions assumed for cone checks (the paper gives none): width of a
#: compact car with a 1.48 m track, and CG-to-bumper distances from a = 1.06 m,
#: b = 1.54 m plus typical overhangs (0.84 m front, 0.76 m rear): length 4.2 m.
BODY_WIDTH_M = 1.75
BODY_FRONT_M = 1.90
BODY_REAR_M = 2.30

DEFAULT_SPEED_MPS = DEFAULT_SPEED_KMH / 3.6

#: Design point of the limit maneuvers: their geometry is fixed at this speed and friction
#: (the cones do not move with the run speed); a run at another speed scales the demand by v^2.
DESIGN_SPEED_MPS = 80.0 / 3.6
DESIGN_MU = 1.0
GRAVITY_MPS2 = 9.81


@dataclass(frozen=True, eq=False)
class Maneuver:
    """A test maneuver: the reference to track, its duration and the cone layout.

    ``lanes`` holds (x_start, x_end, y_low, y_high) of each gated section, used
    for the cone-struck and lane-excursion checks; ``cones`` the (N, 2) cone
    positions [m]. ``step_time_s``/``target_yaw_rate_rad_s`` are set for the
    step-yaw maneuver; ``steady_window_s`` is the (start, end) window used for
    steady-state metrics; ``course_x_m`` the (start, end) x of the gated course.
    """

    name: str
    reference: PathReference | YawRateReference
    duration_s: float
    speed_mps: float
    cones: np.ndarray
    lanes: list[Lane]
    description: str
    vehicle_width_m: float = BODY_WIDTH_M
    body_front_m: float = BODY_FRONT_M
    body_rear_m: float = BODY_REAR_M
    step_time_s: float | None = None
    target_yaw_rate_rad_s: float | None = None
    steady_window_s: tuple[float, float] | None = None
    course_x_m: tuple[float, float] | None = None
    params: dict[str, float] = field(default_factory=dict)
