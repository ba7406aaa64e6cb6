"""Per-cycle records as a binary column stream: a ``.npy`` file of fixed-width float64 records.

Both processes of the real-time rig append one record per cycle (the ECU its cycle rows,
the plant its truth rows) and the rig reads them back as columns. The file is a plain NPY
(format 1.0) of a one-dimensional structured array whose fields are all ``<f8``: a scalar
column keeps its name (``t_mono_s``), a column of width ``w`` becomes ``w`` fields named
``name[0]`` .. ``name[w-1]``. So ``numpy.load(path)`` reads it in one call, and
``pandas.DataFrame(numpy.load(path))`` gives one column per field.

Appending: records are collected in a preallocated buffer and written with one ``write``
when ``flush_rows`` are due (``flush_due``, called by the process outside its deadline
window) or at ``close``; after each write the header's shape is rewritten in place (the
header is padded to a fixed size for that). A killed process leaves every record up to its
last write, plus perhaps part of one: ``numpy.load`` reads the records the header counts,
``read`` every whole record in the file (a cut-off last record is left out).

This module is the contract between the processes and the rig (numpy only, no codec).
"""

from __future__ import annotations

import ast
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

MAGIC = b"\x93NUMPY\x01\x00"
#: room in the header for the record count (digits), so it can be rewritten in place
_SHAPE_DIGITS = 20


def field_names(layout: Sequence[tuple[str, int]]) -> list[str]:
    """The stream's field names: ``name`` for a scalar (width 0), ``name[i]`` otherwise
    (so a column's own name must not hold a bracket; ValueError)."""
    names: list[str] = []
    for name, width in layout:
        if "[" in name or "]" in name or not name:
            raise ValueError(f"row stream column {name!r}: a name without brackets needed")
        if width:
            names.extend(f"{name}[{i}]" for i in range(width))
        else:
            names.append(name)
    return names


def layout_from_names(names: Sequence[str]) -> tuple[tuple[str, int], ...]:
    """The layout ``field_names`` was made from (widths from the ``[i]`` suffixes)."""
    layout: list[tuple[str, int]] = []
    for n in names:
        if n.endswith("]") and "[" in n:
            base, index = n[:-1].rsplit("[", 1)
            if layout and layout[-1][0] == base and int(index) == layout[-1][1]:
                layout[-1] = (base, layout[-1][1] + 1)
                continue
            if int(index) == 0:
                layout.append((base, 1))
                continue
        layout.append((n, 0))
    return tuple(layout)


def _header(descr: list[tuple[str, str]], rows: int, size: int | None = None) -> bytes:
    shape = f"({rows},)".ljust(_SHAPE_DIGITS + 3)
    text = "{'descr': " + repr(descr) + ", 'fortran_order': False, 'shape': " + shape + ", }"
    total = len(MAGIC) + 2 + len(text) + 1
    if size is None:
        size = -(-total // 64) * 64  # aligned, as numpy writes it
    pad = size - total
    if pad < 0 or size - len(MAGIC) - 2 > 0xFFFF:
        raise ValueError("row stream header does not fit")
    return MAGIC + (size - len(MAGIC) - 2).to_bytes(2, "little") + text.encode("latin1") + \
        b" " * pad + b"\n"


class RowStreamWriter:
    """Appends records of one layout to a row stream (see the module docstring).

    ``new_row()`` hands out the next record to fill (a float64 row of ``width``, NaN
    before it is filled); ``flush_due()`` writes the buffered records once ``flush_rows``
    have collected. The same ``layout``/``width``/``new_row`` as ``plant.core.RowTable``,
    so a writer can stand where a table is filled.
    """

    def __init__(self, path: Path, layout: Sequence[tuple[str, int]],
                 flush_rows: int = 50) -> None:
        self.layout = tuple(layout)
        self.names = field_names(self.layout)
        self.width = len(self.names)
        self._descr = [(n, "<f8") for n in self.names]
        self._head_size = len(_header(self._descr, 0))
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.write(self._fd, _header(self._descr, 0, self._head_size))
        self._buf = np.full((max(1, flush_rows), self.width), np.nan)
        self._pending = 0
        self._written = 0
        self.flush_rows = max(1, flush_rows)

    def __len__(self) -> int:
        return self._written + self._pending

    def new_row(self) -> np.ndarray:
        """The next record (NaN-filled); a full buffer is written first."""
        if self._pending == self._buf.shape[0]:
            self.flush()
        r = self._buf[self._pending]
        r.fill(np.nan)
        self._pending += 1
        return r

    def flush_due(self) -> bool:
        """Write the buffered records if ``flush_rows`` have collected; True if it wrote."""
        if self._pending >= self.flush_rows:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Write every buffered record, then the header's new record count."""
        if self._fd < 0 or not self._pending:
            return
        view = memoryview(self._buf[: self._pending].data).cast("B")
        while view:
            view = view[os.write(self._fd, view):]
        self._written += self._pending
        self._pending = 0
        os.pwrite(self._fd, _header(self._descr, self._written, self._head_size), 0)

    def close(self) -> None:
        if self._fd < 0:
            return
        try:
            self.flush()
        finally:
            os.close(self._fd)
            self._fd = -1


def read_header(path: Path) -> tuple[tuple[tuple[str, int], ...], int, int]:
    """(layout, header size, record count the header gives) of a row stream."""
    with open(path, "rb") as fh:
        head = fh.read(len(MAGIC) + 2)
        if len(head) < len(MAGIC) + 2 or head[:6] != MAGIC[:6] or head[6] != 1:
            raise ValueError(f"{path}: not a row stream (NPY 1.0)")
        size = int.from_bytes(head[-2:], "little")
        text = fh.read(size).decode("latin1")
    if len(text) < size:
        raise ValueError(f"{path}: header cut short")
    d = ast.literal_eval(text)
    descr = d["descr"]
    if d.get("fortran_order") or any(t != "<f8" for _, t in descr):
        raise ValueError(f"{path}: not a float64 row stream")
    return layout_from_names([n for n, _ in descr]), len(MAGIC) + 2 + size, int(d["shape"][0])


def read(path: Path) -> tuple[tuple[tuple[str, int], ...], np.ndarray]:
    """(layout, values): every whole record of the stream as an (n, width) float64 array;
    a last record cut short (its writer was killed mid-write) is left out."""
    layout, offset, _ = read_header(path)
    width = sum(max(w, 1) for _, w in layout)
    n = max(0, (path.stat().st_size - offset) // (8 * width)) if width else 0
    with open(path, "rb") as fh:
        fh.seek(offset)
        values = np.fromfile(fh, dtype="<f8", count=n * width)
    return layout, values.reshape(n, width)
