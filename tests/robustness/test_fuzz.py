"""The seeded fuzzer (scripts/fuzz.py) over the dbc receivers and the ECU input path.

Oracle: an independent corruptness check (crccheck's Crc8SaeJ1850.calc over the Data ID and
payload, cantools decode against the DBC [min|max], the frame type/ID/length) and the
raw-unit limits of dbc.limits on every command frame the ECU releases.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from dbc import _codegen, codec, receivers

_PATH = Path(__file__).resolve().parents[2] / "scripts" / "fuzz.py"


def _load():
    if "fourwis_fuzz" in sys.modules:
        return sys.modules["fourwis_fuzz"]
    spec = importlib.util.spec_from_file_location("fourwis_fuzz", _PATH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fourwis_fuzz"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_100k_hostile_frames_no_exception_no_accepted_corrupt_frame() -> None:
    fuzz = _load()
    rep = fuzz.fuzz(100_000, seed=1)
    assert rep.findings == []
    assert rep.hostile_frames == 100_000 and rep.cycles == 1000
    expected = {"bitflip", "counter15", "crc", "data_id", "duplicate", "error", "length",
                "random", "range", "remote", "replay", "valid_crc_garbage"}
    assert set(rep.kinds) == expected and min(rep.kinds.values()) > 500
    for reason in ("crc", "counter", "range", "length", "unknown_id", "frame_type"):
        assert rep.rejects[reason] > 500, reason
    assert rep.released_command_frames > 0  # the ECU path was exercised, not only blocked


def test_fuzzer_finds_a_receiver_that_accepts_counter_15(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fuzzer can fail: with the invalid-counter check disabled it reports findings."""
    fuzz = _load()
    # where the compiled decoders and the burst decoder look the value up
    monkeypatch.setattr(_codegen, "COUNTER_INVALID", 99)
    monkeypatch.setattr(receivers, "COUNTER_INVALID", 99)
    rep = fuzz.fuzz(5_000, seed=2, ecu=False)
    assert any("accepted a corrupt" in f for f in rep.findings)


def test_fuzzer_finds_a_receiver_without_range_check(monkeypatch: pytest.MonkeyPatch) -> None:
    fuzz = _load()
    orig = codec._Receiver._feed

    def no_range(self, msg, now, veto=None):
        res = orig(self, msg, now, veto)
        if res.reason == "range":
            return codec.RxResult(True, None)
        return res

    monkeypatch.setattr(codec._Receiver, "_feed", no_range)
    rep = fuzz.fuzz(5_000, seed=3, ecu=False)
    assert any("accepted a corrupt" in f for f in rep.findings)
