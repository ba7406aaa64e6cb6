"""The codec's frame specs kept on disk, so a process starts without importing or parsing the DBC.

Resolving ``vehicle.dbc`` into ``FrameSpec`` tuples needs cantools (its import and the parse
cost about 60 ms of every start). The resolved specs are plain data, so they are pickled
once under ``$SIL_CACHE_DIR/dbc`` (default ``~/.cache/fourwis-sil/dbc``), keyed by a SHA-256
of the files the specs are made from (``dbc.spec.spec_sources``: the DBC, ``dbc/spec.py``,
``dbc/e2e.py``) and cantools' DBC parser, so a change to any of them resolves afresh. An
entry is written to a temporary file and renamed into place, carries a SHA-256 of its
payload (a truncated or corrupt entry is ignored and rewritten), and the other entries of
the folder are deleted on write (one DBC, one entry). ``$SIL_CACHE_MAX_MB`` set to 0 turns
the disk cache off, as for the maneuver cache. An unreadable or unwritable cache only
costs the parse.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import pickle
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

DIR_ENV = "SIL_CACHE_DIR"
MAX_MB_ENV = "SIL_CACHE_MAX_MB"
MAGIC = b"FWSD1\n"
_DIGEST_LEN = 32


def cache_dir() -> Path:
    base = os.environ.get(DIR_ENV)
    root = Path(base) if base else Path.home() / ".cache" / "fourwis-sil"
    return root / "dbc"


def enabled() -> bool:
    """False when ``$SIL_CACHE_MAX_MB`` is 0 (no disk caches); a malformed value is the
    maneuver cache's error to report, here it leaves the cache on."""
    text = os.environ.get(MAX_MB_ENV, "").strip()
    try:
        return not text or float(text) > 0.0
    except ValueError:
        return True


def _parser_sources() -> list[Path]:
    spec = importlib.util.find_spec("cantools")
    if spec is None or spec.origin is None:
        return []
    root = Path(spec.origin).parent
    return [root / "version.py", root / "database" / "can" / "formats" / "dbc.py"]


def key(sources: list[Path]) -> str:
    """SHA-256 over the given files (``dbc.spec.spec_sources``) and cantools' DBC parser."""
    h = hashlib.sha256()
    for path in [*sources, *_parser_sources()]:
        h.update(path.name.encode())
        try:
            h.update(path.read_bytes())
        except OSError:
            h.update(b"<missing>")
    return h.hexdigest()[:32]


def load(path: Path) -> Any | None:
    """The cached payload, or None if missing, truncated or corrupt."""
    try:
        blob = path.read_bytes()
    except OSError:
        return None
    head = len(MAGIC) + _DIGEST_LEN
    if len(blob) < head or not blob.startswith(MAGIC):
        return None
    payload = blob[head:]
    if hashlib.sha256(payload).digest() != blob[len(MAGIC):head]:
        return None
    try:
        return pickle.loads(payload)
    except Exception:  # an entry pickled by other code under the same key: rebuild
        return None


def store(path: Path, value: Any) -> None:
    """Write ``value`` atomically and delete the folder's other entries; errors are ignored."""
    payload = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    blob = MAGIC + hashlib.sha256(payload).digest() + payload
    with contextlib.suppress(OSError):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".pickle")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(blob)
            os.replace(tmp, path)
        finally:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        for other in path.parent.glob("specs-*.pickle"):
            if other != path:
                with contextlib.suppress(OSError):
                    other.unlink()


def cached(sources: list[Path], build: Callable[[], Any]) -> Any:
    """``build()``'s result, from the disk cache when an entry for ``sources`` is there."""
    if not enabled():
        return build()
    path = cache_dir() / f"specs-{key(sources)}.pickle"
    value = load(path)
    if value is None:
        value = build()
        store(path, value)
    return value
