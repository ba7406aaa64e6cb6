"""The fast post-loop code equals its readable reference on real lockstep traces.

Oracles: the numpy reference of the path projection
(``geometry.project_to_path_reference``) and the ``repr``-per-value CSV writer
(``Trace.to_csv_reference``). Both are deterministic, so equality is to the bit / byte.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sil.rig import validate
from sil.rig.config import RunConfig
from sil.rig.run import run
from sil.scenario import geometry, maneuvers
from sil.scenario.trace import Trace

RUNS = {
    "dlc": RunConfig(maneuver="dlc", mode="lockstep"),
    "circle": RunConfig(maneuver="circle", mode="lockstep", duration_s=30.0),  # > 1 lap
    "step-yaw": RunConfig(maneuver="step-yaw", mode="lockstep"),
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, tuple[RunConfig, Path]]:
    out = {}
    for name, cfg in RUNS.items():
        d = tmp_path_factory.mktemp(name)
        run(cfg, d, progress=False, plots=False, force=True)
        out[name] = (cfg, d)
    return out


def bits(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


@pytest.mark.parametrize("name", list(RUNS))
@pytest.mark.parametrize("along", [False, True])
def test_compiled_projection_is_bit_identical_to_the_reference(runs, name, along) -> None:
    """Every trace projected onto the DLC and the circle paths (the step-yaw trace has
    no path of its own; on the others it is off-path, the far-search case)."""
    _, d = runs[name]
    trace = Trace.from_csv(d / "trace.csv")
    x, y = np.array(trace["x_m"]), np.array(trace["y_m"])
    x[3] = math.nan  # a non-finite sample stays NaN and does not break the along pass
    for path_name in ("dlc", "circle"):
        ref = maneuvers.build(path_name, **({"duration_s": 30.0} if path_name == "circle"
                                            else {})).reference
        fast = geometry._project(ref, x, y, along, compiled=True)
        slow = geometry.project_to_path_reference(ref, x, y, along=along)
        for a, b in zip(fast, slow, strict=True):
            np.testing.assert_array_equal(bits(a), bits(b))


def test_compiled_projection_in_small_blocks_is_bit_identical(runs, monkeypatch) -> None:
    _, d = runs["circle"]
    trace = Trace.from_csv(d / "trace.csv")
    man = validate.check_config(RUNS["circle"])
    slow = geometry.project_to_path_reference(man.reference, trace["x_m"], trace["y_m"], True)
    monkeypatch.setattr(geometry, "_BLOCK_ELEMENTS", 3000)
    fast = geometry._project(man.reference, trace["x_m"], trace["y_m"], True, compiled=True)
    for a, b in zip(fast, slow, strict=True):
        np.testing.assert_array_equal(bits(a), bits(b))


@pytest.mark.parametrize("name", list(RUNS))
def test_csv_writer_is_byte_identical_to_the_reference_on_real_traces(runs, name,
                                                                      tmp_path) -> None:
    _, d = runs[name]
    trace = Trace.from_csv(d / "trace.csv")
    cols = trace.to_dict()
    n = len(trace)
    # beside the run's own columns (integer-valued mode/status, NaN AFV vertices): values
    # in every formatting regime of repr, at and across its notation boundaries
    edge = np.array([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-4,
                     np.nextafter(1e-4, 0.0), -1e-4, 1e16, np.nextafter(1e16, 0.0), -1e16,
                     5e-324, 1.7976931348623157e308, 2.0 ** 53, 3.0, -7.0, 0.1,
                     0.30000000000000004, 1e-300, -1.2345678901234567e-300, 123456.0])
    cols["edge_values"] = np.resize(edge, n)
    cols["small_values"] = np.linspace(-3e-5, 3e-5, n)
    trace = Trace.from_columns(cols)
    trace.to_csv(tmp_path / "fast.csv")
    trace.to_csv_reference(tmp_path / "ref.csv")
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64),
                         min_size=3, max_size=3), min_size=0, max_size=30))
def test_csv_writer_is_byte_identical_on_any_floats(tmp_path_factory, rows) -> None:
    d = tmp_path_factory.mktemp("csv")
    arr = np.array(rows, dtype=float).reshape(len(rows), 3)
    trace = Trace.from_columns({"a": arr[:, 0], "b": arr[:, 1], "c": arr[:, 2]})
    trace.to_csv(d / "fast.csv")
    trace.to_csv_reference(d / "ref.csv")
    assert (d / "fast.csv").read_bytes() == (d / "ref.csv").read_bytes()


def test_csv_writer_without_columns_matches_the_reference(tmp_path) -> None:
    trace = Trace()
    trace.to_csv(tmp_path / "fast.csv")
    trace.to_csv_reference(tmp_path / "ref.csv")
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()


@pytest.mark.parametrize("name", list(RUNS))
def test_bus_check_reads_the_log_as_python_can_does(runs, name) -> None:
    """Oracle: python-can's BLFReader; every frame's ID, time and data equal, and the
    check's verdict the same as from the reader's frames."""
    import can

    from sil.rig import buscheck

    _, d = runs[name]
    fast = list(buscheck._read_plain_blf(d / "bus.blf"))
    with can.BLFReader(str(d / "bus.blf")) as reader:
        slow = list(reader)
    assert len(fast) == len(slow) > 0
    for a, b in zip(fast, slow, strict=True):
        assert (a.arbitration_id, a.timestamp) == (b.arbitration_id, b.timestamp)
        if isinstance(a, can.Message):
            assert (a.data, a.dlc, a.is_extended_id, a.channel) == (
                b.data, b.dlc, b.is_extended_id, b.channel)
    with can.BLFReader(str(d / "bus.blf")) as reader:
        want = buscheck.check_frames(reader).as_dict()
    assert buscheck.check_blf(d / "bus.blf").as_dict() == want


def test_bus_check_falls_back_to_python_can_for_other_logs(tmp_path) -> None:
    """A log with an object the fast reader does not handle (an error frame) is read by
    python-can, with the same result as from its frames."""
    import can

    from sil.rig import buscheck

    path = tmp_path / "bus.blf"
    with can.BLFWriter(str(path)) as w:
        w.on_message_received(can.Message(timestamp=1.0, arbitration_id=0x123, data=b"\x01"))
        w.on_message_received(can.Message(timestamp=1.1, is_error_frame=True))
    assert buscheck._read_plain_blf(path) is None
    with can.BLFReader(str(path)) as reader:
        want = buscheck.check_frames(reader).as_dict()
    assert buscheck.check_blf(path).as_dict() == want


def test_projection_takes_the_kernels_for_a_large_search_only(monkeypatch) -> None:
    """Either form gives the same bits; the choice follows the search's size."""
    used = []
    real = geometry._project
    monkeypatch.setattr(geometry, "_project",
                        lambda *a, compiled: used.append(compiled) or real(*a, compiled=compiled))
    ref = maneuvers.build("circle", duration_s=120.0).reference
    geometry.project_to_path(ref, ref.x_m[:10], ref.y_m[:10])
    geometry.project_to_path(ref, ref.x_m, ref.y_m)
    assert used == [False, True]
