"""The codec's frame specs kept on disk, so a process starts without importing or parsing the DBC.

Resolving ``vehicle.dbc`` into ``FrameSpec`` tuples needs cantools (its import and the parse
cost about 60 ms of every start). The resolved specs are plain data, so they are pickled
once under ``$SIL_CACHE_DIR/dbc`` (default ``~/.cache/fourwis-sil/dbc``), keyed by a SHA-256
of the files the specs are made from (``dbc.spec.spec_sources``: the DBC, ``dbc/spec.py``,
``dbc/e2e.py``) and cantools' DBC parser, so a change to any of them resolves afresh. An
entry is written to a temporary file and renamed into place and carries a SHA-256 of its
payload (``dbc.disk_cache``: a truncated or corrupt entry is ignored and rewritten); the
other entries of the folder are deleted on write (one DBC, one entry).
``$SIL_CACHE_MAX_MB`` set to 0 turns the disk cache off, as for the maneuver cache. An
unreadable or unwritable cache only costs the parse.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dbc import disk_cache
from dbc.disk_cache import DIR_ENV, MAX_MB_ENV

__all__ = ["DIR_ENV", "MAGIC", "MAX_MB_ENV", "cache_dir", "cached", "enabled", "key", "load",
           "store"]

MAGIC = b"FWSD1\n"


def cache_dir() -> Path:
    return disk_cache.cache_root() / "dbc"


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
    disk_cache.hash_files(h, [*sources, *_parser_sources()])
    return h.hexdigest()[:32]


def load(path: Path) -> Any | None:
    """The cached payload, or None if missing, truncated or corrupt."""
    try:
        blob = path.read_bytes()
    except OSError:
        return None
    return disk_cache.decode(blob, MAGIC)


def store(path: Path, value: Any) -> None:
    """Write ``value`` atomically and delete the folder's other entries; errors are ignored."""
    with contextlib.suppress(OSError):
        disk_cache.write_atomic(path, disk_cache.encode(value, MAGIC))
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
