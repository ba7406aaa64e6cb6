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
payload, so a truncated or corrupt entry is detected, deleted and rebuilt. An unreadable
or unwritable cache only costs the build.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import pickle
import tempfile
import time
from pathlib import Path
from typing import Any

from dbc.validate import InputError
from sil.scenario import maneuvers
from sil.scenario.maneuvers import Maneuver

_ROOT = Path(__file__).resolve().parents[2]
_CODE = (*sorted((_ROOT / "sil" / "scenario").glob("*.py")), _ROOT / "ecu" / "reference.py")

DIR_ENV = "SIL_CACHE_DIR"
MAX_MB_ENV = "SIL_CACHE_MAX_MB"
DEFAULT_MAX_MB = 64.0
#: an entry file: this magic, the SHA-256 of the payload (32 bytes), the pickled Maneuver
MAGIC = b"FWSM1\n"
_DIGEST_LEN = 32
#: a temporary file older than this is a writer's leftover (killed between write and rename)
STALE_TMP_S = 600.0


def cache_dir() -> Path:
    base = os.environ.get(DIR_ENV)
    root = Path(base) if base else Path.home() / ".cache" / "fourwis-sil"
    return root / "maneuvers"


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
    for path in _CODE:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def key(name: str, **kwargs: float | int | str) -> str:
    blob = json.dumps({"name": name, "kwargs": kwargs, "code": code_hash()}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def entry_path(name: str, **kwargs: float | int | str) -> Path:
    return cache_dir() / f"{name}-{key(name, **kwargs)}.pickle"


def encode(man: Maneuver) -> bytes:
    payload = pickle.dumps(man, protocol=pickle.HIGHEST_PROTOCOL)
    return MAGIC + hashlib.sha256(payload).digest() + payload


def decode(blob: bytes) -> Maneuver | None:
    """The Maneuver in an entry, or None when the entry is truncated, corrupt or foreign."""
    head = len(MAGIC) + _DIGEST_LEN
    if len(blob) <= head or not blob.startswith(MAGIC):
        return None
    payload = blob[head:]
    if hashlib.sha256(payload).digest() != blob[len(MAGIC):head]:
        return None
    try:
        man = pickle.loads(payload)
    except Exception:  # a payload of other code: unpickling can raise almost anything
        return None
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
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(blob)
            os.replace(tmp, path)  # atomic: parallel runs never read a half-written file
        except BaseException:
            _unlink(Path(tmp))
            raise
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
        if item.name.endswith(".tmp"):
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
