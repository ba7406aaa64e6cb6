"""What a run recorded (:class:`RunRecords`) and its per-cycle rows as a Trace.

Both the real-time rig (JSON-lines and stats files from the two processes, collected by
:meth:`RunRecords.from_realtime`) and the lockstep engine return one ``RunRecords``:
plant rows at each 10 ms publication instant t_k, ECU rows at each cycle release, and
each side's summary (``plant.core.PlantCore.summary``, ``ecu.node.EcuCore.summary`` plus
the timing of whoever ran the ECU). The ECU cycle that follows publication k is paired
with plant row k (the first ECU release in [t_k, t_k + period)).
"""

from __future__ import annotations

import functools
import json
import math
import struct
import zlib
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np
from can.io import blf as _blf

from dbc import rowstream
from dbc.burst import FrameBurst
from plant.core import RowTable, truth_row_layout
from sil.rig.rows import CycleRows
from sil.scenario.trace import AFV_VERTICES, WHEEL_NAMES, Trace

_PLANT_SCALARS = {
    "x": "x_m", "y": "y_m", "yaw": "yaw_rad", "vx": "vx_mps", "vy": "vy_mps",
    "yaw_rate": "yaw_rate_rad_s", "ax": "ax_mps2", "ay": "ay_mps2", "roll": "roll_rad",
    "pitch": "pitch_rad",
}
_PLANT_WHEELS = {
    "fz": "fz_true_n", "fx": "fx_true_n", "fy": "fy_true_n", "torque": "torque_true_nm",
    "steer": "steer_true_rad", "slip_ratio": "slip_ratio", "slip_angle": "slip_angle_rad",
    "slip_ratio_tire": "slip_ratio_tire", "slip_angle_tire": "slip_angle_tire_rad",
    "wheel_speed": "wheel_speed_rad_s", "steer_actuator": "steer_actuator_rad",
    "motor_torque": "motor_torque_nm", "brake_torque": "brake_torque_nm",
    "demand_torque": "plant_torque_demand_nm", "demand_steer": "plant_steer_demand_rad",
}
_ECU_SCALARS = {
    "ref_yaw_rate_rad_s": "ref_yaw_rate_rad_s", "lateral_error_m": "lateral_error_m",
    "heading_error_rad": "heading_error_rad", "solver_status": "solver_status",
    "solver_iterations": "solver_iterations", "step_us": "ecu_step_us",
}
_MODES = {"startup": 1, "normal": 0, "degraded": 1, "safe": 2}


# One classic CAN frame as BLFWriter stores it: object header (base + v1) and CAN_MESSAGE.
_BLF_CAN_OBJECT = struct.Struct("<4sHHLL" "LHHQ" "HBBL8s")
_BLF_HEADER_SIZE = _blf.OBJ_HEADER_BASE_STRUCT.size + _blf.OBJ_HEADER_V1_STRUCT.size
if (_BLF_CAN_OBJECT.size != _BLF_HEADER_SIZE + _blf.CAN_MSG_STRUCT.size
        or _blf.CAN_MSG_STRUCT.size % 4):
    raise ImportError("python-can's BLF object layout is not the one BusLogWriter packs")
# The same object as its fixed head (object header up to the timestamp: the same for
# every classic frame) and the tail of the per-frame fields, for ``log``
_BLF_CAN_HEAD = struct.pack("<4sHHLLLHH", b"LOBJ", _BLF_HEADER_SIZE, 1, _BLF_CAN_OBJECT.size,
                            _blf.CAN_MESSAGE, _blf.TIME_ONE_NANS, 0, 0)
_BLF_CAN_TAIL = struct.Struct("<QHBBL8s")
if len(_BLF_CAN_HEAD) + _BLF_CAN_TAIL.size != _BLF_CAN_OBJECT.size:
    raise ImportError("BusLogWriter's split of the BLF object does not add up")
# The same object as a numpy record (``log_burst``: a burst's objects in one array)
_BLF_CAN_RECORD = np.dtype({
    "names": ["signature", "header_size", "header_version", "object_size", "object_type",
              "flags", "client_index", "object_version", "timestamp", "channel",
              "frame_flags", "dlc", "arbitration_id", "data"],
    "formats": ["S4", "<u2", "<u2", "<u4", "<u4", "<u4", "<u2", "<u2", "<u8", "<u2", "u1",
                "u1", "<u4", ("u1", (8,))],
    "offsets": [0, 4, 6, 8, 12, 16, 20, 22, 24, 32, 34, 35, 36, 40],
    "itemsize": _BLF_CAN_OBJECT.size,
})
_BURST_TEMPLATES_MAX = 64  # distinct (IDs, DLCs) layouts kept by one writer


class BusLogWriter(can.BLFWriter):
    """python-can's BLF writer with a one-struct path for classic data and remote frames.

    Writes the same bytes as ``can.BLFWriter`` (tested byte for byte on random frames):
    the object header and the CAN_MESSAGE record of a frame are packed in one call instead
    of three, with the writer's own timestamp, buffer and container bookkeeping. Error and
    CAN FD frames, and frames with a channel set, take the base class's path.

    ``background=True`` compresses and writes each full 128 KiB container in one worker
    thread, in order (zlib releases the GIL, so the caller's loop goes on meanwhile);
    ``stop`` waits for it before the last container and the file header.
    """

    def __init__(self, file: Any, *args: Any, background: bool = False, **kwargs: Any) -> None:
        super().__init__(file, *args, **kwargs)
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="blf") if background else None
        self._pending: list[Future] = []
        self._burst_templates: dict[tuple, tuple[np.ndarray, ...]] = {}

    def _flush(self) -> None:
        if self._pool is None:
            super()._flush()
            return
        if self.file.closed:
            return
        buffer = b"".join(self._buffer)
        if not buffer:
            return
        chunk = buffer[: self.max_container_size]
        tail = buffer[self.max_container_size :]
        self._buffer = [tail]
        self._buffer_size = len(tail)
        self.uncompressed_size += (_blf.OBJ_HEADER_BASE_STRUCT.size
                                   + _blf.LOG_CONTAINER_STRUCT.size + len(chunk))
        running = []
        for f in self._pending:
            if f.done():
                f.result()  # a failed write raises here
            else:
                running.append(f)
        running.append(self._pool.submit(self._write_container, chunk))
        self._pending = running

    def _write_container(self, chunk: bytes) -> None:
        """One log container, as ``BLFWriter._flush`` writes it."""
        if self.compression_level:
            data = zlib.compress(chunk, self.compression_level)
            method = _blf.ZLIB_DEFLATE
        else:
            data, method = chunk, _blf.NO_COMPRESSION
        obj_size = _blf.OBJ_HEADER_BASE_STRUCT.size + _blf.LOG_CONTAINER_STRUCT.size + len(data)
        self.file.write(_blf.OBJ_HEADER_BASE_STRUCT.pack(
            b"LOBJ", _blf.OBJ_HEADER_BASE_STRUCT.size, 1, obj_size, _blf.LOG_CONTAINER))
        self.file.write(_blf.LOG_CONTAINER_STRUCT.pack(method, len(chunk)))
        self.file.write(data)
        self.file.write(b"\x00" * (obj_size % 4))

    def stop(self) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            try:
                for f in self._pending:
                    f.result()  # a failed write raises here
            except BaseException:
                pool.shutdown(wait=True)
                super(can.BLFWriter, self).stop()  # close the file; a log with a lost
                raise  # container gets no header
            pool.shutdown(wait=True)
        super().stop()

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_fd or msg.channel is not None:
            super().on_message_received(msg)
            return
        timestamp = msg.timestamp
        if self.start_timestamp is None:
            self.start_timestamp = int(timestamp * 1000) / 1000
        self.stop_timestamp = timestamp
        ns = int((timestamp - self.start_timestamp) * 1e9)
        arb_id = msg.arbitration_id | _blf.CAN_MSG_EXT if msg.is_extended_id \
            else msg.arbitration_id
        flags = _blf.REMOTE_FLAG if msg.is_remote_frame else 0
        if not msg.is_rx:
            flags |= _blf.DIR
        self._buffer.append(_BLF_CAN_OBJECT.pack(
            b"LOBJ", _BLF_HEADER_SIZE, 1, _BLF_CAN_OBJECT.size, _blf.CAN_MESSAGE,
            _blf.TIME_ONE_NANS, 0, 0, ns if ns > 0 else 0,
            self.channel, flags, msg.dlc, arb_id, bytes(msg.data)))
        self._buffer_size += _BLF_CAN_OBJECT.size
        self.object_count += 1
        if self._buffer_size >= self.max_container_size:
            self._flush()

    def log_burst(self, burst: FrameBurst) -> None:
        """Log a burst's frames in order: the bytes and bookkeeping of ``log`` of
        ``burst.messages()`` (tested equal), every object of the burst packed by a few
        array operations on a record template of its IDs and DLCs."""
        n = len(burst.ids)
        if not n:
            return
        key = (burst.ids, burst.dlcs)
        entry = self._burst_templates.get(key)
        if entry is None:
            entry = self._burst_template(burst.ids, burst.dlcs)
            if len(self._burst_templates) < _BURST_TEMPLATES_MAX:
                self._burst_templates[key] = entry
        records, stamps, data, mask = entry
        timestamp = burst.timestamp
        start = self.start_timestamp
        if start is None:
            start = self.start_timestamp = int(timestamp * 1000) / 1000
        self.stop_timestamp = timestamp
        ns = int((timestamp - start) * 1e9)
        stamps.fill(ns if ns > 0 else 0)
        np.bitwise_and(burst.data, mask, out=data)  # the bytes beyond a DLC are zero
        self._buffer.append(records.tobytes())
        self._buffer_size += n * _BLF_CAN_OBJECT.size
        self.object_count += n
        while self._buffer_size >= self.max_container_size and not self.file.closed:
            self._flush()  # each container the first max_container_size bytes, as in log

    def _burst_template(self, ids: tuple[int, ...], dlcs: tuple[int, ...]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The BLF objects of frames ``ids`` / ``dlcs`` on this writer's channel, all but
        timestamp and data filled; its timestamp and data fields; the mask of each
        frame's bytes."""
        n = len(ids)
        records = np.zeros(n, dtype=_BLF_CAN_RECORD)
        records["signature"] = b"LOBJ"
        records["header_size"] = _BLF_HEADER_SIZE
        records["header_version"] = 1
        records["object_size"] = _BLF_CAN_OBJECT.size
        records["object_type"] = _blf.CAN_MESSAGE
        records["flags"] = _blf.TIME_ONE_NANS
        records["channel"] = self.channel
        records["dlc"] = dlcs
        records["arbitration_id"] = ids
        mask = np.where(np.arange(8)[None, :] < np.asarray(dlcs)[:, None], 0xFF, 0
                        ).astype(np.uint8)
        return records, records["timestamp"], records["data"], mask

    def log_reference(self, msgs: list[can.Message]) -> None:
        """Log frames in order, one ``on_message_received`` each (``log``'s oracle)."""
        for msg in msgs:
            self.on_message_received(msg)

    def log(self, msgs: list[can.Message]) -> None:
        """Log frames in order (what one drain of the logger's bus returned).

        ``on_message_received``'s fast path unrolled into one loop over the frames (the
        same bytes and bookkeeping; tested equal to ``log_reference``).
        """
        head = _BLF_CAN_HEAD
        pack_tail = _BLF_CAN_TAIL.pack
        size = _BLF_CAN_OBJECT.size
        ext_flag = _blf.CAN_MSG_EXT
        remote_flag = _blf.REMOTE_FLAG
        dir_flag = _blf.DIR
        channel = self.channel
        limit = self.max_container_size
        buffer = self._buffer
        n_size = self._buffer_size
        n_objects = self.object_count
        start = self.start_timestamp
        stop = self.stop_timestamp
        try:
            for msg in msgs:
                if msg.is_error_frame or msg.is_fd or msg.channel is not None:
                    self._buffer_size, self.object_count = n_size, n_objects
                    self.start_timestamp, self.stop_timestamp = start, stop
                    self.on_message_received(msg)
                    buffer, n_size, n_objects = self._buffer, self._buffer_size, self.object_count
                    start, stop = self.start_timestamp, self.stop_timestamp
                    continue
                timestamp = msg.timestamp
                if start is None:
                    start = int(timestamp * 1000) / 1000
                stop = timestamp
                ns = int((timestamp - start) * 1e9)
                arb_id = msg.arbitration_id
                if msg.is_extended_id:
                    arb_id |= ext_flag
                flags = remote_flag if msg.is_remote_frame else 0
                if not msg.is_rx:
                    flags |= dir_flag
                buffer.append(head)
                buffer.append(pack_tail(ns if ns > 0 else 0, channel, flags, msg.dlc, arb_id,
                                        bytes(msg.data)))
                n_size += size
                n_objects += 1
                if n_size >= limit:
                    self._buffer_size, self.object_count = n_size, n_objects
                    self.start_timestamp, self.stop_timestamp = start, stop
                    self._flush()
                    buffer, n_size = self._buffer, self._buffer_size
        finally:
            self._buffer_size, self.object_count = n_size, n_objects
            self.start_timestamp, self.stop_timestamp = start, stop


@dataclass
class RunRecords:
    """Everything one run recorded, in the same shape from both run paths."""

    plant_rows: Sequence[dict] = field(default_factory=list)  # a list, or a RowTable
    ecu_rows: Sequence[dict] = field(default_factory=list)  # a list, or a CycleRows
    ecu: dict[str, Any] = field(default_factory=dict)  # the ECU side's summary
    plant: dict[str, Any] = field(default_factory=dict)  # the plant side's summary
    frames_logged: int = 0
    return_codes: dict[str, int | None] = field(default_factory=dict)
    killed: dict[str, float] = field(default_factory=dict)  # by a kill fault, at s
    terminated_by_launcher: list[str] = field(default_factory=list)
    foreign_sent: dict[str, int] = field(default_factory=dict)
    # how a run ended early: a process that died before it was ready ({"process", "rc",
    # "reason"}), a failure of the launcher itself, an interrupt (signal name)
    startup_failure: dict[str, Any] | None = None
    launcher_failure: str | None = None
    interrupted_by: str | None = None
    # lockstep only (wall clock): the loop's own time, and when its first cycle ran
    loop_wall_s: float | None = None
    first_cycle_unix_s: float | None = None

    @classmethod
    def from_realtime(cls, launcher: dict[str, Any], out: Path) -> RunRecords:
        """The launcher's record plus the rows and stats files the two processes wrote."""
        sides = {}
        for name in ("ecu", "plant"):
            path = out / f"{name}_stats.json"
            try:
                sides[name] = json.loads(path.read_text()) if path.exists() else {}
            except ValueError:  # cut short by a kill while it was written
                sides[name] = {}
        return cls(
            plant_rows=read_plant_rows(out),
            ecu_rows=read_ecu_rows(out),
            ecu=sides["ecu"],
            plant=sides["plant"],
            frames_logged=int(launcher.get("frames_logged", 0)),
            return_codes=dict(launcher.get("return_codes", {})),
            killed=dict(launcher.get("killed", {})),
            terminated_by_launcher=list(launcher.get("terminated_by_launcher", [])),
            foreign_sent=dict(launcher.get("foreign_sent", {})),
            startup_failure=launcher.get("startup_failure"),
            launcher_failure=launcher.get("launcher_failure"),
            interrupted_by=launcher.get("interrupted_by"),
        )

    def crashed(self) -> list[str]:
        """Processes that exited with an error and were not killed by a fault."""
        return [name for name, rc in self.return_codes.items()
                if rc not in (0, None) and name not in self.killed]


def read_plant_rows(out: Path) -> Sequence[dict]:
    """The plant process's truth rows: its row stream ``plant_rows.npy`` as a RowTable
    (every whole record), else JSON lines ``plant_rows.jsonl`` (an FMU plant, a run
    recorded before the stream), else none."""
    path = out / "plant_rows.npy"
    if path.exists():
        try:
            layout, values = rowstream.read(path)
        except (ValueError, SyntaxError):  # killed before its header was whole
            return []
        if layout != truth_row_layout():
            raise ValueError(f"{path}: not a truth row stream of this plant's layout")
        return RowTable.from_values(layout, values, bools=("failsafe",))
    return read_jsonl(out / "plant_rows.jsonl")


def read_ecu_rows(out: Path) -> Sequence[dict]:
    """The ECU process's cycle rows: its stream ``ecu_rows.npy`` (with its events file) as
    CycleRows, else JSON lines ``ecu_rows.jsonl`` (a run recorded before the stream)."""
    path = out / "ecu_rows.npy"
    if path.exists():
        try:
            rowstream.read_header(path)
        except (ValueError, SyntaxError):  # killed before its header was whole
            return []
        return CycleRows.from_stream(path)
    return read_jsonl(out / "ecu_rows.jsonl")


def read_jsonl(path: Path) -> list[dict]:
    """The records of a JSON-lines file; a last line cut short (its writer was killed
    mid-line) is left out."""
    if not path.exists():
        return []
    rows = []
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    for i, line in enumerate(lines):
        try:
            rows.append(json.loads(line))
        except ValueError:
            if i == len(lines) - 1:
                break
            raise
    return rows


@functools.cache
def _wheel_names(column: str) -> tuple[str, ...]:
    return tuple(f"{column}_{name}" for name in WHEEL_NAMES)


# the AFV vertex columns of each wheel, (fx, fy) per vertex in trace order
_AFV_NAMES = tuple(
    tuple((f"afv_{name}_{k}_fx", f"afv_{name}_{k}_fy") for k in range(AFV_VERTICES))
    for name in WHEEL_NAMES
)


def _wheels(row: dict, key: str, column: str, out: dict) -> None:
    values = row.get(key)
    if values is None:
        return
    if isinstance(values, np.ndarray):
        values = values.tolist()
    for name, v in zip(_wheel_names(column), values, strict=True):
        out[name] = float(v)


def build_trace(plant_rows: Sequence[dict], ecu_rows: Sequence[dict],
                period_s: float = 0.010) -> Trace:
    """One row per plant publication, with the ECU cycle that used it.

    Rows kept as columns (the lockstep engine's ``RowTable`` and ``CycleRows``) are
    joined column by column; dict rows row by row (``build_trace_reference``; the two
    give the same trace, tested).
    """
    if isinstance(plant_rows, RowTable) and len(plant_rows) and (
            not len(ecu_rows) or getattr(ecu_rows, "column", lambda _: None)("t_mono_s")
            is not None):
        return _build_trace_columns(plant_rows, ecu_rows, period_s)
    return build_trace_reference(plant_rows, ecu_rows, period_s)


def _build_trace_columns(plant: RowTable, ecu: Any, period_s: float) -> Trace:
    """``build_trace_reference`` over columns: every trace column as one array, in the
    order the row-by-row join would first meet it (row of first value, then its place
    in a row)."""
    n = len(plant)
    cols: dict[str, tuple[int, int, np.ndarray]] = {}  # name -> (first row, place, values)
    place = 0

    def add(name: str, values: np.ndarray, present: np.ndarray | None = None) -> None:
        nonlocal place
        place += 1
        if present is None:
            cols[name] = (0, place, values)
            return
        where = np.flatnonzero(present)
        if where.size:
            cols[name] = (int(where[0]), place, np.where(present, values, math.nan))

    t_mono = plant.column("t_mono_s")
    add("t_s", plant.column("t_s"))
    for key, col in _PLANT_SCALARS.items():
        add(col, plant.column(key))
    add("plant_failsafe", (plant.column("failsafe") != 0.0).astype(float))
    vx, vy = plant.column("vx").tolist(), plant.column("vy").tolist()
    add("sideslip_rad", np.array([math.atan2(b, max(a, 0.1)) for a, b in zip(vx, vy,
                                                                               strict=True)]))
    for key, col in _PLANT_WHEELS.items():
        values = plant.column(key)
        for w, name in enumerate(_wheel_names(col)):
            add(name, values[:, w])
    if len(ecu):
        ecu_times = ecu.column("t_mono_s")
        i = np.searchsorted(ecu_times, t_mono, side="left")
        j = np.minimum(i, ecu_times.size - 1)
        paired = (i < ecu_times.size) & (ecu_times[j] - t_mono < period_s)

        def take(name: str) -> np.ndarray:
            return ecu.column(name)[j]

        out = paired & (take("has_output") != 0.0)
        cmd = paired & (take("has_commands") != 0.0)
        add("mode", np.array([float(_MODES.get(m, math.nan)) for m in ecu.modes])[j], paired)
        for key, col in _ECU_SCALARS.items():
            add(col, take(key), paired if key == "step_us" else out)
        demand = take("demand")
        for k, col in enumerate(("demand_fx_n", "demand_fy_n", "demand_mz_nm")):
            add(col, demand[:, k], out)
        f = take("f_alloc")
        for k, name in enumerate(WHEEL_NAMES):
            add(f"fx_cmd_n_{name}", f[:, 2 * k], out)
            add(f"fy_cmd_n_{name}", f[:, 2 * k + 1], out)
        for key, col, present in (("fz_hat", "fz_hat_n", out), ("torque_cmd_nm", "torque_cmd_nm",
                                  cmd), ("steer_cmd_rad", "steer_cmd_rad", cmd)):
            values = take(key)
            for w, name in enumerate(_wheel_names(col)):
                add(name, values[:, w], present)
        vertices = take("polygon_vertices")
        poly = ecu.column("polygons")  # per cycle, indexed by j per column below
        for w, names in enumerate(_AFV_NAMES):
            for k, (fx_name, fy_name) in enumerate(names):
                has = out & (vertices > k)
                add(fx_name, _vertex(poly, j, vertices, w, k, 0), has)
                add(fy_name, _vertex(poly, j, vertices, w, k, 1), has)
        del poly
    order = sorted(cols, key=lambda c: cols[c][:2])
    trace = Trace.from_arrays({name: np.ascontiguousarray(cols.pop(name)[2], dtype=float)
                               for name in order})
    if len(trace) != n:
        raise ValueError(f"trace of {len(trace)} rows from {n} plant rows")
    return trace


def _vertex(poly: np.ndarray, rows: np.ndarray, vertices: np.ndarray, wheel: int, k: int,
            axis: int) -> np.ndarray:
    """Vertex k of one wheel's polygon (fx or fy) in cycle ``rows[i]`` for each trace row
    i: a cycle stores its polygons (4, K, 2) flat with its own K (``vertices``, per
    trace row)."""
    count = np.where(vertices > 0, vertices, 0.0).astype(np.int64)  # NaN: no polygon
    index = np.minimum((wheel * count + k) * 2 + axis, poly.shape[1] - 1)
    return poly[rows, index]


def build_trace_reference(plant_rows: Sequence[dict], ecu_rows: Sequence[dict],
                          period_s: float = 0.010) -> Trace:
    """One row per plant publication, with the ECU cycle that used it (row by row)."""
    trace = Trace()
    ecu_times = np.array([r["t_mono_s"] for r in ecu_rows]) if ecu_rows else np.zeros(0)
    for prow in plant_rows:
        row: dict[str, float] = {"t_s": float(prow["t_s"])}
        for key, col in _PLANT_SCALARS.items():
            if key in prow:
                row[col] = float(prow[key])
        row["plant_failsafe"] = float(bool(prow.get("failsafe", False)))
        row["sideslip_rad"] = math.atan2(row.get("vy_mps", 0.0), max(row.get("vx_mps", 0.0), 0.1))
        for key, col in _PLANT_WHEELS.items():
            _wheels(prow, key, col, row)
        if ecu_times.size:
            i = int(np.searchsorted(ecu_times, prow["t_mono_s"], side="left"))
            if i < ecu_times.size and ecu_times[i] - prow["t_mono_s"] < period_s:
                _ecu_columns(ecu_rows[i], row)
        trace.append(row)
    return trace


def _ecu_columns(erow: dict, row: dict) -> None:
    row["mode"] = float(_MODES.get(erow.get("mode", ""), math.nan))
    for key, col in _ECU_SCALARS.items():
        if key in erow and erow[key] is not None:
            row[col] = float(erow[key])
    demand = erow.get("demand")
    if demand is not None:
        row["demand_fx_n"], row["demand_fy_n"], row["demand_mz_nm"] = map(float, demand)
    f = erow.get("f_alloc")
    if f is not None:
        for k, name in enumerate(WHEEL_NAMES):
            row[f"fx_cmd_n_{name}"] = float(f[2 * k])
            row[f"fy_cmd_n_{name}"] = float(f[2 * k + 1])
    _wheels(erow, "fz_hat", "fz_hat_n", row)
    _wheels(erow, "torque_cmd_nm", "torque_cmd_nm", row)
    _wheels(erow, "steer_cmd_rad", "steer_cmd_rad", row)
    polygons = erow.get("polygons")
    if polygons is not None:
        for names, wheel in zip(_AFV_NAMES, polygons, strict=False):
            for (fx_name, fy_name), vertex in zip(names, wheel, strict=False):
                row[fx_name] = float(vertex[0])
                row[fy_name] = float(vertex[1])
