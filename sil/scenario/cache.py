"""Maneuvers built once and kept on disk, keyed by their parameters and the code that builds them.

Building a gated maneuver checks the reference's body footprint against every cone gate
(about 0.4 s for the DLC), which a run would otherwise pay at every start. The key hashes
the builder's name and keyword arguments with the source of ``sil/scenario`` and
``ecu/reference.py``, so a change to either rebuilds.

The cache folder is ``$SIL_CACHE_DIR/maneuvers`` (default ``~/.cache/fourwis-sil/maneuvers``).
It is bounded: ``$SIL_CACHE_MAX_MB`` (default 64 MB; 0 turns the disk cache off) is the
total size of the entries kept. Every read touches its entry's modification time, and
after every write the entries are kept newest-first up to the bound, the rest deleted
(least recently used first). Several processes may use one folder at once: an entry is
written to a temporary file and renamed into place (readers see a whole entry or none),
and pruning skips entries that vanish under it. Each entry carries a SHA-256 of its
payload, so a truncated or corrupt entry is detected, deleted and rebuilt (the entry
format and the atomic write are ``dbc.disk_cache``'s, shared with the codec's cache). An unreadable
or unwritable cache only costs the build.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import time
from pathlib import Path
from typing import Any

from dbc import disk_cache
from dbc.disk_cache import DIR_ENV, MAX_MB_ENV
from dbc.validate import InputError
from sil.scenario import maneuvers
from sil.scenario.maneuvers import Maneuver

_ROOT = Path(__file__).resolve().parents[2]
_CODE = (*sorted((_ROOT / "sil" / "scenario").glob("*.py")), _ROOT / "ecu" / "reference.py")

__all__ = ["DEFAULT_MAX_MB", "DIR_ENV", "MAGIC", "MAX_MB_ENV", "STALE_TMP_S", "build",
           "cache_dir", "code_hash", "decode", "encode", "entry_path", "key", "load",
           "max_bytes", "prune", "store"]

DEFAULT_MAX_MB = 64.0
#: an entry file: this magic, the SHA-256 of the payload (32 bytes), the pickled Maneuver
MAGIC = b"FWSM1\n"
#: a temporary file older than this is a writer's leftover (killed between write and rename)
STALE_TMP_S = 600.0


def cache_dir() -> Path:
    return disk_cache.cache_root() / "maneuvers"


def max_bytes() -> int:
    """The size bound from ``$SIL_CACHE_MAX_MB`` (MB = 10^6 bytes); InputError if malformed."""
    text = os.environ.get(MAX_MB_ENV, "").strip()
    if not text:
        return int(DEFAULT_MAX_MB * 1e6)
    try:
        mb = float(text)
    except ValueError:
        mb = float("nan")
    if not (mb >= 0.0 and mb != float("inf")):
        raise InputError(f"{MAX_MB_ENV}: expected a size in MB >= 0 (0: no disk cache), "
                         f"got {text!r}")
    return int(mb * 1e6)


@functools.cache
def code_hash() -> str:
    """Hash of the source that determines a built maneuver."""
    h = hashlib.sha256()
    disk_cache.hash_files(h, _CODE)
    return h.hexdigest()[:16]


def key(name: str, **kwargs: float | int | str) -> str:
    blob = json.dumps({"name": name, "kwargs": kwargs, "code": code_hash()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def entry_path(name: str, **kwargs: float | int | str) -> Path:
    return cache_dir() / f"{name}-{key(name, **kwargs)}.pickle"


def encode(man: Maneuver) -> bytes:
    return disk_cache.encode(man, MAGIC)


def decode(blob: bytes) -> Maneuver | None:
    """The Maneuver in an entry, or None when the entry is truncated, corrupt or foreign."""
    man = disk_cache.decode(blob, MAGIC)
    return man if isinstance(man, Maneuver) else None


def load(path: Path) -> Maneuver | None:
    """The entry at ``path`` (touched as just used), or None; a bad entry is deleted."""
    try:
        blob = path.read_bytes()
    except OSError:
        return None
    man = decode(blob)
    if man is None:
        _unlink(path)
        return None
    with contextlib.suppress(OSError):  # the mtime is the LRU order; read-only is fine
        os.utime(path)
    return man


def store(path: Path, man: Maneuver, limit: int) -> None:
    """Write ``man`` at ``path`` atomically, then prune the folder to ``limit`` bytes."""
    blob = encode(man)
    if len(blob) > limit:
        return
    try:
        disk_cache.write_atomic(path, blob)
    except OSError:
        return
    prune(path.parent, limit)


def prune(folder: Path, limit: int, now: float | None = None) -> list[Path]:
    """Delete the least recently used entries until the rest fit in ``limit`` bytes, and
    writers' leftover temporary files; files that vanish meanwhile are skipped. Returns
    what it deleted."""
    now = time.time() if now is None else now
    entries: list[tuple[float, int, Path]] = []
    removed: list[Path] = []
    try:
        scan = list(os.scandir(folder))
    except OSError:
        return removed
    for item in scan:
        try:
            st = item.stat(follow_symlinks=False)
        except OSError:  # gone since the listing
            continue
        path = Path(item.path)
        if item.name.endswith(disk_cache.TMP_SUFFIX):
            if now - st.st_mtime > STALE_TMP_S and _unlink(path):
                removed.append(path)
        elif item.name.endswith(".pickle") and item.is_file(follow_symlinks=False):
            entries.append((st.st_mtime, st.st_size, path))
    entries.sort(key=lambda e: (e[0], e[2].name), reverse=True)
    total = 0
    for _mtime, size, path in entries:
        total += size
        if total > limit and _unlink(path):
            removed.append(path)
    return removed


def _unlink(path: Path) -> bool:
    try:
        path.unlink()
    except OSError:  # already gone (another process pruned it) or not ours to delete
        return False
    return True


def build(name: str, **kwargs: Any) -> Maneuver:
    """``maneuvers.build(name, **kwargs)``, from the disk cache when it holds the same build."""
    limit = max_bytes()
    path = entry_path(name, **kwargs)
    if limit > 0:
        man = load(path)
        if man is not None:
            return man
    man = maneuvers.build(name, **kwargs)
    if limit > 0:
        store(path, man, limit)
    return man
