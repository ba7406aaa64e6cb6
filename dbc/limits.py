"""Actuator limits of Table I, in SI units and in raw CAN integers of the command signals.

The command signals are scaled so that every limit is a whole number of LSBs:
torque 0.1 Nm/LSB, steering angle 0.01 deg/LSB. Safety checks compare raw integers,
never floats (see ../shared/NOTES.md section 2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

CONTROL_PERIOD_S = 0.010

TORQUE_MAX_NM = 1250.0
TORQUE_RATE_NM_PER_PERIOD = 500.0
STEER_MAX_RAD = math.radians(35.0)
STEER_RATE_RAD_PER_PERIOD = math.radians(0.5)

TORQUE_LSB_NM = 0.1
STEER_LSB_DEG = 0.01

TORQUE_MAX_RAW = 12500
TORQUE_RATE_RAW = 5000
STEER_MAX_RAW = 3500
STEER_RATE_RAW = 50

# Command signals of vehicle.dbc and the (magnitude, rate-per-period) raw limits they obey.
COMMAND_SIGNAL_LIMITS: dict[str, tuple[int, int]] = {
    **{f"TrqDem_{w}": (TORQUE_MAX_RAW, TORQUE_RATE_RAW) for w in ("FL", "FR", "RL", "RR")},
    **{f"StrDem_{w}": (STEER_MAX_RAW, STEER_RATE_RAW) for w in ("FL", "FR", "RL", "RR")},
}

REASON_MAGNITUDE = "magnitude"
REASON_RATE = "rate"


def _finite(value: float, what: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{what} is not finite: {v!r}")
    return v


def torque_nm_to_raw(torque_nm: float) -> int:
    """Raw command integer for a torque, with the codec's rounding (``round``, half-even)."""
    return round(_finite(torque_nm, "torque_nm") / TORQUE_LSB_NM)


def torque_raw_to_nm(raw: int) -> float:
    """Torque of a raw command integer, exactly as the codec decodes it."""
    return raw * TORQUE_LSB_NM


def steer_rad_to_raw(steer_rad: float) -> int:
    """Raw command integer for a road-wheel angle (the DBC carries degrees)."""
    return round(math.degrees(_finite(steer_rad, "steer_rad")) / STEER_LSB_DEG)


def steer_raw_to_rad(raw: int) -> float:
    """Road-wheel angle of a raw command integer, exactly as the codec decodes it."""
    return math.radians(raw * STEER_LSB_DEG)


def check_command_raw(raw: int, prev_raw: int | None, max_raw: int, rate_raw: int) -> str | None:
    """Check one raw command value: ``|raw| <= max_raw`` and ``|raw - prev_raw| <= rate_raw``.

    Returns None when it passes, else the reason ("magnitude" before "rate"). Exactly at a
    limit passes; one LSB beyond fails. ``prev_raw=None`` means no reference: magnitude only.
    """
    if raw > max_raw or raw < -max_raw:
        return REASON_MAGNITUDE
    if prev_raw is not None and (raw - prev_raw > rate_raw or prev_raw - raw > rate_raw):
        return REASON_RATE
    return None


def periods_between(dt_s: float) -> int:
    """Whole control periods between two frames (at least 1, no upper cap).

    The actuator limits are rates (per 10 ms): after k periods without an accepted frame
    the next one may move k per-period steps. No cap, because a sender that obeyed the
    per-period limit every period can have moved exactly that far; a cap would reject
    its valid commands after any longer gap (a burst loss or a stuck counter) until it
    happened to come back within the cap of the stale reference. The magnitude limit
    still bounds every frame, and the actuators' own rate limit bounds what they do with
    a demand that jumps after the command-timeout fail-safe. Rounding (not ceiling) keeps
    scheduling jitter within a period from widening the allowance; a non-finite gap
    gives the strictest allowance (1).
    """
    if not math.isfinite(dt_s):
        return 1
    return max(1, round(dt_s / CONTROL_PERIOD_S))


def check_command_frame(
    raw: Mapping[str, int], prev_raw: Mapping[str, int] | None = None, periods: int = 1
) -> str | None:
    """Check every limited command signal of one frame (as from ``dbc.command_raw``).

    ``prev_raw`` is the last accepted frame of the same ID (``command_raw`` of it) or None
    (no rate reference: magnitude only; a signal missing from it likewise). Signals not in
    COMMAND_SIGNAL_LIMITS (CRC, Counter) are ignored. Returns None when the frame passes,
    else the first violation's reason ("magnitude" or "rate"). ``periods`` is the number
    of control periods since ``prev_raw`` (see :func:`periods_between`): the rate allowance
    is that many per-period steps.
    """
    for name, value in raw.items():
        lim = COMMAND_SIGNAL_LIMITS.get(name)
        if lim is None:
            continue
        prev = prev_raw.get(name) if prev_raw is not None else None
        reason = check_command_raw(value, prev, lim[0], lim[1] * periods)
        if reason is not None:
            return reason
    return None


def check_command_values(
    values: Sequence[int],
    prev: Sequence[int] | None,
    signal_limits: Sequence[tuple[int, int]],
    periods: int = 1,
) -> str | None:
    """``check_command_frame`` on raw values in a fixed signal order (the hot path).

    ``values`` and ``prev`` (the last accepted frame of the same ID, or None: magnitude
    only) as from ``dbc.command_values``; ``signal_limits`` the (magnitude, rate-per-period)
    raw limits of each signal in that order (``command_signal_limits``). Same verdict as
    ``check_command_frame`` on the same frame (tested equal).
    """
    if prev is None:
        for v, (max_raw, _) in zip(values, signal_limits, strict=True):
            if v > max_raw or v < -max_raw:
                return REASON_MAGNITUDE
        return None
    for v, p, (max_raw, rate_raw) in zip(values, prev, signal_limits, strict=True):
        if v > max_raw or v < -max_raw:
            return REASON_MAGNITUDE
        rate = rate_raw * periods
        if v - p > rate or p - v > rate:
            return REASON_RATE
    return None


def command_signal_limits(names: Sequence[str]) -> tuple[tuple[int, int], ...]:
    """(magnitude, rate-per-period) raw limits of each named command signal."""
    return tuple(COMMAND_SIGNAL_LIMITS[n] for n in names)


_WHEEL_INDEX = {"FL": 0, "FR": 1, "RL": 2, "RR": 3}


def command_targets(names: Sequence[str]) -> tuple[tuple[bool, int], ...]:
    """Per command signal: (is a torque, wheel index) -- where ``apply_command_values``
    writes it."""
    out = []
    for name in names:
        if not name.startswith(("TrqDem_", "StrDem_")):
            raise ValueError(f"{name} is not a command signal")
        out.append((name.startswith("TrqDem_"), _WHEEL_INDEX[name[-2:]]))
    return tuple(out)


def apply_command_values(
    values: Sequence[int], targets: Sequence[tuple[bool, int]], torque_nm, steer_rad
) -> None:
    """``apply_command_raw`` on raw values in a fixed signal order, with the signals'
    targets from ``command_targets`` (the hot path; same values written)."""
    for v, (is_torque, i) in zip(values, targets, strict=True):
        if is_torque:
            torque_nm[i] = v * TORQUE_LSB_NM
        else:
            steer_rad[i] = math.radians(v * STEER_LSB_DEG)


def apply_command_raw(raw: Mapping[str, int], torque_nm, steer_rad) -> None:
    """Write the SI values of one command frame's raw signals into per-wheel arrays.

    ``raw`` as from ``dbc.command_raw``; ``torque_nm`` and ``steer_rad`` are (4,) arrays
    (FL FR RL RR) updated in place for the actuators this frame carries, left as they are
    for the others.
    """
    for name, value in raw.items():
        if name.startswith("TrqDem_"):
            torque_nm[_WHEEL_INDEX[name[-2:]]] = torque_raw_to_nm(value)
        elif name.startswith("StrDem_"):
            steer_rad[_WHEEL_INDEX[name[-2:]]] = steer_raw_to_rad(value)
