"""Checks of a run made from its bus log alone (``bus.blf``) and the DBC.

An independent observer of the rig: it knows nothing of the ECU's or the plant's
internals, only the frames and their receive timestamps. Command frames that fail the
E2E checks (a foreign node's spoofs, corrupted frames) are counted apart: an actuator
discards them, so they are not judged as the ECU's commands.

* every command frame within the raw-unit magnitude limits, and within the rate
  limit relative to the previous frame with the same ID (k per-period steps when the
  frames are k periods apart, see ``dbc.limits.periods_between``);
* at most one frame per command ID per ECU cycle (cycles are delimited by the ECU's
  status frames, which the ECU sends after its commands, one per cycle with a cycle
  counter; where two consecutive status frames in the log are more than one cycle
  apart, a status frame is missing from the log and the frames between them are not
  judged for this rule: counted in ``cycles_not_delimited``), and never more than
  ``window_cycles + 1`` per ID within any window of ``window_cycles`` periods
  (a catch-up burst would break it);
* command period and sensor-to-command latency percentiles;
* command chatter (``sil.scenario.metrics.chatter_share``) of every command signal, from
  the raw integers of the valid frames in bus order, the step thresholds (5 Nm, 0.05 deg)
  turned into LSBs with the DBC's own scaling: the same figure the run's summary computes
  from the trace.

Completeness: the caller compares the frames each sender says it put on the wire with
the frames in the log (``frames_lost_in_log``). A log that lost frames makes the check
"incomplete": what it found is still reported, but its silence proves nothing. No rule
above can be broken by a frame missing from the log (a lost frame only widens the next
frame's rate allowance, never narrows it), so a loss never shows as a violation.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

import dbc
from dbc import limits
from dbc.codec import command_specs, spec_by_name
from sil.scenario.metrics import (
    CHATTER_STEER_DEG,
    CHATTER_TORQUE_NM,
    chatter_share,
    chatter_summary,
    percentiles,
)

#: Chatter step threshold per DBC unit of a command signal.
CHATTER_THRESHOLDS = {"Nm": CHATTER_TORQUE_NM, "deg": CHATTER_STEER_DEG}
_KIND = {"TrqDem": "torque", "StrDem": "steer"}


def chatter_thresholds_raw() -> dict[str, int]:
    """DBC command signal -> chatter threshold in its raw LSBs (from the DBC's scale)."""
    out: dict[str, int] = {}
    db = dbc.database()
    for spec in command_specs():
        msg = db.get_message_by_frame_id(spec.frame_id)
        for sig in spec.signals:
            dsig = msg.get_signal_by_name(sig.name)
            out[sig.name] = round(CHATTER_THRESHOLDS[str(dsig.unit)] / float(dsig.scale))
    return out


def chatter_name(signal: str) -> str:
    """summary.json name of a DBC command signal: TrqDem_FL -> torque_FL."""
    prefix, wheel = signal.split("_")
    return f"{_KIND[prefix]}_{wheel}"


@dataclass
class BusCheck:
    frames: int = 0
    command_frames: int = 0
    invalid_command_frames: int = 0
    magnitude_or_rate_violations: int = 0
    violation_examples: list[str] = field(default_factory=list)
    double_frames_in_cycle: int = 0
    window_violations: int = 0
    command_period_ms: dict = field(default_factory=dict)
    sensor_to_command_ms: dict = field(default_factory=dict)
    # command cycles with no sensor frame since the previous one (the plant silent: after
    # it stopped, a sensor loss): no response to new data, so no sensor-to-command latency
    command_cycles_without_new_sensors: int = 0
    sensor_frames: int = 0
    status_frames: int = 0
    cycles_not_delimited: int = 0
    frames_lost_in_log: int | None = None  # None: unknown (a sender's count is missing)

    @property
    def violations(self) -> int:
        return (self.magnitude_or_rate_violations + self.double_frames_in_cycle
                + self.window_violations)

    @property
    def complete(self) -> bool:
        """False when the log is known to have lost frames (unknown counts: True)."""
        return not self.frames_lost_in_log

    @property
    def status(self) -> str:
        """"violation" (something broke a rule), else "incomplete" (the log lost frames),
        else "ok"."""
        if self.violations:
            return "violation"
        return "ok" if self.complete else "incomplete"
    command_chatter: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def as_dict(self) -> dict:
        return {
            "ok": self.ok,
            "status": self.status,
            "frames_lost_in_log": self.frames_lost_in_log,
            "cycles_not_delimited": self.cycles_not_delimited,
            "sensor_frames": self.sensor_frames,
            "status_frames": self.status_frames,
            "frames": self.frames,
            "command_frames": self.command_frames,
            "invalid_command_frames": self.invalid_command_frames,
            "magnitude_or_rate_violations": self.magnitude_or_rate_violations,
            "violation_examples": self.violation_examples[:10],
            "double_frames_in_cycle": self.double_frames_in_cycle,
            "window_violations": self.window_violations,
            "command_period_ms": self.command_period_ms,
            "sensor_to_command_ms": self.sensor_to_command_ms,
            "command_cycles_without_new_sensors": self.command_cycles_without_new_sensors,
            "command_chatter": self.command_chatter,
        }


def check_frames(
    frames: Iterable[can.Message], period_s: float = limits.CONTROL_PERIOD_S,
    window_cycles: int = 25,
) -> BusCheck:
    """Run every check over frames in receive order (a list, or a log read as it goes:
    one pass, nothing kept per frame but command times and raw values)."""
    result = BusCheck()
    n_frames = 0
    status_ids = dbc.STATUS_FRAME_IDS
    last_raw: dict[int, dict[str, int]] = {}
    e2e = dbc.CommandReceiver()
    times: dict[int, list[float]] = defaultdict(list)
    in_cycle: set[int] = set()
    last_sensor_t: float | None = None
    new_sensors = False
    latencies: list[float] = []
    last_cycle: int | None = None
    pending = 0  # doubles in the current stretch, judged when its closing status frame comes
    signal_raw: dict[str, list[int]] = defaultdict(list)
    for msg in frames:
        n_frames += 1
        fid = msg.arbitration_id
        if fid in dbc.SENSOR_FRAME_IDS:
            last_sensor_t = msg.timestamp
            new_sensors = True
            result.sensor_frames += 1
            continue
        if fid in status_ids:
            result.status_frames += 1
            in_cycle.clear()
            cycle = _status_cycle(msg)
            # the stretch since the previous status frame is one cycle only if the counter
            # moved by one (the first stretch: nothing before it to miss)
            if last_cycle is None or (cycle is not None and (cycle - last_cycle) % 65536 == 1):
                result.double_frames_in_cycle += pending
            else:
                result.cycles_not_delimited += 1
            pending = 0
            last_cycle = cycle if cycle is not None else last_cycle
            continue
        if fid not in dbc.COMMAND_FRAME_IDS:
            continue
        rx = e2e.feed(msg, now=msg.timestamp)
        if not rx.accepted and rx.reason != "resync":
            # Not a valid command of ours (a spoofed or corrupted frame): an actuator
            # would discard it, so it is counted, not judged. A "resync" frame is valid
            # (the receiver only takes its counter as the reference) and is judged.
            result.invalid_command_frames += 1
            continue
        result.command_frames += 1
        if fid in in_cycle:
            pending += 1
        elif not in_cycle and last_sensor_t is not None:
            # the first command frame of a cycle: its latency from the newest sensor
            # frame, if one came since the previous cycle's commands
            if new_sensors:
                latencies.append((msg.timestamp - last_sensor_t) * 1e3)
            else:
                result.command_cycles_without_new_sensors += 1
            new_sensors = False
        in_cycle.add(fid)
        times[fid].append(msg.timestamp)
        raw = dbc.command_raw(msg)
        if raw is None:
            result.magnitude_or_rate_violations += 1
            result.violation_examples.append(f"{msg.timestamp:.4f} 0x{fid:03X}: undecodable")
            continue
        stamps = times[fid]
        gap = limits.periods_between(stamps[-1] - stamps[-2]) if len(stamps) > 1 else 1
        reason = limits.check_command_frame(raw, last_raw.get(fid), gap)
        if reason is not None:
            result.magnitude_or_rate_violations += 1
            result.violation_examples.append(f"{msg.timestamp:.4f} 0x{fid:03X}: {reason}")
        last_raw[fid] = raw
        for name, value in raw.items():
            if name in limits.COMMAND_SIGNAL_LIMITS:
                signal_raw[name].append(value)
    result.frames = n_frames
    if pending:  # doubles after the last status frame: no closing frame to delimit them
        result.cycles_not_delimited += 1
    periods: list[float] = []
    window_s = window_cycles * period_s
    for stamps in times.values():
        arr = np.asarray(stamps)
        periods.extend(np.diff(arr) * 1e3)
        # frames of this ID inside any window [t_i, t_i + window): at most window_cycles + 1
        ends = np.searchsorted(arr, arr + window_s - 1e-9, side="left")
        result.window_violations += int(np.sum(ends - np.arange(arr.size) > window_cycles + 1))
    result.command_period_ms = percentiles(periods)
    result.sensor_to_command_ms = percentiles(latencies)
    thresholds = chatter_thresholds_raw()
    shares = {
        chatter_name(name): chatter_share(np.asarray(signal_raw.get(name, []), dtype=np.int64), thr)
        for name, thr in thresholds.items()
    }
    result.command_chatter = chatter_summary(dict(sorted(shares.items(),
                                                          key=lambda kv: _order(kv[0]))))
    return result


def _order(name: str) -> tuple[int, int]:
    kind, wheel = name.split("_")
    return (0 if kind == "torque" else 1, dbc.WHEELS.index(wheel))




_STATUS_CYCLE = next(sig for sig in spec_by_name("ECU_Status").signals
                     if sig.name == "CycleCounter")


def _status_cycle(msg: can.Message) -> int | None:
    """The cycle counter of an ECU status frame (None if the frame is malformed)."""
    data = msg.data
    if len(data) != 8:
        return None
    word = int.from_bytes(data, "little")
    return (word >> _STATUS_CYCLE.start) & ((1 << _STATUS_CYCLE.length) - 1)


def check_blf(path: Path, frames_sent: int | None = None, **kwargs) -> BusCheck:
    """Read a BLF log and check it; ``frames_sent``: what the senders say they put on the
    wire (None when unknown), compared with the frames in the log. A missing log is an
    empty one."""
    if path.exists():
        frames = _read_plain_blf(path)
        if frames is not None:
            result = check_frames(frames, **kwargs)
        else:
            with can.BLFReader(str(path)) as reader:
                result = check_frames(reader, **kwargs)  # streamed: never all in memory
    else:
        result = check_frames([], **kwargs)
    if frames_sent is not None:
        result.frames_lost_in_log = max(0, frames_sent - result.frames)
    return result


class _SensorFrame:
    """A sensor frame as the checks see it: its ID and receive time only."""

    __slots__ = ("arbitration_id", "timestamp")

    def __init__(self, arbitration_id: int, timestamp: float) -> None:
        self.arbitration_id = arbitration_id
        self.timestamp = timestamp


_BLF_HEADER = struct.Struct("<4sLBBBBBBBBQQLL8H8H")
_BLF_OBJ_BASE = struct.Struct("<4sHHLL")
_BLF_CONTAINER = struct.Struct("<H6xL4x")
_BLF_LOG_CONTAINER, _BLF_CAN_MESSAGE, _BLF_CAN_MESSAGE2 = 10, 1, 86
# one classic CAN object with a version-1 header, as python-can's BLFWriter writes it
_BLF_CAN_RECORD = np.dtype([
    ("sig", "S4"), ("header_size", "<u2"), ("header_version", "<u2"), ("obj_size", "<u4"),
    ("obj_type", "<u4"), ("flags", "<u4"), ("client", "<u2"), ("version", "<u2"),
    ("stamp", "<u8"), ("channel", "<u2"), ("msg_flags", "u1"), ("dlc", "u1"),
    ("can_id", "<u4"), ("data", "S8")])


def _read_plain_blf(path: Path) -> Iterator | None:
    """The frames of a BLF log whose objects are all classic CAN messages with
    version-1 headers (what the rig's logger writes), read at once with numpy: sensor
    frames as ``_SensorFrame``, the others as ``can.Message`` with python-can's
    timestamp, ID, DLC and data. None for any other log (python-can reads those)."""
    raw = path.read_bytes()
    if len(raw) < _BLF_HEADER.size or raw[:4] != b"LOGG":
        return None
    header = _BLF_HEADER.unpack_from(raw)
    start_s = can.io.blf.systemtime_to_timestamp(header[14:22])
    pos = header[1]
    chunks = []
    while pos < len(raw):
        if len(raw) - pos < _BLF_OBJ_BASE.size:
            return None
        sig, _, _, obj_size, obj_type = _BLF_OBJ_BASE.unpack_from(raw, pos)
        if sig != b"LOBJ" or obj_type != _BLF_LOG_CONTAINER or obj_size < 32:
            return None
        body = raw[pos + _BLF_OBJ_BASE.size : pos + obj_size]
        method, _ = _BLF_CONTAINER.unpack_from(body)
        data = body[_BLF_CONTAINER.size :]
        if method == 2:
            data = zlib.decompressobj().decompress(data)
        elif method != 0:
            return None
        chunks.append(data)
        pos += obj_size + obj_size % 4
    data = b"".join(chunks)
    size = _BLF_CAN_RECORD.itemsize
    if len(data) % size:
        return None
    rec = np.frombuffer(data, dtype=_BLF_CAN_RECORD)
    if not (np.all(rec["sig"] == b"LOBJ") and np.all(rec["header_version"] == 1)
            and np.all(rec["obj_size"] == size)
            and np.all((rec["obj_type"] == _BLF_CAN_MESSAGE)
                       | (rec["obj_type"] == _BLF_CAN_MESSAGE2))
            and np.all(rec["stamp"] < 2**53) and np.all(rec["dlc"] <= 8)):
        return None
    # python-can: float(Decimal(stamp) * 1e-5 or 1e-9) + start, and a correctly rounded
    # division of an exact integer by 1e5 or 1e9 is that same double
    stamp = rec["stamp"].astype(np.float64)
    t = np.where(rec["flags"] == 1, stamp / 1e5, stamp / 1e9) + start_s
    return _frames(rec, t)


def _frames(rec: np.ndarray, t: np.ndarray) -> Iterator:
    sensor_ids = dbc.SENSOR_FRAME_IDS
    ids = (rec["can_id"] & 0x1FFFFFFF).tolist()
    ext = (rec["can_id"] & 0x80000000).astype(bool).tolist()
    flags = rec["msg_flags"].tolist()
    dlcs = rec["dlc"].tolist()
    datas = rec["data"]
    channels = rec["channel"].tolist()
    for i, (fid, ts) in enumerate(zip(ids, t.tolist(), strict=True)):
        if fid in sensor_ids and not ext[i]:
            yield _SensorFrame(fid, ts)
            continue
        dlc = dlcs[i]
        yield can.Message(timestamp=ts, arbitration_id=fid, is_extended_id=ext[i],
                          is_remote_frame=bool(flags[i] & 0x80), is_rx=not bool(flags[i] & 0x1),
                          dlc=dlc, data=datas[i].ljust(8, b"\0")[:dlc],
                          channel=channels[i] - 1)
