"""Checked, atomically written pickle entries: the on-disk shape of the rig's caches.

The codec's frame specs (``dbc.spec_cache``) and the built maneuvers
(``sil.scenario.cache``) are kept the same way under ``$SIL_CACHE_DIR`` (default
``~/.cache/fourwis-sil``): an entry is a format tag (``magic``), the SHA-256 of the payload
and the pickled payload; a reader gets the payload only when the tag and the digest match
and it unpickles (a truncated, corrupt or foreign entry reads as missing, and the caller
builds afresh). An entry is written to a temporary file beside it (``.*.tmp``) and renamed
into place, so a concurrent reader sees the old entry, the new one or none, never part of
one. Keys hash the files a cached value is made from (:func:`hash_files`). Lives in
``dbc`` because the codec caches here and the scenario layer may import ``dbc``.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

DIR_ENV = "SIL_CACHE_DIR"
MAX_MB_ENV = "SIL_CACHE_MAX_MB"
DIGEST_LEN = 32
TMP_SUFFIX = ".tmp"


def cache_root() -> Path:
    """``$SIL_CACHE_DIR``, default ``~/.cache/fourwis-sil``; each cache has a folder in it."""
    base = os.environ.get(DIR_ENV)
    return Path(base) if base else Path.home() / ".cache" / "fourwis-sil"


def encode(value: Any, magic: bytes) -> bytes:
    """An entry of ``value``: ``magic``, the payload's SHA-256, the pickled payload."""
    payload = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    return magic + hashlib.sha256(payload).digest() + payload


def decode(blob: bytes, magic: bytes) -> Any | None:
    """The value of an entry, or None when it is truncated, corrupt or of another format."""
    head = len(magic) + DIGEST_LEN
    if len(blob) <= head or not blob.startswith(magic):
        return None
    payload = blob[head:]
    if hashlib.sha256(payload).digest() != blob[len(magic):head]:
        return None
    try:
        return pickle.loads(payload)
    except Exception:  # a payload of other code: unpickling can raise almost anything
        return None


def write_atomic(path: Path, blob: bytes) -> None:
    """Write ``blob`` at ``path`` whole (temporary file, then rename); OSError propagates.

    The temporary file never stays behind, unless the process is killed between the write
    and the rename (the maneuver cache's pruning removes such leftovers).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".", suffix=TMP_SUFFIX)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(blob)
        os.replace(tmp, path)  # atomic: parallel runs never read a half-written file
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def hash_files(h: Any, paths: Iterable[Path]) -> None:
    """Feed each file's name and content into the hash ``h`` (a missing one as such)."""
    for path in paths:
        h.update(path.name.encode())
        try:
            h.update(path.read_bytes())
        except OSError:
            h.update(b"<missing>")
