"""The codec's frame specs from the disk cache are the specs resolved from the DBC itself."""

from __future__ import annotations

from pathlib import Path

import pytest

from dbc import codec, spec, spec_cache


@pytest.fixture()
def cache_env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(spec_cache.DIR_ENV, str(tmp_path))
    monkeypatch.delenv(spec_cache.MAX_MB_ENV, raising=False)
    return tmp_path / "dbc"


def _sources() -> list[Path]:
    return spec.spec_sources()


def test_cached_specs_equal_the_parsed_ones(cache_env: Path) -> None:
    calls = []

    def build():
        calls.append(1)
        return codec.resolve_specs()

    first = spec_cache.cached(_sources(), build)
    second = spec_cache.cached(_sources(), build)
    assert calls == [1]  # the second came from disk
    assert first == second == codec.resolve_specs()
    assert {k: v for k, v in codec._all_specs().items()} == codec.resolve_specs()
    assert [p.name for p in cache_env.iterdir()] == [f"specs-{spec_cache.key(_sources())}.pickle"]
    # the cantools message is still there on demand
    spec = codec.sensor_specs()[0]
    assert spec.message.frame_id == spec.frame_id


@pytest.mark.parametrize("damage", ["truncate", "flip", "magic"])
def test_a_damaged_entry_is_rebuilt(cache_env: Path, damage: str) -> None:
    spec_cache.cached(_sources(), codec.resolve_specs)
    (path,) = cache_env.iterdir()
    blob = bytearray(path.read_bytes())
    if damage == "truncate":
        blob = blob[: len(blob) // 2]
    elif damage == "flip":
        blob[-5] ^= 0xFF
    else:
        blob[0:4] = b"XXXX"
    path.write_bytes(bytes(blob))
    assert spec_cache.load(path) is None
    rebuilt = []
    value = spec_cache.cached(_sources(), lambda: rebuilt.append(1) or codec.resolve_specs())
    assert rebuilt == [1] and value == codec.resolve_specs()
    assert spec_cache.load(path) == value


def test_a_changed_source_changes_the_key(tmp_path: Path) -> None:
    a = tmp_path / "a.dbc"
    a.write_text("VERSION \"1\"")
    k1 = spec_cache.key([a])
    a.write_text("VERSION \"2\"")
    assert spec_cache.key([a]) != k1


def test_zero_size_bound_turns_the_cache_off(cache_env: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(spec_cache.MAX_MB_ENV, "0")
    calls = []
    for _ in range(2):
        spec_cache.cached(_sources(), lambda: calls.append(1) or codec.resolve_specs())
    assert calls == [1, 1] and not cache_env.exists()


def test_a_warm_start_does_not_import_cantools(cache_env: Path) -> None:
    """With the entry on disk, importing the codec and the ECU's node resolves every spec
    without cantools (what start-up saves); the first process writes the entry."""
    import os
    import subprocess
    import sys

    code = ("import sys, dbc.codec as c, ecu.node; "
            "c.sensor_specs(); c.command_specs(); c.status_specs(); "
            "print('cantools' in sys.modules)")
    env = dict(os.environ, **{spec_cache.DIR_ENV: str(cache_env.parent)})
    runs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True).stdout.strip() for _ in range(2)]
    assert runs == ["True", "False"]


def test_the_key_covers_every_file_the_specs_are_made_from(tmp_path: Path) -> None:
    """The specs are made by ``dbc.spec`` (their classes and resolution), with the Data ID
    register of ``dbc.e2e``, from the DBC: a change to any of those files changes the key."""
    import sys

    from dbc import e2e

    made_by = {Path(sys.modules[f.__module__].__file__ or "").resolve()
               for f in (spec.resolve_specs, spec.FrameSpec, e2e.data_id_register)}
    sources = spec.spec_sources()
    assert made_by | {spec.DBC_PATH.resolve()} == {p.resolve() for p in sources}
    copies = []
    for p in sources:
        c = tmp_path / p.name
        c.write_bytes(p.read_bytes())
        copies.append(c)
    base = spec_cache.key(copies)
    assert base == spec_cache.key(sources)  # the key is over names and contents
    for c in copies:
        original = c.read_bytes()
        c.write_bytes(original + b"\n")
        assert spec_cache.key(copies) != base, c.name
        c.write_bytes(original)
