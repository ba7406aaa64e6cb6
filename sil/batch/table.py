"""The results table of many runs: one row per point, written as Parquet (pyarrow) and CSV.

Columns: ``point`` (index in the spec), ``status`` ("ok" or "failed"), ``error`` (the
last line of a failed point's traceback; the full one is in sweep.json), ``key``,
``cached``, ``wall_s``, ``host``, ``run_dir``, then every RunConfig field (``speed_kmh``,
``constraint``, ...; a tuple field as JSON text), then every summary metric flattened
(``max_lateral_error_m``, ``bus_check.ok``, ``ecu_step_ms.p99``, ...). A failed point
has its parameters and empty metrics.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sil.batch.schema import metric_row

LEAD_COLUMNS = ("point", "status", "error", "key", "cached", "wall_s", "host", "run_dir")


def row_of(point: int, record: Mapping[str, object]) -> dict[str, object]:
    """The table row of one point's engine record."""
    error = record.get("error")
    row: dict[str, object] = {
        "point": point, "status": "failed" if error else "ok",
        "error": str(error).strip().splitlines()[-1] if error else None,
        "key": record.get("key"), "cached": bool(record.get("cached")),
        "wall_s": record.get("wall_s"), "host": record.get("host"),
        "run_dir": None if error else record.get("run_dir"),
    }
    config = record.get("config")
    for name, value in (config if isinstance(config, Mapping) else {}).items():
        row[name] = json.dumps(list(value)) if isinstance(value, list | tuple) else value
    if not error and record.get("summary"):
        for name, value in metric_row(record["summary"]).items():  # type: ignore[arg-type]
            # a parameter left at its default (None) and reported by the run under the same
            # name (``duration_s``: the simulated time) takes the run's value
            if row.get(name) is None:
                row[name] = value
    return row


def _column(values: list[Any]):
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.bool_())
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.array(values, type=pa.int64())
    if present and all(isinstance(v, int | float) and not isinstance(v, bool)
                       for v in present):
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    if not present:
        return pa.array(values, type=pa.null())
    return pa.array([None if v is None else str(v) for v in values], type=pa.string())


def to_arrow(rows: Sequence[Mapping[str, object]]):
    """A pyarrow Table of the rows (union of their columns, lead columns first)."""
    import pyarrow as pa

    names: list[str] = list(LEAD_COLUMNS)
    for row in rows:
        names += [k for k in row if k not in names]
    return pa.table({n: _column([row.get(n) for row in rows]) for n in names})


def write(rows: Sequence[Mapping[str, object]], out: Path, stem: str = "points") -> list[Path]:
    """``out/<stem>.parquet`` and ``out/<stem>.csv``; returns both paths."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = to_arrow(rows)
    parquet, csv = out / f"{stem}.parquet", out / f"{stem}.csv"
    pq.write_table(table, parquet)
    null_cols = [i for i, f in enumerate(table.schema) if str(f.type) == "null"]
    for i in reversed(null_cols):  # CSV cannot write the null type: empty strings instead
        import pyarrow as pa

        table = table.set_column(i, table.schema[i].name,
                                 pa.array([None] * table.num_rows, type=pa.string()))
    pacsv.write_csv(table, csv)
    return [parquet, csv]


def read(path: Path) -> list[dict[str, object]]:
    """Rows of a table written by :func:`write` (Parquet)."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()
