"""The ECU's command-feedback monitor (ecu/safety/feedback.py) at its exact boundaries.

Oracles: the stated tolerances and persistence counts (100 Nm, 1.0 deg; DEGRADED after 3,
SAFE after 10 consecutive mismatch cycles); the plant's own actuator model
(``plant.actuators``, a second implementation of the lag + rate-limit dynamics the
monitor's hull rule reasons about): any time constant from ideal to the slowest
calibrated one, with or without the rate limit, never raises a mismatch; the
mode machine's documented transitions (ecu/modes.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dbc import limits
from dbc.codec import frame_from_raw
from ecu.modes import Mode, ModeMachine
from ecu.safety.feedback import FAULT, OK, SUSPECT, CommandFeedbackMonitor, FeedbackConfig
from plant.actuators import first_order_step

TOL_NM = 100.0
TOL_RAD = math.radians(1.0)


def _mon(torque: float = 0.0, steer: float = 0.0, cycles: int = 1) -> CommandFeedbackMonitor:
    mon = CommandFeedbackMonitor()
    for _ in range(cycles):
        mon.note_commands(np.full(4, torque), np.full(4, steer))
    return mon


def test_stated_thresholds() -> None:
    cfg = FeedbackConfig()
    assert cfg.torque_tol_nm == TOL_NM and cfg.steer_tol_rad == TOL_RAD
    assert (cfg.degraded_after_cycles, cfg.safe_after_cycles, cfg.window_cycles) == (3, 10, 50)


@pytest.mark.parametrize(("offset", "verdict_count"), [(TOL_NM, 0), (TOL_NM + 0.01, 1)])
def test_torque_tolerance_exact(offset: float, verdict_count: int) -> None:
    """Hull of the commands 200..300 Nm: 300 + 100 passes, 300 + 100.01 is a mismatch."""
    mon = _mon(200.0)
    mon.note_commands(np.full(4, 300.0), np.zeros(4))  # steer 0 after steer 0: hull {0}
    measured = np.array([300.0 + offset, 250.0, 200.0, 200.0 - 0.0])
    mon.check(measured, np.zeros(4), 0.0)
    assert mon.mismatch_cycles == verdict_count
    # below the hull the same
    mon2 = _mon(200.0)
    mon2.check(np.array([200.0 - offset, 200.0, 200.0, 200.0]), np.zeros(4), 0.0)
    assert mon2.mismatch_cycles == verdict_count


@pytest.mark.parametrize(("offset", "verdict_count"), [(TOL_RAD - 1e-12, 0), (TOL_RAD + 1e-6, 1)])
def test_steer_tolerance_exact(offset: float, verdict_count: int) -> None:
    mon = _mon(0.0, 0.1)
    steer = np.array([0.1, 0.1, 0.1 - offset, 0.1])
    mon.check(np.zeros(4), steer, 0.0)
    assert mon.mismatch_cycles == verdict_count


def test_persistence_degraded_at_3_safe_at_10_reset_by_one_healthy_cycle() -> None:
    mon = _mon()
    bad, good = np.full(4, 500.0), np.zeros(4)
    verdicts = [mon.check(bad, good, 0.0) for _ in range(9)]
    assert verdicts == [OK, OK, SUSPECT, SUSPECT, SUSPECT, SUSPECT, SUSPECT, SUSPECT, SUSPECT]
    assert mon.check(good, good, 0.0) == OK  # 9 in a row, then healthy: never SAFE
    assert mon.consecutive == 0
    verdicts = [mon.check(bad, good, 0.0) for _ in range(10)]
    assert verdicts[-2:] == [SUSPECT, FAULT]
    assert mon.mismatch_cycles == 19


def test_non_finite_report_is_a_mismatch() -> None:
    mon = _mon()
    mon.check(np.array([math.nan, 0, 0, 0]), np.zeros(4), 0.0)
    assert mon.mismatch_cycles == 1


def test_window_forgets_commands_older_than_50_cycles() -> None:
    mon = _mon(1000.0, cycles=1)
    for _ in range(49):
        mon.note_commands(np.zeros(4), np.zeros(4))
    assert mon.check(np.full(4, 1000.0), np.zeros(4), 0.0) == OK  # still in the hull
    mon.note_commands(np.zeros(4), np.zeros(4))  # the 1000 Nm command leaves the window
    mon.check(np.full(4, 1000.0), np.zeros(4), 0.0)
    assert mon.mismatch_cycles == 1


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    tau_fraction=st.floats(0.0, 1.0),
    use_lag=st.booleans(),
    use_rate=st.booleans(),
)
def test_a_sound_actuator_never_mismatches(seed: int, tau_fraction: float, use_lag: bool,
                                           use_rate: bool) -> None:
    """Random in-limit commands (chattering, ramps, reversals) through the plant's actuator
    model at 1 ms, sampled every 10 ms: any time constant up to the slowest calibrated one
    (steering 0.1 s; for torque the brake's 0.06 s), with or without the rate limit, stays
    within the hull rule."""
    rng = np.random.default_rng(seed)
    mon = CommandFeedbackMonitor()
    tau_t = max(1e-4, tau_fraction * 0.06)
    tau_s = max(1e-4, tau_fraction * 0.10)
    torque_u, steer_u = np.zeros(4), np.zeros(4)
    torque_y, steer_y = np.zeros(4), np.zeros(4)
    for _ in range(300):
        mon.note_commands(torque_u, steer_u)
        assert mon.check(torque_y, steer_y, 0.0) == OK
        assert mon.consecutive == 0
        torque_u = np.clip(torque_u + rng.uniform(-500, 500, 4), -1250, 1250)
        steer_u = np.clip(steer_u + rng.uniform(-1, 1, 4) * limits.STEER_RATE_RAD_PER_PERIOD,
                          -limits.STEER_MAX_RAD, limits.STEER_MAX_RAD)
        for _ in range(10):
            for w in range(4):
                torque_y[w] = first_order_step(torque_y[w], torque_u[w], tau_t, 50.0, 0.001,
                                               use_lag, use_rate)
                steer_y[w] = first_order_step(steer_y[w], steer_u[w], tau_s,
                                              math.radians(0.05), 0.001, use_lag, use_rate)
    assert mon.mismatch_cycles == 0


def _torque(fl: int, counter: int):
    return frame_from_raw("TorqueCmd_F", {"TrqDem_FL": fl, "TrqDem_FR": 0}, counter)


def test_own_echo_and_foreign_sender() -> None:
    mon = CommandFeedbackMonitor()
    own = _torque(100, 3)
    mon.note_sent(own)
    mon.heard(_torque(100, 3), 1.0)  # the same bytes: our own frame heard back
    assert (mon.own_echoes, mon.foreign_command_frames) == (1, 0)
    mon.heard(_torque(100, 4), 2.0)  # valid E2E, never sent by us
    bad = _torque(100, 5)
    bad.data[0] ^= 0xFF
    mon.heard(bad, 3.0)
    assert mon.foreign_command_frames == 2 and mon.foreign_command_frames_valid_e2e == 1
    assert mon.first_foreign_s == 2.0
    s = mon.summary()
    assert s["foreign_command_frames"] == 2 and s["own_command_echoes"] == 1


def test_echo_memory_is_the_last_8_frames_per_id() -> None:
    mon = CommandFeedbackMonitor()
    for c in range(9):
        mon.note_sent(_torque(c, c))
    mon.heard(_torque(0, 0), 0.0)  # the 9th-last frame is forgotten: counted as foreign
    mon.heard(_torque(1, 1), 0.0)
    assert (mon.foreign_command_frames, mon.own_echoes) == (1, 1)


def test_modes_feedback_degraded_then_safe_and_recovery_needs_agreement() -> None:
    m = ModeMachine()
    assert m.update(True, False) is Mode.NORMAL
    assert m.update(True, False, SUSPECT) is Mode.DEGRADED
    assert m.update(True, False, OK) is Mode.NORMAL
    assert m.update(True, False, FAULT) is Mode.SAFE
    assert m.first_safe_reason == "command_feedback"
    for _ in range(150):  # still mismatched: never healthy, stays SAFE
        assert m.update(True, False, SUSPECT) is Mode.SAFE
    for _ in range(99):
        assert m.update(True, False, OK) is Mode.SAFE
    assert m.update(True, False, OK) is Mode.NORMAL


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 50), st.data())
def test_compiled_excess_equals_numpy_hull(rows: int, data) -> None:
    """Oracle: the numpy hull excess (``_excess``, then ``max``) for any window, values
    inside, outside and exactly on the hull, and NaN or infinite reports."""
    from ecu.safety.feedback import _max_excess

    value = st.floats(-2000, 2000) | st.sampled_from([0.0, 100.0, -100.0])
    rare_nan = st.floats(-2000, 2000) | st.just(math.nan) if data.draw(st.booleans()) else value
    ring = np.array([[data.draw(value if r % 7 else rare_nan) for _ in range(4)]
                     for r in range(50)])
    measured = np.array([data.draw(value | st.sampled_from(
        [float(ring[0, 0]), math.nan, math.inf, -math.inf])) for _ in range(4)])
    mon = CommandFeedbackMonitor()
    mon._k = rows
    want = float(mon._excess(ring, measured).max())
    got = _max_excess(ring, rows, measured)
    assert (math.isnan(got) and math.isnan(want)) or got == want


_value = st.one_of(st.floats(-2000.0, 2000.0), st.just(math.nan), st.just(math.inf))
_wheels = st.lists(_value, min_size=4, max_size=4).map(np.array)
_cycle = st.tuples(_wheels, _wheels, st.one_of(st.none(), st.tuples(_wheels, _wheels)))


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 6), st.lists(_cycle, min_size=1, max_size=40))
def test_note_and_check_equals_note_commands_then_check(window: int, cycles) -> None:
    """Oracle: the readable pair ``note_commands`` + ``check`` on a second monitor, over
    windows short enough to wrap, NaN and infinite values included."""
    cfg = FeedbackConfig(window_cycles=window)
    ref, fast = CommandFeedbackMonitor(cfg), CommandFeedbackMonitor(cfg)
    for k, (sent_t, sent_s, measured) in enumerate(cycles):
        ref.note_commands(sent_t, sent_s)
        if measured is None:
            fast.note_commands(sent_t, sent_s)
            continue
        want = ref.check(measured[0], measured[1], 0.01 * k)
        assert fast.note_and_check(sent_t, sent_s, measured[0], measured[1], 0.01 * k) == want
        for name in ("consecutive", "mismatch_cycles", "first_mismatch_s", "_k"):
            assert getattr(fast, name) == getattr(ref, name), name
        for name in ("max_torque_excess_nm", "max_steer_excess_rad"):
            assert np.array_equal(getattr(fast, name), getattr(ref, name), equal_nan=True)
        assert np.array_equal(fast._torque, ref._torque, equal_nan=True)
        assert np.array_equal(fast._steer, ref._steer, equal_nan=True)


@pytest.mark.parametrize(("offset", "verdict_count"), [(TOL_NM, 0), (TOL_NM + 0.01, 1)])
def test_note_and_check_torque_tolerance_exact(offset: float, verdict_count: int) -> None:
    """The fused call at the torque boundary: hull 200..300 Nm, 300 + 100 passes."""
    mon = _mon(200.0)
    measured = np.array([300.0 + offset, 250.0, 200.0, 200.0])
    mon.note_and_check(np.full(4, 300.0), np.zeros(4), measured, np.zeros(4), 0.0)
    assert mon.mismatch_cycles == verdict_count


def test_note_and_check_persistence_safe_at_the_10th_cycle() -> None:
    mon = _mon(0.0)
    verdicts = [mon.note_and_check(np.zeros(4), np.zeros(4), np.full(4, TOL_NM + 1.0),
                                   np.zeros(4), 0.0) for _ in range(10)]
    assert verdicts == [OK, OK, SUSPECT] + [SUSPECT] * 6 + [FAULT]
