"""The on-disk maneuver cache: bounded size with least-recently-used eviction, atomic
writes, pruning that tolerates other processes deleting files, and corrupt entries
rebuilt rather than crashing.

Oracles: the documented rule (entries kept newest-first while their total fits the
bound), byte-for-byte equality with a fresh ``maneuvers.build``, and file-system state.
Ages are set with ``os.utime``, never waited for.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dbc.validate import InputError
from sil.scenario import cache, maneuvers

# step-yaw is the cheapest builder; its duration sets the entry's size
FAST = "step-yaw"


@pytest.fixture
def cdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(cache.DIR_ENV, str(tmp_path))
    monkeypatch.delenv(cache.MAX_MB_ENV, raising=False)
    return tmp_path / "maneuvers"


def _same(a: maneuvers.Maneuver, b: maneuvers.Maneuver) -> bool:
    return pickle.dumps(a.reference) == pickle.dumps(b.reference) and a.duration_s == b.duration_s


def _put(cdir: Path, name: str, size: int, mtime: float) -> Path:
    cdir.mkdir(parents=True, exist_ok=True)
    path = cdir / f"{name}.pickle"
    path.write_bytes(b"x" * size)
    os.utime(path, (mtime, mtime))
    return path


def test_hit_returns_the_stored_build_and_miss_writes_one_entry(cdir: Path) -> None:
    first = cache.build(FAST, duration_s=2.0)
    files = list(cdir.iterdir())
    assert [p.suffix for p in files] == [".pickle"]
    assert files[0].read_bytes().startswith(cache.MAGIC)
    again = cache.build(FAST, duration_s=2.0)
    assert _same(first, again)
    assert _same(again, maneuvers.build(FAST, duration_s=2.0))
    assert list(cdir.iterdir()) == files


def test_prune_keeps_newest_entries_that_fit_the_bound(cdir: Path) -> None:
    old = _put(cdir, "old", 400, 1000.0)
    mid = _put(cdir, "mid", 400, 2000.0)
    new = _put(cdir, "new", 400, 3000.0)
    # 800 bytes fit the two newest exactly (the boundary is inclusive)
    removed = cache.prune(cdir, 800, now=3000.0)
    assert removed == [old]
    assert sorted(p.name for p in cdir.iterdir()) == ["mid.pickle", "new.pickle"]
    # one byte less: only the newest fits
    assert cache.prune(cdir, 799, now=3000.0) == [mid]
    assert new.exists()


def test_a_read_makes_an_entry_recently_used(cdir: Path, monkeypatch) -> None:
    cache.build(FAST, duration_s=2.0)
    used = cache.entry_path(FAST, duration_s=2.0)
    size = used.stat().st_size
    os.utime(used, (1000.0, 1000.0))            # built long ago ...
    other = _put(cdir, "other", size, 2000.0)   # ... and something built since
    cache.build(FAST, duration_s=2.0)           # ... but read just now
    assert used.stat().st_mtime > 2000.0
    assert cache.prune(cdir, size) == [other]   # the least recently *used* goes
    assert used.exists()


def test_the_bound_holds_after_writes_through_build(cdir: Path, monkeypatch) -> None:
    sizes = {}
    for d in (2.0, 3.0, 4.0):
        cache.build(FAST, duration_s=d)
        sizes[d] = cache.entry_path(FAST, duration_s=d).stat().st_size
    for path, t in ((cache.entry_path(FAST, duration_s=2.0), 1000.0),
                    (cache.entry_path(FAST, duration_s=3.0), 2000.0),
                    (cache.entry_path(FAST, duration_s=4.0), 3000.0)):
        os.utime(path, (t, t))
    # room for the three newest once a 1.5 s entry (smaller than the 2 s one) is added
    limit = sizes[4.0] + sizes[3.0] + sizes[2.0] - 1
    monkeypatch.setenv(cache.MAX_MB_ENV, str(limit / 1e6))
    cache.build(FAST, duration_s=1.5)  # a new write prunes
    names = {p.name for p in cdir.iterdir()}
    assert cache.entry_path(FAST, duration_s=1.5).name in names
    assert cache.entry_path(FAST, duration_s=2.0).name not in names
    total = sum(p.stat().st_size for p in cdir.iterdir())
    assert total <= limit


def test_zero_bound_turns_the_disk_cache_off(cdir: Path, monkeypatch) -> None:
    monkeypatch.setenv(cache.MAX_MB_ENV, "0")
    man = cache.build(FAST, duration_s=2.0)
    assert _same(man, maneuvers.build(FAST, duration_s=2.0))
    assert not cdir.exists() or not any(cdir.iterdir())


def test_an_entry_larger_than_the_bound_is_not_written(cdir: Path, monkeypatch) -> None:
    monkeypatch.setenv(cache.MAX_MB_ENV, "0.000001")  # 1 byte
    cache.build(FAST, duration_s=2.0)
    assert not cdir.exists() or not any(cdir.iterdir())


@pytest.mark.parametrize("text", ["lots", "-1", "nan", "inf", "1e400"])
def test_a_malformed_bound_is_bad_input(monkeypatch, text: str) -> None:
    monkeypatch.setenv(cache.MAX_MB_ENV, text)
    with pytest.raises(InputError, match=cache.MAX_MB_ENV):
        cache.max_bytes()


def test_default_bound(monkeypatch) -> None:
    monkeypatch.delenv(cache.MAX_MB_ENV, raising=False)
    assert cache.max_bytes() == int(cache.DEFAULT_MAX_MB * 1e6)
    monkeypatch.setenv(cache.MAX_MB_ENV, " 2.5 ")
    assert cache.max_bytes() == 2_500_000


def test_sil_run_reports_a_malformed_bound_in_one_line(tmp_path) -> None:
    env = {**os.environ, cache.DIR_ENV: str(tmp_path), cache.MAX_MB_ENV: "big"}
    res = subprocess.run([sys.executable, "-m", "sil.cli", "run", "step-yaw", "--mode",
                          "lockstep", "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, env=env, check=False)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [
        f"sil: error: {cache.MAX_MB_ENV}: expected a size in MB >= 0 (0: no disk cache), "
        "got 'big'"]


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty", "old-format", "foreign"])
def test_a_corrupt_entry_is_rebuilt_and_replaced(cdir: Path, damage: str) -> None:
    good = cache.build(FAST, duration_s=2.0)
    path = cache.entry_path(FAST, duration_s=2.0)
    blob = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(blob[: len(blob) // 2])
    elif damage == "flip":  # one bit in the payload: still unpicklable, caught by the digest
        i = len(blob) - 20
        path.write_bytes(blob[:i] + bytes([blob[i] ^ 0x01]) + blob[i + 1:])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "old-format":  # a bare pickle, as earlier versions wrote
        path.write_bytes(pickle.dumps(good))
    else:  # a well-formed entry holding something that is not a Maneuver
        payload = pickle.dumps(np.zeros(3))
        path.write_bytes(cache.MAGIC + hashlib.sha256(payload).digest() + payload)
    assert cache.decode(path.read_bytes()) is None
    again = cache.build(FAST, duration_s=2.0)
    assert _same(again, good)
    assert cache.decode(path.read_bytes()) is not None  # replaced by a sound entry


def test_a_bit_flip_that_still_unpickles_is_caught_by_the_digest(cdir: Path) -> None:
    cache.build(FAST, duration_s=2.0)
    path = cache.entry_path(FAST, duration_s=2.0)
    blob = path.read_bytes()
    head = len(cache.MAGIC) + 32
    payload = blob[head:]
    # change the duration inside the pickle (a BINFLOAT, big-endian): still a valid pickle
    old = struct.pack(">d", 2.0)
    assert payload.count(old) >= 1
    tampered = payload.replace(old, struct.pack(">d", 3.0), 1)
    assert pickle.loads(tampered) is not None
    path.write_bytes(blob[:head] + tampered)
    assert cache.decode(path.read_bytes()) is None


def test_prune_tolerates_files_vanishing(cdir: Path, monkeypatch) -> None:
    """Another process deletes entries between the listing, the stat and the unlink."""
    a = _put(cdir, "a", 100, 1000.0)
    b = _put(cdir, "b", 100, 2000.0)
    c = _put(cdir, "c", 100, 3000.0)
    real_scandir = os.scandir

    def racing_scandir(folder):
        items = list(real_scandir(folder))
        a.unlink()              # gone before its stat
        return iter(items)

    real_unlink = Path.unlink

    def racing_unlink(self, missing_ok=False):
        if self == b:
            real_unlink(self)   # another pruner got there first
        return real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(cache.os, "scandir", racing_scandir)
    monkeypatch.setattr(Path, "unlink", racing_unlink)
    removed = cache.prune(cdir, 100, now=3000.0)
    assert removed == []  # nothing left for this pruner to delete
    assert [p.name for p in cdir.iterdir()] == ["c.pickle"]
    assert c.exists()


def test_prune_of_a_missing_folder_is_a_no_op(tmp_path: Path) -> None:
    assert cache.prune(tmp_path / "nope", 0) == []


def test_stale_temporary_files_are_removed_fresh_ones_kept(cdir: Path) -> None:
    stale = _put(cdir, "x", 10, 1000.0).rename(cdir / ".stale.tmp")
    fresh = _put(cdir, "y", 10, 1000.0 + cache.STALE_TMP_S).rename(cdir / ".fresh.tmp")
    removed = cache.prune(cdir, 10**6, now=1000.0 + cache.STALE_TMP_S + 1.0)
    assert removed == [stale]
    assert fresh.exists()


def test_a_failed_write_leaves_no_temporary_file(cdir: Path, monkeypatch) -> None:
    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cache.os, "replace", fail)
    man = cache.build(FAST, duration_s=2.0)
    assert _same(man, maneuvers.build(FAST, duration_s=2.0))
    assert list(cdir.iterdir()) == []


def test_readers_never_see_a_partial_entry(cdir: Path, monkeypatch) -> None:
    """The entry appears only by rename: while the temporary file is being written, the
    entry's path does not exist (a concurrent reader builds instead of reading half)."""
    path = cache.entry_path(FAST, duration_s=2.0)
    seen = []
    real_fdopen = os.fdopen

    def watching_fdopen(fd, mode):
        fh = real_fdopen(fd, mode)
        real_write = fh.write

        def write(data):
            seen.append(path.exists())
            n = real_write(data[: len(data) // 2])
            seen.append(cache.load(path))  # a reader in the middle of the write
            return n + real_write(data[len(data) // 2:])

        fh.write = write
        return fh

    monkeypatch.setattr(cache.os, "fdopen", watching_fdopen)
    cache.build(FAST, duration_s=2.0)
    assert seen == [False, None]
    assert cache.decode(path.read_bytes()) is not None


def test_concurrent_writers_of_one_entry_leave_one_sound_entry(cdir: Path) -> None:
    """Several processes build the same maneuver into one folder at once (as Dask
    workers and the study do) under a bound that forces pruning on every write."""
    code = ("import sys; from sil.scenario import cache; "
            "[cache.build('step-yaw', duration_s=d) for d in (2.0, 3.0, 2.0, 4.0, 2.0)]")
    env = {**os.environ, cache.DIR_ENV: str(cdir.parent), cache.MAX_MB_ENV: "0.2"}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.PIPE)
             for _ in range(3)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err.decode()
    entries = [p for p in cdir.iterdir()]
    assert all(p.suffix == ".pickle" for p in entries), entries
    assert sum(p.stat().st_size for p in entries) <= 200_000
    for p in entries:
        assert cache.decode(p.read_bytes()) is not None
