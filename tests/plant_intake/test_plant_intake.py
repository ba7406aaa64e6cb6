"""The plant's actuator intake: E2E first, then raw-unit limits, then the timeout fail-safe.

Oracle: the raw limits of Table I in CAN integers (dbc.limits): exactly at the limit is
applied, one LSB beyond is rejected and counted; a corrupted frame is an E2E reject. The
dbc receiver needs a counter reference first (resync rule of dbc/receivers.py): each test
starts with a reference frame of counter 14 that is not applied.
"""

from __future__ import annotations

import numpy as np
import pytest

from dbc import limits
from dbc.codec import frame_from_raw
from plant.intake import CommandIntake


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def torque_frame(fl: int, fr: int, counter: int):
    return frame_from_raw("TorqueCmd_F", {"TrqDem_FL": fl, "TrqDem_FR": fr}, counter)


def steer_frame(fl: int, fr: int, counter: int):
    return frame_from_raw("SteerCmd_F", {"StrDem_FL": fl, "StrDem_FR": fr}, counter)


def with_reference(intake: CommandIntake, frame) -> CommandIntake:
    """Feed the counter reference (counter 14, just before 0): never applied."""
    assert not intake.feed(frame)
    assert intake.commands_applied == 0 and intake.last_valid_s is None
    return intake


@pytest.mark.parametrize("sign", [1, -1])
def test_torque_rate_limit_exact_passes_one_lsb_more_fails(sign: int) -> None:
    clock = Clock()
    intake = with_reference(CommandIntake(clock=clock), torque_frame(0, 0, 14))
    assert intake.feed(torque_frame(0, 0, 0))
    clock.t = 0.01
    step = sign * limits.TORQUE_RATE_RAW
    assert intake.feed(torque_frame(step, 0, 1))
    assert intake.torque_nm[0] == pytest.approx(sign * 500.0)
    clock.t = 0.02
    assert not intake.feed(torque_frame(2 * step + sign, 0, 2))
    assert intake.limit_violations["rate"] == 1
    assert intake.torque_nm[0] == pytest.approx(sign * 500.0)  # the rejected frame left no trace


@pytest.mark.parametrize("sign", [1, -1])
def test_steer_magnitude_limit_exact_passes_one_lsb_more_fails(sign: int) -> None:
    clock = Clock()
    intake = with_reference(CommandIntake(clock=clock), steer_frame(0, 0, 14))
    top = sign * limits.STEER_MAX_RAW
    assert intake.feed(steer_frame(top - sign * 50, 0, 0))  # no reference yet: magnitude only
    clock.t = 0.01
    assert intake.feed(steer_frame(top, 0, 1))
    assert intake.steer_rad[0] == pytest.approx(sign * np.radians(35.0))
    clock.t = 0.02
    assert not intake.feed(steer_frame(top + sign, 0, 2))
    assert intake.limit_violations["magnitude"] == 1


def test_corrupted_frame_is_an_e2e_reject_not_a_limit_violation() -> None:
    intake = CommandIntake(clock=Clock())
    frame = torque_frame(100, 0, 0)
    frame.data[0] ^= 0xFF  # CRC byte
    assert not intake.feed(frame)
    assert sum(intake.receiver.rejects.values()) == 1
    assert sum(intake.limit_violations.values()) == 0


def test_command_timeout_ramps_torque_at_rate_limit_and_holds_steer() -> None:
    clock = Clock()
    intake = with_reference(CommandIntake(timeout_s=0.05, clock=clock), torque_frame(0, 0, 14))
    intake.feed(torque_frame(limits.TORQUE_RATE_RAW, -limits.TORQUE_RATE_RAW, 0))
    actual = np.array([0.1, 0.1, 0.0, 0.0])

    def actual_steer() -> np.ndarray:
        return actual

    clock.t = 0.05
    torque, steer = intake.demands(actual_steer, 0.01)
    assert not intake.failsafe and torque[0] == pytest.approx(500.0)
    clock.t = 0.0501
    torque, steer = intake.demands(actual_steer, 0.01)
    assert intake.failsafe and intake.failsafe_entries == 1
    assert torque[0] == pytest.approx(0.0) and torque[1] == pytest.approx(0.0)
    np.testing.assert_array_equal(steer, actual)


def test_after_a_lost_frame_the_allowance_is_two_periods_exactly() -> None:
    """Rate = per 10 ms: 20 ms after the last accepted frame, 2 steps pass, 2 steps + 1 LSB fail."""
    clock = Clock()
    intake = with_reference(CommandIntake(clock=clock), torque_frame(0, 0, 14))
    assert intake.feed(torque_frame(0, 0, 0))
    clock.t = 0.02  # the frame of 0.01 was lost
    assert not intake.feed(torque_frame(2 * limits.TORQUE_RATE_RAW + 1, 0, 2))
    assert intake.limit_violations["rate"] == 1
    # The rejected frame moved nothing: the same counter, within the allowance, passes.
    assert intake.feed(torque_frame(2 * limits.TORQUE_RATE_RAW, 0, 2))


@pytest.mark.parametrize("gap_periods", [6, 12, 50])
def test_recovery_after_a_command_loss_beyond_the_timeout(gap_periods: int) -> None:
    """The ECU ramps its steering at the full rate while its frames are lost for longer than
    the 50 ms timeout: the actuators fail safe; when frames resume, the first one only
    sets the counter reference, the next is accepted with the allowance of all the
    periods since the last accepted frame (no cap) and ends the fail-safe; one LSB more
    than that allowance is a rate violation. Oracle: Table I rates x elapsed periods."""
    clock = Clock()
    intake = with_reference(CommandIntake(clock=clock), steer_frame(0, 0, 14))
    assert intake.feed(steer_frame(0, 0, 0))
    clock.t = 0.01 * gap_periods
    intake.demands(lambda: np.zeros(4), 0.01)
    assert intake.failsafe
    counter = gap_periods % 15
    assert not intake.feed(steer_frame(0, 0, counter))  # resync reference
    clock.t = 0.01 * (gap_periods + 1)
    allowance = (gap_periods + 1) * limits.STEER_RATE_RAW  # 350, 650, 2550 raw
    assert not intake.feed(steer_frame(allowance + 1, 0, (counter + 1) % 15))
    assert intake.limit_violations["rate"] == 1 and intake.failsafe
    assert intake.feed(steer_frame(allowance, 0, (counter + 2) % 15))
    intake.demands(lambda: np.zeros(4), 0.01)
    assert not intake.failsafe
    assert intake.steer_rad[0] == pytest.approx(np.radians(allowance * limits.STEER_LSB_DEG))


def test_fresh_intake_demands_zero_on_four_wheels_and_is_not_failsafe() -> None:
    intake = CommandIntake(clock=Clock())
    torque, steer = intake.demands(lambda: np.ones(4), 0.01)
    assert torque.tolist() == [0.0] * 4 and steer.tolist() == [0.0] * 4
    assert intake.failsafe is False and intake.failsafe_entries == 0
    assert intake.commands_applied == 0


def test_non_command_frames_are_not_seen_by_the_receiver() -> None:
    """A sensor frame or an unknown ID on the plant's bus changes nothing and is no E2E
    reject (the ECU's sensor traffic is always on the same bus)."""
    intake = CommandIntake(clock=Clock())
    sensor = frame_from_raw("IMU_Accel", {"Ax": 0, "Ay": 0, "Az": 0}, 0)
    unknown = frame_from_raw("IMU_Accel", {"Ax": 0, "Ay": 0, "Az": 0}, 0)
    unknown.arbitration_id = 0x7FF
    assert intake.feed(sensor) is False and intake.feed(unknown) is False
    assert intake.receiver.rejects == {} and intake.receiver.ignored == 0


def test_commands_applied_counts_accepted_frames() -> None:
    clock = Clock()
    intake = with_reference(CommandIntake(clock=clock), torque_frame(0, 0, 14))
    for k in range(3):
        clock.t = 0.01 * k
        assert intake.feed(torque_frame(0, 0, k))
    assert intake.commands_applied == 3


@pytest.mark.parametrize(("dt_s", "first", "second"),
                         [(0.01, [500.0, 0.0], [0.0, 0.0]), (0.005, [750.0, 50.0], [500.0, 0.0])])
def test_failsafe_ramp_follows_the_rate_per_elapsed_time(dt_s, first, second) -> None:
    """From 1000 and -300 Nm the fail-safe removes 500 Nm per 10 ms of elapsed time and
    stops at exactly 0 (never overshoots to the other sign)."""
    clock = Clock()
    intake = with_reference(CommandIntake(timeout_s=0.05, clock=clock), torque_frame(0, 0, 14))
    assert intake.feed(torque_frame(10000, -3000, 0))
    clock.t = 0.06
    torque, _ = intake.demands(lambda: np.zeros(4), dt_s)
    assert torque[:2].tolist() == pytest.approx([first[0], -first[1]], abs=1e-9)
    torque, _ = intake.demands(lambda: np.zeros(4), dt_s)
    assert torque[:2].tolist() == pytest.approx([second[0], -second[1]], abs=1e-9)
    assert np.all(np.sign(torque[:2]) * np.array([1, -1]) >= 0)
