"""What every plant behind the seam shares: a clock of whole internal steps ``dt`` and the
actuator demands held between commands (zero-order hold), checked finite on the way in."""

from __future__ import annotations

import math

import numpy as np


class SteppedPlant:
    """Base of the native and the FMU plant: ``t``, ``command`` and the step count of
    ``advance``. The subclass sets ``dt``, ``_steps`` and the demands ``_dem_t`` /
    ``_dem_s`` (4 each, FL FR RL RR)."""

    dt: float
    _steps: int
    _dem_t: np.ndarray
    _dem_s: np.ndarray

    @property
    def t(self) -> float:
        """Plant time, s: the steps taken times ``dt``."""
        return self._steps * self.dt

    def command(self, torque_nm=None, steer_rad=None) -> None:
        """Set actuator demands (4 each, FL FR RL RR), held until the next command."""
        if torque_nm is not None:
            self._dem_t[:] = finite4(torque_nm, "torque_nm")
        if steer_rad is not None:
            self._dem_s[:] = finite4(steer_rad, "steer_rad")

    def _whole_steps(self, duration_s: float) -> int:
        """``duration_s`` as a number of steps ``dt`` (ValueError if it is not a whole one)."""
        n = round(duration_s / self.dt)
        if n < 0 or abs(n * self.dt - duration_s) > 1e-9 * max(1.0, abs(duration_s)):
            raise ValueError(f"duration {duration_s} is not a whole number of steps of {self.dt}")
        return n


def finite4(v, name: str) -> np.ndarray:
    """``v`` as a float array of 4 finite numbers (ValueError naming ``name`` otherwise)."""
    a = np.asarray(v, dtype=float).reshape(-1)
    # a finite sum proves every entry finite (NaN and inf propagate); else the exact test
    if a.shape != (4,) or not (math.isfinite(sum(a.tolist())) or np.all(np.isfinite(a))):
        raise ValueError(f"{name} must be 4 finite numbers, got {v!r}")
    return a
