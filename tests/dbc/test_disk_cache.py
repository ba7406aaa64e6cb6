"""The entry format and atomic write both disk caches share (dbc.disk_cache)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from dbc import disk_cache, spec_cache
from sil.scenario import cache as maneuver_cache


def test_an_entry_reads_back_only_with_its_own_tag() -> None:
    blob = disk_cache.encode({"a": [1.0, 2.0]}, b"TAG1\n")
    assert disk_cache.decode(blob, b"TAG1\n") == {"a": [1.0, 2.0]}
    assert disk_cache.decode(blob, b"TAG2\n") is None
    assert disk_cache.decode(blob[:-1], b"TAG1\n") is None  # truncated: digest mismatch
    head = len(b"TAG1\n") + disk_cache.DIGEST_LEN
    assert disk_cache.decode(blob[:head], b"TAG1\n") is None  # no payload at all
    bad = b"TAG1\n" + hashlib.sha256(b"junk").digest() + b"junk"  # sound digest, no pickle
    assert disk_cache.decode(bad, b"TAG1\n") is None


def test_the_two_caches_keep_distinct_tags() -> None:
    assert spec_cache.MAGIC != maneuver_cache.MAGIC
    assert spec_cache.load.__module__ == "dbc.spec_cache"
    assert disk_cache.decode(disk_cache.encode(1, spec_cache.MAGIC), maneuver_cache.MAGIC) is None


def test_a_failed_write_leaves_neither_entry_nor_temporary_file(tmp_path: Path,
                                                               monkeypatch) -> None:
    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError):
        disk_cache.write_atomic(tmp_path / "sub" / "e.pickle", b"x" * 100)
    assert list((tmp_path / "sub").iterdir()) == []


def test_a_write_replaces_the_entry_whole(tmp_path: Path) -> None:
    path = tmp_path / "e.pickle"
    disk_cache.write_atomic(path, b"old")
    disk_cache.write_atomic(path, b"new")
    assert path.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["e.pickle"]


def test_the_root_follows_the_environment(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv(disk_cache.DIR_ENV, str(tmp_path))
    assert spec_cache.cache_dir() == tmp_path / "dbc"
    assert maneuver_cache.cache_dir() == tmp_path / "maneuvers"
    monkeypatch.delenv(disk_cache.DIR_ENV)
    assert disk_cache.cache_root() == Path.home() / ".cache" / "fourwis-sil"
