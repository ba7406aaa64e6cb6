"""The rig's BLF writer against python-can's own: byte-identical files.

Oracle: ``can.BLFWriter`` writing the same frames (the file python-can users read).
"""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sil.rig.records import BusLogWriter


@st.composite
def frame(draw) -> can.Message:
    extended = draw(st.booleans())
    remote = draw(st.integers(0, 9)) == 0
    error = draw(st.integers(0, 19)) == 0
    data = b"" if remote else draw(st.binary(max_size=8))
    return can.Message(
        arbitration_id=draw(st.integers(0, 0x1FFFFFFF if extended else 0x7FF)),
        is_extended_id=extended, is_remote_frame=remote, is_error_frame=error,
        data=data, dlc=draw(st.integers(0, 8)) if remote else len(data),
        is_rx=draw(st.booleans()),
        channel=draw(st.sampled_from([None, None, None, 0, 3])),
        timestamp=draw(st.floats(0.0, 1e4)),
    )


def _write(cls, path: Path, msgs: list[can.Message]) -> bytes:
    with cls(path) as writer:
        for m in msgs:
            writer.on_message_received(m)
    return path.read_bytes()


@settings(max_examples=60, deadline=None)
@given(st.lists(frame(), max_size=40))
def test_same_bytes_as_python_can(tmp_path_factory, msgs) -> None:
    """Any mix of data, remote, error, extended, rx/tx and channel-tagged frames."""
    tmp = tmp_path_factory.mktemp("blf")
    msgs.sort(key=lambda m: m.timestamp)
    assert _write(BusLogWriter, tmp / "fast.blf", msgs) == _write(
        can.BLFWriter, tmp / "ref.blf", msgs)


@pytest.mark.parametrize("background", [False, True])
def test_same_bytes_across_containers(tmp_path: Path, background: bool) -> None:
    """A lockstep-like log long enough to fill several 128 KiB containers (via ``log``),
    containers written in the caller's thread or compressed in the background."""
    rng = np.random.default_rng(3)
    msgs = [can.Message(arbitration_id=int(rng.integers(0x100, 0x301)), is_extended_id=False,
                        data=rng.integers(0, 256, 8, dtype=np.uint8).tobytes(),
                        timestamp=0.0003 * k, is_rx=True)
            for k in range(12000)]
    with BusLogWriter(tmp_path / "fast.blf", background=background) as writer:
        for k in range(0, len(msgs), 7):
            writer.log(msgs[k:k + 7])
    ref = _write(can.BLFWriter, tmp_path / "ref.blf", msgs)
    assert (tmp_path / "fast.blf").read_bytes() == ref
    assert [m.data for m in can.BLFReader(tmp_path / "fast.blf")] == [m.data for m in msgs]


def test_background_write_failure_is_raised_at_stop(tmp_path: Path, monkeypatch) -> None:
    """A container that could not be written is an error of the log, not lost silently;
    the file is closed all the same."""
    writer = BusLogWriter(tmp_path / "bad.blf", background=True)

    def fail(chunk: bytes) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(writer, "_write_container", fail)
    for k in range(4000):
        writer.on_message_received(can.Message(arbitration_id=0x110, is_extended_id=False,
                                               data=bytes(8), timestamp=0.01 * k))
    with pytest.raises(OSError, match="disk full"):
        writer.stop()
    assert writer.file.closed


@settings(max_examples=40, deadline=None)
@given(st.lists(frame(), max_size=60), st.integers(1, 9))
def test_log_equals_its_reference(tmp_path_factory, msgs, burst) -> None:
    """``log`` (the unrolled loop) against ``log_reference`` (one ``on_message_received``
    per frame), in bursts, with a small container so flushes happen mid-burst."""
    tmp = tmp_path_factory.mktemp("blflog")
    msgs.sort(key=lambda m: m.timestamp)
    out = []
    for name, method in (("fast", BusLogWriter.log), ("ref", BusLogWriter.log_reference)):
        with BusLogWriter(tmp / f"{name}.blf", max_container_size=300) as writer:
            for k in range(0, len(msgs), burst):
                method(writer, msgs[k:k + burst])
        out.append((tmp / f"{name}.blf").read_bytes())
    assert out[0] == out[1]
