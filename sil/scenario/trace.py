"""The per-10-ms trace of a run: plant truth and ECU internals, one row per cycle.

A :class:`Trace` is a table of equal-length float columns. Rows are appended
as dicts; a key seen for the first time becomes a new column, back-filled with
NaN, and a key missing from a row is NaN in that row. Columns come back as
float64 numpy arrays (``trace["t_s"]``). Integer-valued columns (``mode``,
``solver_status``, ...) are stored as floats and are exact up to 2**53.

Standard columns (SI units; wheel order FL, FR, RL, RR; ISO 8855 frame):

======================  =====================================================
``t_s``                 run time of the row (ECU cycle x 10 ms)
``x_m, y_m``            CG position in the ground frame
``yaw_rad``             heading (yaw angle), CCW positive
``vx_mps, vy_mps``      CG velocity in the vehicle frame
``yaw_rate_rad_s``      yaw rate
``ax_mps2, ay_mps2``    CG acceleration in the vehicle frame
``roll_rad, pitch_rad`` body roll and pitch
``sideslip_rad``        CG sideslip angle atan2(vy, vx)
``ref_yaw_rate_rad_s``  the ECU's reference yaw rate
``lateral_error_m``     the ECU's lateral error (left of path positive)
``heading_error_rad``   the ECU's heading error
``demand_fx_n``         motion-controller demand: total Fx, Fy, Mz
``demand_fy_n``
``demand_mz_nm``
``mode``                ECU mode (dbc.types.EcuMode as a number)
``solver_status``       allocation solver status code
``solver_iterations``   allocation solver iteration count
``ecu_step_us``         wall-clock duration of Controller.step
``plant_failsafe``      1 while the plant's actuators are in the command-timeout fail-safe
======================  =====================================================

Per wheel ``w`` in FL FR RL RR:
``fz_true_n_w, fz_hat_n_w`` (true and estimated vertical load),
``fx_true_n_w, fy_true_n_w`` (true tire forces, wheel frame),
``fx_cmd_n_w, fy_cmd_n_w`` (allocated tire forces, wheel frame),
``torque_cmd_nm_w, torque_true_nm_w``, ``steer_cmd_rad_w, steer_true_rad_w``
(road-wheel angle; true includes bump steer), ``slip_ratio_w``,
``slip_angle_rad_w``; the plant's internal states ``slip_ratio_tire_w``,
``slip_angle_tire_rad_w`` (transient slips the tire sees), ``wheel_speed_rad_s_w``,
``steer_actuator_rad_w`` (without bump steer), ``motor_torque_nm_w``,
``brake_torque_nm_w`` and the commands its actuators hold, ``plant_torque_demand_nm_w``,
``plant_steer_demand_rad_w``; and the constraint polygon of the ECU's allocation
``afv_w_k_fx, afv_w_k_fy`` for vertices k = 0..23 in newtons (every vertex of the AFV
hull, padded by repeating the last one; the box's 4 or the octagon's 8 vertices; NaN
when the constraint set has no polygon, and beyond a polygon's vertex count).

CSV format: one header line with the column names, then one line per row;
floats written with ``repr`` (shortest exact form), so a CSV round trip is
bit-exact; NaN is written ``nan``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

import numpy as np
import orjson

WHEEL_NAMES: tuple[str, str, str, str] = ("FL", "FR", "RL", "RR")
AFV_VERTICES = 24  # the AFV's K = 24 hull points (ecu.allocation.afv.N_POINTS)

SCALAR_COLUMNS: tuple[str, ...] = (
    "t_s",
    "x_m",
    "y_m",
    "yaw_rad",
    "vx_mps",
    "vy_mps",
    "yaw_rate_rad_s",
    "ax_mps2",
    "ay_mps2",
    "roll_rad",
    "pitch_rad",
    "sideslip_rad",
    "ref_yaw_rate_rad_s",
    "lateral_error_m",
    "heading_error_rad",
    "demand_fx_n",
    "demand_fy_n",
    "demand_mz_nm",
    "mode",
    "solver_status",
    "solver_iterations",
    "ecu_step_us",
)

WHEEL_QUANTITIES: tuple[str, ...] = (
    "fz_true_n",
    "fz_hat_n",
    "fx_true_n",
    "fy_true_n",
    "fx_cmd_n",
    "fy_cmd_n",
    "torque_cmd_nm",
    "torque_true_nm",
    "steer_cmd_rad",
    "steer_true_rad",
    "slip_ratio",
    "slip_angle_rad",
)


def wheel_columns(quantity: str) -> list[str]:
    """Column names of a per-wheel quantity, e.g. ``fz_true_n`` -> ``fz_true_n_FL`` ..."""
    return [f"{quantity}_{w}" for w in WHEEL_NAMES]


def afv_columns(wheel: str) -> tuple[list[str], list[str]]:
    """The (fx, fy) column names of one wheel's AFV polygon vertices, k = 0..23."""
    fx = [f"afv_{wheel}_{k}_fx" for k in range(AFV_VERTICES)]
    fy = [f"afv_{wheel}_{k}_fy" for k in range(AFV_VERTICES)]
    return fx, fy


STANDARD_COLUMNS: tuple[str, ...] = SCALAR_COLUMNS + tuple(
    col for q in WHEEL_QUANTITIES for col in wheel_columns(q)
)


class Trace:
    """A growable table of float columns, one row per control period.

    Columns are float64 arrays grown by doubling (8 bytes a value, not a Python float
    each), so a 10 min run's trace stays a compact table.
    """

    def __init__(self, columns: Iterable[str] = ()) -> None:
        self._data: dict[str, np.ndarray] = {}  # each of length _cap; rows [:_n] are set
        self._n = 0
        self._cap = 0
        self._cache: dict[str, np.ndarray] = {}
        for name in columns:
            self._add_column(name)

    def _add_column(self, name: str) -> None:
        if name not in self._data:
            self._data[name] = np.full(self._cap, math.nan)

    def _grow(self) -> None:
        cap = max(64, 2 * self._cap)
        for name, col in self._data.items():
            new = np.full(cap, math.nan)
            new[: self._n] = col[: self._n]
            self._data[name] = new
        self._cap = cap

    def append(self, row: Mapping[str, float]) -> None:
        """Add one row; unknown keys become new NaN-back-filled columns."""
        for name in row:
            self._add_column(name)
        if self._n == self._cap:
            self._grow()
        n = self._n
        for name, col in self._data.items():
            value = row.get(name, math.nan)
            col[n] = float(value) if value is not None else math.nan
        self._n += 1
        self._cache.clear()

    @classmethod
    def from_columns(cls, columns: Mapping[str, Iterable[float]]) -> Trace:
        """Build a trace from equal-length columns."""
        trace = cls()
        lengths = set()
        for name, values in columns.items():
            trace._data[name] = np.array(np.asarray(values, dtype=float).ravel(), dtype=float)
            lengths.add(len(trace._data[name]))
        if len(lengths) > 1:
            raise ValueError(f"columns have different lengths: {sorted(lengths)}")
        trace._n = trace._cap = lengths.pop() if lengths else 0
        return trace

    @classmethod
    def from_arrays(cls, columns: Mapping[str, np.ndarray]) -> Trace:
        """A trace that takes equal-length 1-D float64 arrays as its columns, without
        copying them (the caller hands them over and no longer writes to them)."""
        trace = cls()
        lengths = set()
        for name, values in columns.items():
            if values.ndim != 1 or values.dtype != np.float64:
                raise ValueError(f"column {name!r} is not a 1-D float64 array")
            trace._data[name] = values
            lengths.add(values.size)
        if len(lengths) > 1:
            raise ValueError(f"columns have different lengths: {sorted(lengths)}")
        trace._n = trace._cap = lengths.pop() if lengths else 0
        return trace

    def __len__(self) -> int:
        return self._n

    def __contains__(self, name: object) -> bool:
        return name in self._data

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    @property
    def columns(self) -> list[str]:
        """Column names in insertion order."""
        return list(self._data)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._data:
            raise KeyError(f"trace has no column {name!r}")
        arr = self._cache.get(name)
        if arr is None:
            arr = self._data[name][: self._n].view()  # rows once set never change
            arr.setflags(write=False)
            self._cache[name] = arr
        return arr

    def get(self, name: str, default: np.ndarray | None = None) -> np.ndarray | None:
        """A column, or ``default`` when absent."""
        return self[name] if name in self._data else default

    def has_data(self, name: str) -> bool:
        """True when the column exists and holds at least one finite value."""
        return name in self._data and bool(np.any(np.isfinite(self[name])))

    def wheels(self, quantity: str) -> np.ndarray:
        """A per-wheel quantity stacked as an (N, 4) array in FL, FR, RL, RR order."""
        return np.column_stack([self[c] for c in wheel_columns(quantity)])

    def afv_polygons(self) -> np.ndarray:
        """AFV polygons as an (N, 4, 24, 2) array of (fx, fy) vertices; NaN where absent."""
        out = np.full((self._n, 4, AFV_VERTICES, 2), math.nan)
        for i, w in enumerate(WHEEL_NAMES):
            fx_cols, fy_cols = afv_columns(w)
            for k in range(AFV_VERTICES):
                if fx_cols[k] in self._data:
                    out[:, i, k, 0] = self[fx_cols[k]]
                if fy_cols[k] in self._data:
                    out[:, i, k, 1] = self[fy_cols[k]]
        return out

    def to_dict(self) -> dict[str, np.ndarray]:
        """All columns as numpy arrays (copies)."""
        return {name: np.array(self[name]) for name in self._data}

    def to_csv(self, path: str | Path) -> None:
        """Write the documented CSV format (bit-exact floats): the bytes of
        :meth:`to_csv_reference`, written a block of rows at a time.

        Floats in [1e-4, 1e16) and zeros are formatted in C by ``orjson`` (shortest
        round-trip digits in positional notation, which is what ``repr`` writes there);
        every other value (NaN, infinities, tiny and huge magnitudes, which ``repr``
        writes in its own exponent format) goes through ``repr`` itself.
        """
        names = list(self._data)
        if not names:
            self.to_csv_reference(path)
            return
        header = io.StringIO(newline="")
        csv.writer(header).writerow(names)
        with Path(path).open("wb") as fh:
            fh.write(header.getvalue().encode())
            for a in range(0, self._n, _CSV_BLOCK_ROWS):
                b = min(a + _CSV_BLOCK_ROWS, self._n)
                block = np.empty((b - a, len(names)))
                for j, n in enumerate(names):
                    block[:, j] = self._data[n][a:b]
                fh.write(_csv_rows(block))

    def to_csv_reference(self, path: str | Path) -> None:
        """The CSV writer :meth:`to_csv` is tested byte-identical to: ``repr`` per value."""
        names = list(self._data)
        with Path(path).open("w", newline="") as fh:
            csv.writer(fh).writerow(names)
            # the rows as csv.writer writes floats (never quoted, CRLF), joined directly:
            # the writer's call per row costs a third of the time; in blocks of rows, so
            # a long trace never has all its values as Python floats at once
            if not names:
                fh.write("\r\n" * self._n)
            step = 2048
            for a in range(0, self._n if names else 0, step):
                cols = [self._data[n][a : min(a + step, self._n)].tolist() for n in names]
                fh.write("".join(",".join(map(repr, row)) + "\r\n"
                                 for row in zip(*cols, strict=True)))

    @classmethod
    def from_csv(cls, path: str | Path) -> Trace:
        """Read a trace written by :meth:`to_csv`."""
        with Path(path).open(newline="") as fh:
            reader = csv.reader(fh)
            try:
                names = next(reader)
            except StopIteration as exc:
                raise ValueError(f"{path}: empty trace file") from exc
            rows = [[float(v) for v in row] for row in reader if row]
        for i, row in enumerate(rows):
            if len(row) != len(names):
                raise ValueError(
                    f"{path}: row {i + 1} has {len(row)} fields, expected {len(names)}"
                )
        trace = cls(names)
        table = np.array(rows, dtype=float).reshape(len(rows), len(names))
        for j, name in enumerate(names):
            trace._data[name] = table[:, j].copy()
        trace._n = trace._cap = len(rows)
        return trace


_CSV_BLOCK_ROWS = 2048
# stands in for the values repr must format; a tiny magnitude, so orjson writes it in
# exponent form, which no value in the positional range ever takes
_CSV_SENTINEL = -1.2345678901234567e-300
_CSV_SENTINEL_TOKEN = orjson.dumps(_CSV_SENTINEL)


def _csv_rows(block: np.ndarray) -> bytes:
    """CSV lines (CRLF) of a (rows, columns) float64 block, each value as ``repr`` writes it."""
    mag = np.abs(block)
    with np.errstate(invalid="ignore"):
        positional = ((mag >= 1e-4) & (mag < 1e16)) | (block == 0.0)
    special = ~positional  # NaN compares false: special
    work = np.where(special, _CSV_SENTINEL, block)
    body = orjson.dumps(work, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]
    body = body.replace(b"],[", b"\r\n") + b"\r\n"
    if not special.any():
        return body
    pieces = body.split(_CSV_SENTINEL_TOKEN)
    tokens = [repr(v).encode() for v in block[special].tolist()]  # row-major order
    out = [pieces[0]]
    for tok, piece in zip(tokens, pieces[1:], strict=True):
        out.append(tok)
        out.append(piece)
    return b"".join(out)
