"""The ECU core's frame builders against the codec's encoders.

Oracle: ``dbc.CommandEncoder`` of the SI commands the limiter's raw references stand for
(``dbc.limits``' raw -> SI conversions), and ``dbc.StatusEncoder`` of a freshly built
``EcuStatus`` of each cycle's values: same frames, byte for byte and slot for slot.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
from dbc import limits
from dbc.codec import command_specs, status_specs
from dbc.types import Commands, EcuMode, EcuStatus
from ecu.modes import Mode
from ecu.node import IntStatusEncoder, RawCommandEncoder
from tests.ecu_runtime.test_node import make_core, run_cycles

SLOTS = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame",
         "channel", "is_fd", "is_rx", "bitrate_switch", "error_state_indicator", "dlc")


def same_frames(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert type(x) is type(y)
        assert bytes(x.data) == bytes(y.data) and type(x.data) is type(y.data)
        for name in SLOTS:
            assert getattr(x, name) == getattr(y, name), name


torque_raw = st.integers(-limits.TORQUE_MAX_RAW, limits.TORQUE_MAX_RAW)
steer_raw = st.integers(-limits.STEER_MAX_RAW, limits.STEER_MAX_RAW)
raw8 = st.tuples(*([torque_raw] * 4 + [steer_raw] * 4)).map(list)


def commands_of_raw(raw: list[int]) -> Commands:
    return Commands(torque_nm=np.array([limits.torque_raw_to_nm(r) for r in raw[:4]]),
                    steer_rad=np.array([limits.steer_raw_to_rad(r) for r in raw[4:]]))


@settings(max_examples=200, deadline=None)
@given(st.lists(raw8, min_size=1, max_size=20))
def test_raw_encoder_equals_codec_encoder_of_the_si_commands(raws) -> None:
    ref, fast = dbc.CommandEncoder(), RawCommandEncoder()
    for raw in raws * 2:  # long enough for the alive counters to wrap now and then
        same_frames(ref.encode(commands_of_raw(raw)), fast.encode(raw))


@pytest.mark.parametrize("index", range(8))
def test_raw_encoder_refuses_values_just_outside_the_dbc_range(index: int) -> None:
    sigs = {(s.field, s.index): s for spec in command_specs() for s in spec.signals}
    sig = sigs[("torque_nm", index) if index < 4 else ("steer_rad", index - 4)]
    for r in (sig.raw_max, sig.raw_min):  # the range edges encode
        raw = [0] * 8
        raw[index] = r
        same_frames(dbc.CommandEncoder().encode(commands_of_raw(raw)),
                    RawCommandEncoder().encode(raw))
    for r in (sig.raw_max + 1, sig.raw_min - 1):
        raw = [0] * 8
        raw[index] = r
        with pytest.raises(ValueError, match=sig.name):
            RawCommandEncoder().encode(raw)


def test_core_frames_equal_the_codec_encoders_of_each_cycle() -> None:
    core, clock, enc = make_core()
    ref_cmd, ref_status = dbc.CommandEncoder(), dbc.StatusEncoder()
    last_step_us = 0.0
    solver = (0, 0)
    results = run_cycles(core, clock, enc, 60)
    assert any(res.commands is not None for res, _ in results)
    for k, (res, _) in enumerate(results):
        if res.commands is not None:
            same_frames(ref_cmd.encode(res.commands), res.command_frames)
        else:
            assert res.command_frames == []
        if res.output is not None:  # the status carries the last step's solver figures
            solver = (int(res.output.diagnostics.solver_status),
                      int(res.output.diagnostics.solver_iterations))
        status = EcuStatus(cycle_counter=(k + 1) % 65536, mode=res.mode.bus_value,
                           overrun_count=0, solver_status=solver[0], solver_iterations=solver[1],
                           step_time_us=min(last_step_us, 65000.0))
        same_frames(ref_status.encode(status), res.status_frames)
        last_step_us = res.step_us
    assert results[-1][0].mode is Mode.NORMAL


_int = st.integers(-(2**40), 2**40)
_step_us = st.one_of(st.floats(-1e7, 1e7), st.integers(-10**6, 10**6))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_int, st.sampled_from(list(EcuMode)) | _int, _int, _int, _int,
                          _step_us), min_size=1, max_size=20))
def test_int_status_encoder_equals_codec_status_encoder(rows) -> None:
    """Every field saturated (cycle counter wrapped) as dbc.StatusEncoder does, incl. the
    exact range edges hypothesis reaches and far beyond."""
    ref, fast = dbc.StatusEncoder(), IntStatusEncoder()
    for row in rows * 2:
        same_frames(ref.encode(EcuStatus(*row)), fast.encode(*row))


@pytest.mark.parametrize("field", range(6))
def test_int_status_encoder_at_each_signal_edge(field: int) -> None:
    sig = {s.field: s for s in status_specs()[0].signals}[
        ("cycle_counter", "mode", "overrun_count", "solver_status", "solver_iterations",
         "step_time_us")[field]]
    scale = sig.scale
    for raw in (sig.raw_min - 1, sig.raw_min, sig.raw_max, sig.raw_max + 1):
        for v in ((raw * scale, (raw + 0.5) * scale, (raw - 0.5) * scale) if field == 5
                  else (raw,)):
            row = [0, 0, 0, 0, 0, 0.0]
            row[field] = v
            same_frames(dbc.StatusEncoder().encode(EcuStatus(*row)),
                        IntStatusEncoder().encode(*row))


def test_int_status_encoder_refuses_a_non_finite_step_time() -> None:
    for v in (math.nan, math.inf):
        with pytest.raises(ValueError, match="StepTime"):
            IntStatusEncoder().encode(0, 0, 0, 0, 0, v)
