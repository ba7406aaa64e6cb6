"""Each maneuver's default speed: one table, read by the maneuver builders, RunConfig and the CLI.

Kept apart from :mod:`sil.scenario.maneuvers` (numpy, path geometry) so that a run's config
can name its speed without importing them.
"""

from __future__ import annotations

#: The speed a maneuver is driven at unless one is given [km/h]: the lane changes, slalom
#: and step yaw at the paper's 80 km/h; the steady circle at 60 km/h, inside the friction
#: limit on its 50 m radius (0.57 g), where 80 km/h (1.0 g) is beyond it.
DEFAULT_SPEED_KMH = 80.0
CIRCLE_SPEED_KMH = 60.0


def default_speed_kmh(maneuver: str) -> float:
    """The default speed of ``maneuver`` [km/h]."""
    return CIRCLE_SPEED_KMH if maneuver == "circle" else DEFAULT_SPEED_KMH
