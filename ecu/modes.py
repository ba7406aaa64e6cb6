"""The ECU's operating-mode state machine.

States and transitions (evaluated once per control cycle, in this order):

* ``STARTUP`` -> ``NORMAL`` when every sensor message has been received fresh and
  valid once. No commands are sent in STARTUP (the actuators hold their
  power-on state: zero torque, straight wheels). STARTUP is reported as DEGRADED
  on the bus.
* any -> ``SAFE`` when a sensor message has been stale or invalid for more than
  ``safe_after_stale_cycles`` consecutive cycles (reason ``sensor_timeout``), after
  ``safe_after_overruns`` consecutive deadline overruns (``overruns``), or when the
  command-feedback monitor (``ecu.safety.feedback``) reports a persistent mismatch
  between the actuators' status and the commands sent (``command_feedback``; its
  own persistence: 10 consecutive cycles). SAFE sends the safe output: torque ramps
  to zero at the rate limit, steering holds.
* ``NORMAL`` <-> ``DEGRADED``: DEGRADED while some sensor message is stale (for
  at most ``safe_after_stale_cycles`` cycles, the controller runs on the last
  valid values), the previous cycle overran, or the feedback monitor suspects a
  mismatch (3 consecutive cycles); back to NORMAL on the first healthy cycle.
* ``SAFE`` -> ``NORMAL`` only after ``recover_after_cycles`` consecutive healthy
  cycles (all inputs fresh, no overrun, actuator feedback within tolerance); the
  controller is then re-initialised from the measured actuator state.

Pure logic with no clock of its own: the caller feeds one observation a cycle.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from dbc.types import EcuMode


class Mode(Enum):
    STARTUP = "startup"
    NORMAL = "normal"
    DEGRADED = "degraded"
    SAFE = "safe"

    @property
    def bus_value(self) -> EcuMode:
        """The value sent in the status frame (STARTUP is reported as DEGRADED)."""
        return _BUS_VALUE[self]


_BUS_VALUE = {
    Mode.STARTUP: EcuMode.DEGRADED,
    Mode.NORMAL: EcuMode.NORMAL,
    Mode.DEGRADED: EcuMode.DEGRADED,
    Mode.SAFE: EcuMode.SAFE,
}


@dataclass(frozen=True)
class ModeConfig:
    safe_after_stale_cycles: int = 5  # 50 ms of missing or invalid sensor data
    safe_after_overruns: int = 3  # K consecutive deadline overruns
    recover_after_cycles: int = 100  # 1 s healthy before leaving SAFE


class ModeMachine:
    """Tracks the mode from per-cycle health observations."""

    def __init__(self, config: ModeConfig | None = None) -> None:
        self.config = config or ModeConfig()
        self.mode = Mode.STARTUP
        self.stale_cycles = 0
        self.consecutive_overruns = 0
        self.healthy_cycles = 0
        self.safe_entries = 0
        self.first_safe_reason: str | None = None
        self.last_safe_reason: str | None = None

    def update(self, inputs_ok: bool, overrun_last_cycle: bool, feedback: int = 0) -> Mode:
        """Advance one cycle. ``inputs_ok``: every sensor message fresh and valid;
        ``feedback``: the command-feedback verdict (0 within tolerance, 1 a persistent
        mismatch: DEGRADED, 2 a mismatch beyond its SAFE persistence)."""
        cfg = self.config
        self.stale_cycles = 0 if inputs_ok else self.stale_cycles + 1
        self.consecutive_overruns = self.consecutive_overruns + 1 if overrun_last_cycle else 0
        healthy = inputs_ok and not overrun_last_cycle and feedback == 0
        self.healthy_cycles = self.healthy_cycles + 1 if healthy else 0

        if self.mode is Mode.STARTUP:
            if inputs_ok:
                self.mode = Mode.NORMAL
            return self.mode

        reason = None
        if self.stale_cycles > cfg.safe_after_stale_cycles:
            reason = "sensor_timeout"
        elif self.consecutive_overruns >= cfg.safe_after_overruns:
            reason = "overruns"
        elif feedback >= 2:
            reason = "command_feedback"
        if reason is not None:
            if self.mode is not Mode.SAFE:
                self.safe_entries += 1
                self.first_safe_reason = self.first_safe_reason or reason
                self.last_safe_reason = reason
            self.mode = Mode.SAFE
            return self.mode

        if self.mode is Mode.SAFE:
            if self.healthy_cycles >= cfg.recover_after_cycles:
                self.mode = Mode.NORMAL
            return self.mode

        self.mode = Mode.NORMAL if healthy else Mode.DEGRADED
        return self.mode
