"""One ECU cycle as a float64 record: the numbers of ``ecu.node.cycle_row`` in a fixed layout.

The lockstep engine keeps these records in memory (``sil.rig.rows.CycleRows``), the
real-time ECU appends them to its row stream (``CycleStream``, a ``dbc.rowstream`` file):
one fill, no dict or JSON a cycle. A field a cycle lacks is NaN; ``has_output`` and
``has_commands`` say which groups were there, ``polygon_vertices`` is K of the cycle's
(4, K, 2) constraint polygons (-1: none). The text fields of a row (mode, fallback,
sensor faults, errors) are kept apart: the mode as a code (``MODE_CODES``), the other
three as change events in a JSON-lines side file (they change a few times a run).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from dbc.rowstream import RowStreamWriter
from ecu.modes import Mode
from ecu.node import CycleResult, cycle_row

MAX_POLYGON_VERTICES = 24  # per wheel; polygons with more do not fit the record

CYCLE_LAYOUT: tuple[tuple[str, int], ...] = (
    ("t_mono_s", 0), ("t_sent_s", 0), ("overrun", 0), ("step_us", 0), ("blocked", 0),
    ("has_output", 0), ("demand", 3), ("achieved", 3), ("f_alloc", 8), ("fz_hat", 4),
    ("solver_status", 0), ("solver_iterations", 0), ("lateral_error_m", 0),
    ("heading_error_rad", 0), ("ref_yaw_rate_rad_s", 0), ("s_m", 0),
    ("steer_target_rad", 4), ("slip_angle_cmd_rad", 4), ("polygon_vertices", 0),
    ("polygons", 4 * MAX_POLYGON_VERTICES * 2), ("has_commands", 0), ("torque_cmd_nm", 4),
    ("steer_cmd_rad", 4),
)
#: the mode column's codes (the record is all floats)
MODE_CODES: dict[str, int] = {m.value: k for k, m in enumerate(Mode)}
#: what the real-time ECU adds to each cycle's record (NaN: no injected delay)
REALTIME_FIELDS: tuple[tuple[str, int], ...] = (
    ("mode", 0), ("rx_to_compute_ms", 0), ("complete_burst", 0), ("injected_delay_ms", 0),
    ("injected_at_s", 0),
)
REALTIME_LAYOUT = CYCLE_LAYOUT + REALTIME_FIELDS


def _offsets(layout: tuple[tuple[str, int], ...]) -> dict[str, int]:
    at, i = {}, 0
    for name, width in layout:
        at[name] = i
        i += max(width, 1)
    return at


AT = _offsets(REALTIME_LAYOUT)  # CYCLE_LAYOUT's offsets are the same (it is the prefix)


def fill(r: np.ndarray, result: CycleResult, t_release_s: float, t_sent_s: float,
         overran: bool) -> tuple[bool, bool, bool] | None:
    """Fill a NaN row of ``CYCLE_LAYOUT`` from one cycle; its kind (output, polygons,
    commands), or None when the cycle does not fit the layout (polygons too large)."""
    at = AT
    r[at["t_mono_s"]] = t_release_s
    r[at["t_sent_s"]] = t_sent_s
    r[at["overrun"]] = overran
    r[at["step_us"]] = result.step_us
    r[at["blocked"]] = result.blocked
    out = result.output
    fits = True
    has_poly = False
    if out is not None:
        d = out.diagnostics
        r[at["has_output"]] = 1.0
        i = at["demand"]
        r[i : i + 3] = d.demand
        r[i + 3 : i + 6] = d.achieved
        r[i + 6 : i + 14] = d.f_alloc
        r[i + 14 : i + 18] = d.fz_hat
        i = at["solver_status"]
        r[i] = d.solver_status
        r[i + 1] = d.solver_iterations
        r[i + 2] = d.e_y_m
        r[i + 3] = d.e_phi_rad
        r[i + 4] = d.yaw_rate_ref_rad_s
        r[i + 5] = d.s_m
        r[i + 6 : i + 10] = d.steer_target_rad
        r[i + 10 : i + 14] = d.slip_angle_rad
        if d.polygons is not None:
            poly = np.asarray(d.polygons)
            k = poly.shape[1] if poly.ndim == 3 else -1
            if poly.shape != (4, k, 2) or k > MAX_POLYGON_VERTICES:
                fits = False
            else:
                has_poly = True
                r[at["polygon_vertices"]] = k
                i = at["polygons"]
                r[i : i + 8 * k] = poly.reshape(-1)
        if not has_poly:
            r[at["polygon_vertices"]] = -1.0
    else:
        r[at["has_output"]] = 0.0
    cmd = result.commands
    if cmd is not None:
        r[at["has_commands"]] = 1.0
        i = at["torque_cmd_nm"]
        r[i : i + 4] = cmd.torque_nm
        r[i + 4 : i + 8] = cmd.steer_rad
    else:
        r[at["has_commands"]] = 0.0
    return (out is not None, has_poly, cmd is not None) if fits else None


def text_fields(result: CycleResult) -> tuple[str, tuple, tuple] | None:
    """(fallback, sensor faults, errors) of a cycle with output, else None."""
    out = result.output
    if out is None:
        return None
    d = out.diagnostics
    return d.fallback, tuple(d.sensor_faults), tuple(d.errors)


class CycleStream:
    """The real-time ECU's cycle records: ``<path>`` (a row stream of ``REALTIME_LAYOUT``)
    and ``<path stem>.events.jsonl`` beside it. An event line ``{"cycle": i, "fallback",
    "sensor_faults", "errors"}`` (or ``null`` for a cycle without output) holds from cycle
    i until the next event; a cycle that does not fit the record gets a line
    ``{"cycle": i, "row": cycle_row(...)}`` with its whole row."""

    def __init__(self, path: Path, flush_rows: int = 50) -> None:
        self.path = path
        self.events_path = events_path(path)
        self._rows = RowStreamWriter(path, REALTIME_LAYOUT, flush_rows=flush_rows)
        self._events = open(self.events_path, "w")  # noqa: SIM115
        self._last: object = ()  # no event yet
        self._n = 0

    def append(self, result: CycleResult, t_release_s: float, t_sent_s: float,
               overran: bool, rx_to_compute_ms: float, complete_burst: bool,
               injected_delay_ms: float = math.nan, injected_at_s: float = math.nan) -> None:
        r = self._rows.new_row()
        try:
            kind = fill(r, result, t_release_s, t_sent_s, overran)
        except (TypeError, ValueError):  # a value that is no number
            kind = None
        at = AT
        r[at["mode"]] = MODE_CODES[result.mode.value]
        r[at["rx_to_compute_ms"]] = rx_to_compute_ms
        r[at["complete_burst"]] = complete_burst
        r[at["injected_delay_ms"]] = injected_delay_ms
        r[at["injected_at_s"]] = injected_at_s
        text = text_fields(result)
        if text != self._last:
            self._last = text
            event = None if text is None else {
                "fallback": text[0], "sensor_faults": list(text[1]), "errors": list(text[2])}
            self._events.write(json.dumps({"cycle": self._n, "text": event}) + "\n")
        if kind is None:
            self._events.write(json.dumps(
                {"cycle": self._n, "row": cycle_row(result, t_release_s, t_sent_s, overran)})
                + "\n")
        self._n += 1

    def flush_due(self) -> None:
        """Write what has collected (outside the deadline window)."""
        if self._rows.flush_due():
            self._events.flush()

    def close(self) -> None:
        self._rows.close()
        self._events.close()


def events_path(path: Path) -> Path:
    return path.with_name(path.name.removesuffix(".npy") + ".events.jsonl")
