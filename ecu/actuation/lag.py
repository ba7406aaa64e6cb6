"""First-order lag arithmetic of the lower layer: eq. (24)'s gain and input, and the share
of the error a lag keeps over one period."""

from __future__ import annotations

import math


def compensation_gain(tau_s: float, period_s: float, residual_tau_s: float = 0.0) -> float:
    """Gain of eq. (24): 1 / (1 - exp(-dT/tau)), 1 for a zero time constant (no lag to undo).

    With a residual lag tau_r > 0 the compensated actuator is asked to behave as a lag
    tau_r instead of arriving in one period: (1 - exp(-dT/tau_r)) / (1 - exp(-dT/tau)),
    never below 1 (a residual slower than the actuator would slow it down).
    """
    if tau_s <= 0.0:
        return 1.0
    reach = 1.0 - math.exp(-period_s / residual_tau_s) if residual_tau_s > 0.0 else 1.0
    return max(1.0, reach / (1.0 - math.exp(-period_s / tau_s)))


def compensate(u_cmd: float, u_o: float, gain: float) -> float:
    """Eq. (24): the input that drives a first-order lag from u_o to u_cmd in one period."""
    return (u_cmd - u_o) * gain + u_o


def lag_factor(tau_s: float, period_s: float) -> float:
    """exp(-dT/tau): the share of the error a first-order lag keeps after one period (0: none)."""
    return math.exp(-period_s / tau_s) if tau_s > 0.0 else 0.0
