"""One ECU control cycle, frames in and frames out, without any timing of its own.

Shared by the real-time ECU process (``ecu.runner``) and the lockstep engine of the
SIL, so both run exactly the same receive checks, mode logic, controller, limiter,
encoder and safety monitor.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import can
import numpy as np

import dbc
from dbc import limits
from dbc.burst import FrameBurst
from dbc.codec import command_specs, compile_source, frame_lines, status_specs
from dbc.command_unpack import command_applier
from dbc.e2e import COUNTER_MODULO
from dbc.types import Commands, EcuStatus, Sensors
from ecu.calibration import Calibration
from ecu.controller import Controller, ControllerOutput, Diagnostics
from ecu.modes import Mode, ModeConfig, ModeMachine
from ecu.options import Options
from ecu.reference import Reference
from ecu.safety.feedback import CommandFeedbackMonitor, FeedbackConfig
from ecu.safety.monitor import SafetyMonitor

_RAW_INDEX_BASE = {"torque_nm": 0, "steer_rad": 4}  # the limiter's raw layout
_BUS_VALUE = {m.value: m.bus_value for m in Mode}  # by the mode's value string


def _raw_encoder_source() -> str:
    """Python source of ``encode_raw(raw, counters)``: the four command frames from the
    limiter's eight raw references (torque FL..RR, then steering FL..RR) and the alive
    counters, straight-line per frame with the DBC's constants in it. The same frames as
    ``dbc.CommandEncoder.encode`` of the commands those raw values stand for, without the
    SI -> raw conversion (tested equal); a raw value outside its signal's DBC range raises
    ValueError as the encoder does."""
    lines = ["def encode_raw(raw, counters):", "    out = []"]
    for k, spec in enumerate(command_specs()):
        lines.append(f"    word = counters[{k}] << 8")
        for sig in spec.signals:
            if sig.index is None:  # every command signal is one wheel's element
                raise ValueError(f"{sig.name}: a command signal without a wheel index")
            i = _RAW_INDEX_BASE[sig.field] + sig.index
            lines += [f"    r = raw[{i}]",
                      f"    if r > {sig.raw_max} or r < {sig.raw_min}:",
                      f"        raise ValueError(f'{sig.name}: raw {{r!r}} outside the DBC "
                      "range')",
                      f"    word |= (r & {(1 << sig.length) - 1}) << {sig.start}"]
        lines += frame_lines(spec)
        lines.append("    out.append(m)")
        lines.append(f"    counters[{k}] = (counters[{k}] + 1) % {COUNTER_MODULO}")
    lines.append("    return out")
    return "\n".join(lines) + "\n"


_STATUS_ARGS = ("cycle_counter", "mode", "overrun_count", "solver_status",
                "solver_iterations", "step_time_us")  # the EcuStatus fields, in its order
_STATUS_INT_FIELDS = frozenset(_STATUS_ARGS[:5])


def _status_encoder_source() -> str:
    """Python source of ``encode_status(cycle_counter, mode, overrun_count, solver_status,
    solver_iterations, step_time_us, counter)``: the status frame from the ints the core
    holds (and the step time in us), each saturated at its signal's DBC range as
    ``dbc.StatusEncoder`` saturates (cycle counter wrapped at 65536), without the per-signal
    float round trip of the integer fields (tested equal)."""
    (spec,) = status_specs()
    args = ", ".join(_STATUS_ARGS)
    lines = [f"def encode_status({args}, counter):", "    word = counter << 8"]
    for sig in spec.signals:
        x = sig.field
        lo, hi = sig.raw_min, sig.raw_max
        if sig.field in _STATUS_INT_FIELDS and sig.scale == 1 and sig.offset == 0:
            if sig.field == "cycle_counter":
                lines.append(f"    {x} = {x} % 65536")
            lines += [f"    r = {hi} if {x} >= {hi} else ({lo} if {x} <= {lo} else int({x}))"]
        else:
            lines += [f"    v = float({x})",
                      "    if not _isfinite(v):",
                      f"        raise ValueError(f'{sig.name}: non-finite value {{v!r}} is "
                      "never encoded')",
                      f"    q = v / {sig.scale!r}" if sig.offset == 0 else
                      f"    q = (v - {sig.offset!r}) / {sig.scale!r}",
                      f"    r = {hi} if q >= {hi} else ({lo} if q <= {lo} else round(q))"]
        lines.append(f"    word |= (r & {(1 << sig.length) - 1}) << {sig.start}")
    lines += frame_lines(spec)
    lines.append("    return m")
    return "\n".join(lines) + "\n"


class RawCommandEncoder:
    """ECU side: the command frames from the limiter's raw references.

    The limiter's commands are its raw references times the signals' LSB, so the
    frames ``dbc.CommandEncoder`` builds from them carry exactly those raw values; this
    encoder packs them directly (one alive counter per message, as the codec's)."""

    def __init__(self) -> None:
        self._counters = [0] * len(command_specs())
        self._encode = compile_source(_raw_encoder_source(), "encode_raw")

    def encode(self, raw: list[int]) -> list[can.Message]:
        """The four command frames, in DBC order, of the eight raw references."""
        return self._encode(raw, self._counters)


class IntStatusEncoder:
    """ECU side: the status frame from the core's integers and step time (its alive
    counter as ``dbc.StatusEncoder``'s)."""

    def __init__(self) -> None:
        self._counter = 0
        self._encode = compile_source(_status_encoder_source(), "encode_status")

    def encode(self, cycle_counter: int, mode: int, overrun_count: int, solver_status: int,
               solver_iterations: int, step_time_us: float) -> list[can.Message]:
        """The status frame (one element)."""
        c = self._counter
        self._counter = (c + 1) % COUNTER_MODULO
        return [self._encode(cycle_counter, mode, overrun_count, solver_status,
                             solver_iterations, step_time_us, c)]


@dataclass
class CycleResult:
    """What one cycle produced: the frames to send and what the ECU knew."""

    command_frames: list[can.Message]
    status_frames: list[can.Message]
    mode: Mode
    sensors: Sensors | None
    output: ControllerOutput | None
    commands: Commands | None
    step_us: float
    blocked: int = 0


@dataclass
class EcuCounters:
    cycles: int = 0
    overruns: int = 0
    monitor_blocks: int = 0
    mode_cycles: dict[str, int] = field(default_factory=dict)


class EcuCore:
    """Receive checks -> mode machine -> controller -> limiter -> encode -> monitor."""

    def __init__(
        self,
        cal: Calibration,
        options: Options,
        reference: Reference,
        mode_config: ModeConfig | None = None,
        clock: Callable[[], float] = time.monotonic,
        feedback_config: FeedbackConfig | None = None,
    ) -> None:
        self.clock = clock
        self.reference = reference
        self.receiver = dbc.SensorReceiver(clock=clock)
        self.controller = Controller(cal, options)
        self.command_encoder = RawCommandEncoder()
        self.status_encoder = IntStatusEncoder()
        self.monitor = SafetyMonitor()
        self.feedback = CommandFeedbackMonitor(feedback_config)
        self._command_ids = dbc.COMMAND_FRAME_IDS
        self._command_targets = {
            fid: limits.command_targets(dbc.command_signal_names(fid)) for fid in self._command_ids
        }
        self._command_appliers = {fid: command_applier(fid) for fid in self._command_ids}
        self.modes = ModeMachine(mode_config)
        self.counters = EcuCounters()
        self._last_step_us = 0.0
        self._solver_status = 0
        self._solver_iterations = 0
        # What the actuators were last sent (allowed by the monitor), per actuator: the
        # anchor for the limiter after a dropped cycle and for both after a monitor block.
        self._sent_torque_nm = np.zeros(4)
        self._sent_steer_rad = np.zeros(4)
        self._feedback_verdict = 0

    def warm_up(self, cycles: int = 5) -> None:
        """Run the controller and encoders on synthetic straight-ahead inputs, then reset.

        The first calls compile the JIT kernels and set up the QP solver (hundreds of ms);
        doing that before the first release keeps it out of the real-time schedule.
        Nothing is sent and no counter, monitor or mode state is touched.
        """
        cal = self.controller.cal
        speed = float(np.asarray(self.reference.speed_mps)[0])
        sensors = Sensors(vx_mps=speed, wheel_speed_rad_s=np.full(4, speed / cal.wheel_radius_m),
                          wheel_load_n=cal.static_fz_n)
        out = self.controller.warm_up(sensors, self.reference, cycles)
        dbc.CommandEncoder().encode(out.commands)
        dbc.StatusEncoder().encode(EcuStatus())
        # the receive path and the feedback check on throw-away instances: their first
        # calls load compiled kernels from the cache (4-5 ms in the first real cycle)
        receiver = dbc.SensorReceiver(clock=self.clock)
        frames = dbc.SensorEncoder().encode(sensors)
        for frame in frames:
            receiver.feed(frame)
        dbc.SensorReceiver(clock=self.clock).feed_burst(frames)
        receiver.value()
        monitor = CommandFeedbackMonitor(self.feedback.config)
        monitor.note_commands(np.zeros(4), np.zeros(4))
        monitor.check(np.zeros(4), np.zeros(4), 0.0)
        monitor.note_and_check(np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4), 0.0)

    def feed(self, msg: can.Message, now: float | None = None) -> None:
        """Hand one received frame to the receive checks (never raises). A frame with one
        of the ECU's own command IDs goes to the foreign-sender check instead. ``now``: the
        frame's arrival on the core's clock (None: read the clock)."""
        if msg.arbitration_id in self._command_ids:
            self.feedback.heard(msg, self.clock() if now is None else now)
            return
        self.receiver.feed(msg, now)

    def feed_all(self, msgs: list[can.Message]) -> None:
        """``feed`` each frame of a burst in order (one call per burst; tested equal): the
        frames with command IDs to the foreign-sender check, the others to the receiver as
        one burst (checked and decoded by one compiled call)."""
        command_ids = self._command_ids
        heard = self.feedback.heard
        clock = self.clock
        rx: list[can.Message] = []
        for msg in msgs:
            if msg.arbitration_id in command_ids:
                heard(msg, clock())
            else:
                rx.append(msg)
        if rx:
            self.receiver.feed_burst(rx)

    def feed_frames(self, burst: FrameBurst) -> None:
        """``feed_all`` of ``burst.messages()`` from the burst's rows (tested equal): a
        frame with a command ID to the foreign-sender check as its message, the others to
        the receiver's row path (checked and decoded by one compiled call)."""
        command_ids = self._command_ids
        if command_ids.isdisjoint(burst.ids):
            self.receiver.feed_frames(burst)
            return
        heard = self.feedback.heard
        clock = self.clock
        rest = []
        for j, fid in enumerate(burst.ids):
            if fid in command_ids:
                heard(burst.message(j), clock())
            else:
                rest.append(j)
        if rest:
            self.receiver.feed_frames(burst.select(rest))

    def _inputs_ok(self, now: float) -> tuple[bool, Sensors | None]:
        sensors = self.receiver.value()
        if sensors is None:
            return False, None
        return not self.receiver.stale(now), sensors

    def cycle(self, now: float | None = None, overrun_last_cycle: bool = False) -> CycleResult:
        """Run one control cycle at time ``now``; return the frames to put on the bus.

        The bookkeeping around the controller step reads each attribute once and keys
        the mode count by the mode's value string (an enum member's hash is a Python
        call); the same work as ``cycle_reference`` (tested equal, output and state)."""
        now = self.clock() if now is None else now
        t_start = time.perf_counter()
        modes = self.modes
        previous = modes.mode
        receiver = self.receiver
        sensors = receiver.value()
        inputs_ok = sensors is not None and not receiver.stale(now)
        counters = self.counters
        if overrun_last_cycle:
            counters.overruns += 1
        if inputs_ok:
            feedback = self._feedback_verdict = self.feedback.note_and_check(
                self._sent_torque_nm, self._sent_steer_rad, sensors.torque_nm,  # type: ignore[union-attr]
                sensors.steer_rad, now)  # type: ignore[union-attr]
        else:
            self.feedback.note_commands(self._sent_torque_nm, self._sent_steer_rad)
            feedback = self._feedback_verdict
        mode = modes.update(inputs_ok, overrun_last_cycle, feedback)
        counters.cycles += 1
        mode_cycles = counters.mode_cycles
        key = mode._value_
        mode_cycles[key] = mode_cycles.get(key, 0) + 1

        output: ControllerOutput | None = None
        commands: Commands | None = None
        command_frames: list[can.Message] = []
        if mode is Mode.SAFE:
            commands = self.controller.limiter.safe_output()
        elif (mode is Mode.NORMAL or mode is Mode.DEGRADED) and sensors is not None:
            if previous is Mode.STARTUP or previous is Mode.SAFE:
                self._restart_controller()
            output = self.controller.step(sensors, self.reference)
            commands = output.commands
            diag = output.diagnostics
            self._solver_status = int(diag.solver_status)
            self._solver_iterations = int(diag.solver_iterations)
        # the commands are the limiter's raw references in SI: encode those integers
        if commands is not None:
            command_frames = self.command_encoder.encode(self.controller.limiter.raw)
        step_us = (time.perf_counter() - t_start) * 1e6
        last = self._last_step_us
        status_frames = self.status_encoder.encode(
            counters.cycles % 65536, _BUS_VALUE[key], min(counters.overruns, 255),
            self._solver_status, self._solver_iterations, 65000.0 if last > 65000.0 else last)
        self._last_step_us = step_us
        return CycleResult(command_frames, status_frames, mode, sensors, output, commands, step_us)

    def cycle_reference(self, now: float | None = None,
                        overrun_last_cycle: bool = False) -> CycleResult:
        """``cycle`` written plainly (readable; the oracle of ``cycle``)."""
        now = self.clock() if now is None else now
        t_start = time.perf_counter()
        previous = self.modes.mode
        inputs_ok, sensors = self._inputs_ok(now)
        if overrun_last_cycle:
            self.counters.overruns += 1
        if inputs_ok and sensors is not None:
            feedback = self._feedback_verdict = self.feedback.note_and_check(
                self._sent_torque_nm, self._sent_steer_rad, sensors.torque_nm, sensors.steer_rad,
                now)
        else:
            self.feedback.note_commands(self._sent_torque_nm, self._sent_steer_rad)
            feedback = self._feedback_verdict
        mode = self.modes.update(inputs_ok, overrun_last_cycle, feedback)
        self.counters.cycles += 1
        self.counters.mode_cycles[mode.value] = self.counters.mode_cycles.get(mode.value, 0) + 1

        output: ControllerOutput | None = None
        commands: Commands | None = None
        if mode is Mode.SAFE:
            commands = self.controller.limiter.safe_output()
        elif mode in (Mode.NORMAL, Mode.DEGRADED) and sensors is not None:
            if previous in (Mode.STARTUP, Mode.SAFE):
                self._restart_controller()
            output = self.controller.step(sensors, self.reference)
            commands = output.commands
            diag = output.diagnostics
            self._solver_status = int(diag.solver_status)
            self._solver_iterations = int(diag.solver_iterations)

        command_frames: list[can.Message] = []
        if commands is not None:
            limiter = self.controller.limiter
            command_frames = self.command_encoder.encode(limiter.torque_raw + limiter.steer_raw)
        step_us = (time.perf_counter() - t_start) * 1e6
        status_frames = self.status_encoder.encode(
            self.counters.cycles % 65536, mode.bus_value, min(self.counters.overruns, 255),
            self._solver_status, self._solver_iterations, min(self._last_step_us, 65000.0))
        self._last_step_us = step_us
        return CycleResult(command_frames, status_frames, mode, sensors, output, commands, step_us)

    def _restart_controller(self) -> None:
        """Fresh controller state, its limiter anchored on the last commands sent (which the
        monitor also holds as its reference), so the first new frame passes the rate check."""
        self.controller.reset()
        self.controller.limiter.reset(self._sent_torque_nm, self._sent_steer_rad)

    def _note_sent(self, frames: list[can.Message]) -> None:
        """Record the allowed command frames as sent: the foreign-sender check's own
        frames, and per actuator the value sent (the raw values the monitor decoded)."""
        note = self.feedback.note_sent
        for frame in frames:
            note(frame)
        appliers = self._command_appliers  # limits.apply_command_values per ID, compiled
        torque, steer = self._sent_torque_nm, self._sent_steer_rad
        for fid, values in self.monitor.allowed_values:
            appliers[fid](values, torque, steer)

    def _note_sent_reference(self, frames: list[can.Message]) -> None:
        """``_note_sent`` decoding each frame again (readable; tested equal)."""
        for frame in frames:
            self.feedback.note_sent(frame)
            values = dbc.command_values(frame)
            if values is not None:
                limits.apply_command_values(values, self._command_targets[frame.arbitration_id],
                                            self._sent_torque_nm, self._sent_steer_rad)

    def release(self, result: CycleResult, now: float) -> list[can.Message]:
        """The cycle made its deadline: pass its commands through the monitor, then send.

        After a block the monitor holds no reference for that frame's actuators (opendbc
        style): limiter and monitor are both re-anchored on what was last really sent, so
        the next frames are judged from what the actuators actually received.
        """
        allowed = self.monitor.check(result.command_frames, now)
        self._note_sent(allowed)
        result.blocked = len(result.command_frames) - len(allowed)
        if result.blocked:
            self.counters.monitor_blocks += result.blocked
            self.monitor.reset(self._sent_torque_nm, self._sent_steer_rad)
            self.controller.limiter.reset(self._sent_torque_nm, self._sent_steer_rad)
        return allowed + result.status_frames

    def summary(self) -> dict:
        """The core's record of the run; the real-time runner and the lockstep engine add
        their timing (overruns, missed periods, step percentiles) to it."""
        return {
            "cycles": self.counters.cycles,
            "monitor_blocks": self.counters.monitor_blocks,
            "monitor_block_reasons": dict(self.monitor.blocked),
            "e2e_rejects": dict(self.receiver.rejects),
            "mode_cycles": dict(self.counters.mode_cycles),
            "safe_state_entered": self.modes.safe_entries > 0,
            "safe_state_reason": self.modes.first_safe_reason,
            "final_mode": self.modes.mode.value,
            "left_startup": self.modes.mode is not Mode.STARTUP,
            **self.feedback.summary(),
        }

    def discard(self, result: CycleResult) -> list[can.Message]:
        """The cycle missed its deadline: drop its commands, re-anchor the limiter on
        the last commands actually sent (so the next frame's rate is measured from what
        the actuators really received), and send only the status frame."""
        if result.commands is not None:
            self.controller.limiter.reset(self._sent_torque_nm, self._sent_steer_rad)
        return result.status_frames


def cycle_row(result: CycleResult, t_release_s: float, t_sent_s: float, overran: bool) -> dict:
    """One JSON-able record of a cycle's internals, for the SIL trace."""
    row: dict = {
        "t_mono_s": t_release_s,
        "t_sent_s": t_sent_s,
        "mode": result.mode.value,
        "overrun": overran,
        "step_us": result.step_us,
        "blocked": result.blocked,
    }
    if result.output is not None:
        row.update(diagnostics_row(result.output.diagnostics))
    if result.commands is not None:
        row["torque_cmd_nm"] = np.asarray(result.commands.torque_nm, dtype=float).tolist()
        row["steer_cmd_rad"] = np.asarray(result.commands.steer_rad, dtype=float).tolist()
    return row


def diagnostics_row(d: Diagnostics) -> dict:
    """The controller's diagnostics as plain JSON values, named as the SIL trace expects."""
    row = {
        "demand": d.demand.tolist(),
        "achieved": d.achieved.tolist(),
        "f_alloc": d.f_alloc.tolist(),
        "fz_hat": d.fz_hat.tolist(),
        "solver_status": d.solver_status,
        "solver_iterations": d.solver_iterations,
        "fallback": d.fallback,
        "lateral_error_m": d.e_y_m,
        "heading_error_rad": d.e_phi_rad,
        "ref_yaw_rate_rad_s": d.yaw_rate_ref_rad_s,
        "s_m": d.s_m,
        "steer_target_rad": d.steer_target_rad.tolist(),
        "slip_angle_cmd_rad": d.slip_angle_rad.tolist(),
        "sensor_faults": list(d.sensor_faults),
        "errors": list(d.errors),
    }
    if d.polygons is not None:
        row["polygons"] = np.asarray(d.polygons).tolist()
    return row
