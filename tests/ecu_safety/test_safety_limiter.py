"""Limiter at the exact raw boundaries, non-finite handling, safe state and re-anchoring.

Oracle: the raw-unit limits of dbc.limits (Table I in LSBs): an output step of exactly the
rate/magnitude limit is passed unchanged, a demand one LSB beyond is clamped to the limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dbc import limits
from dbc.types import Commands
from ecu.safety import Limiter

LSB_NM = limits.TORQUE_LSB_NM
LSB_RAD = math.radians(limits.STEER_LSB_DEG)


def _tq(v: float) -> list[float]:
    return [v, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("sign", [1, -1])
def test_torque_rate_boundary(sign: int) -> None:
    """From 0: exactly 500 Nm passes unchanged; 500.1 Nm is clamped to 500 Nm."""
    lim = Limiter()
    out = lim.apply(_tq(sign * 500.0), np.zeros(4))
    assert lim.torque_raw[0] == sign * 5000 and out.torque_nm[0] == sign * 500.0
    lim = Limiter()
    lim.apply(_tq(sign * (500.0 + LSB_NM)), np.zeros(4))
    assert lim.torque_raw[0] == sign * 5000


@pytest.mark.parametrize("sign", [1, -1])
def test_torque_magnitude_boundary(sign: int) -> None:
    """Anchored at 1000 Nm: 1250 Nm passes; 1250.1 Nm is clamped to 1250 Nm."""
    lim = Limiter()
    lim.reset(torque_nm=_tq(sign * 1000.0))
    lim.apply(_tq(sign * 1250.0), np.zeros(4))
    assert lim.torque_raw[0] == sign * 12500
    lim.reset(torque_nm=_tq(sign * 1000.0))
    lim.apply(_tq(sign * (1250.0 + LSB_NM)), np.zeros(4))
    assert lim.torque_raw[0] == sign * 12500


@pytest.mark.parametrize("sign", [1, -1])
def test_steer_rate_and_magnitude_boundary(sign: int) -> None:
    """0.5 deg per period passes, 0.51 deg is clamped; 35 deg passes, 35.01 deg is clamped."""
    lim = Limiter()
    lim.apply(np.zeros(4), [sign * math.radians(0.5), 0, 0, 0])
    assert lim.steer_raw[0] == sign * 50
    lim = Limiter()
    lim.apply(np.zeros(4), [sign * (math.radians(0.5) + LSB_RAD), 0, 0, 0])
    assert lim.steer_raw[0] == sign * 50
    lim.reset(steer_rad=[sign * math.radians(34.8), 0, 0, 0])
    lim.apply(np.zeros(4), [sign * math.radians(35.0), 0, 0, 0])
    assert lim.steer_raw[0] == sign * 3500
    lim.reset(steer_rad=[sign * math.radians(34.8), 0, 0, 0])
    out = lim.apply(np.zeros(4), [sign * (math.radians(35.0) + LSB_RAD), 0, 0, 0])
    assert lim.steer_raw[0] == sign * 3500
    assert out.steer_rad[0] == limits.steer_raw_to_rad(sign * 3500)


def test_rounding_is_the_codecs() -> None:
    """Half-LSB demands round exactly as the encoder rounds (dbc.limits.torque_nm_to_raw)."""
    lim = Limiter()
    demand = [0.05, 0.15, -0.25, 0.26]
    lim.apply(demand, np.zeros(4))
    assert lim.torque_raw == [limits.torque_nm_to_raw(v) for v in demand]
    assert lim.torque_raw[2:] == [-2, 3]  # -2.5 -> -2 (half-even), 2.6 -> 3


def test_non_finite_torque_ramps_to_zero_and_steer_holds() -> None:
    """NaN/inf torque -> toward 0 at the rate limit; NaN/inf steer -> hold; all outputs finite."""
    lim = Limiter()
    lim.reset(torque_nm=[1200.0, -1200.0, 700.0, 0.0], steer_rad=np.radians([10, -10, 3, 0]))
    out = lim.apply([math.nan, math.inf, -math.inf, math.nan],
                    [math.nan, math.inf, -math.inf, math.nan])
    assert list(out.torque_nm) == [700.0, -700.0, 200.0, 0.0]
    assert lim.steer_raw == [1000, -1000, 300, 0]
    assert np.all(np.isfinite(out.torque_nm)) and np.all(np.isfinite(out.steer_rad))
    assert lim.non_finite_inputs == 8


def test_huge_finite_demands_saturate() -> None:
    """1e300 and -1e300 behave like any demand beyond the limit."""
    lim = Limiter()
    lim.apply([1e300, -1e300, 0, 0], [1e300, -1e300, 0, 0])
    assert lim.torque_raw[:2] == [5000, -5000] and lim.steer_raw[:2] == [50, -50]


def test_safe_output_ramps_torque_and_holds_steer() -> None:
    """Safe state: 1250 Nm reaches 0 in three periods at 500 Nm each; steering held."""
    lim = Limiter()
    lim.reset(torque_nm=[1250.0, -300.0, 0, 0], steer_rad=np.radians([5, 0, 0, 0]))
    seq = [lim.safe_output().torque_nm[:2].tolist() for _ in range(4)]
    assert seq == [[750.0, 0.0], [250.0, 0.0], [0.0, 0.0], [0.0, 0.0]]
    assert lim.steer_raw[0] == 500


def test_reset_anchors_clamps_and_defaults() -> None:
    """reset(measured) anchors the rate window; beyond-limit and NaN measurements anchor at the
    limit and at 0; reset() returns to all-zero."""
    lim = Limiter()
    lim.reset(torque_nm=[2000.0, math.nan, -1250.04, 0], steer_rad=np.radians([40, 0, 0, 0]))
    assert lim.torque_raw == [12500, 0, -12500, 0] and lim.steer_raw[0] == 3500
    lim.reset()
    assert lim.torque_raw == [0] * 4 and lim.steer_raw == [0] * 4


def test_accepts_commands_object_and_rejects_bad_shape() -> None:
    """apply(Commands) is the same as apply(torque, steer); wrong shapes raise."""
    a, b = Limiter(), Limiter()
    c = Commands(torque_nm=np.array([100.0, 0, 0, 0]), steer_rad=np.zeros(4))
    assert a.apply(c).torque_nm.tolist() == b.apply(c.torque_nm, c.steer_rad).torque_nm.tolist()
    with pytest.raises(ValueError):
        a.apply(np.zeros(3), np.zeros(4))


def test_bus_values_equal_the_codec_conversion_for_every_raw_value() -> None:
    """Oracle: dbc.limits' raw -> SI conversions, for every raw value within the limits
    (exhaustive): the limiter's vectorised conversion is the same double."""
    lim = Limiter()
    for raws, field, conv in (
        (range(-limits.TORQUE_MAX_RAW, limits.TORQUE_MAX_RAW + 1), "torque_nm",
         limits.torque_raw_to_nm),
        (range(-limits.STEER_MAX_RAW, limits.STEER_MAX_RAW + 1), "steer_rad",
         limits.steer_raw_to_rad),
    ):
        raws = list(raws)
        for k in range(0, len(raws) - 3, 4):
            chunk = raws[k:k + 4]
            if field == "torque_nm":
                lim.torque_raw = list(chunk)
            else:
                lim.steer_raw = list(chunk)
            got = getattr(lim.output, field).tolist()
            assert got == [conv(r) for r in chunk]


def test_apply_equals_the_rule_by_rule_reference() -> None:
    """Oracle: ``apply_reference`` (one helper call per rule) on random demand sequences
    with non-finite, far out-of-range, half-LSB and exact-limit values."""
    rng = np.random.default_rng(12)
    fast, ref = Limiter(), Limiter()
    special = [np.nan, np.inf, -np.inf, 1e12, -1e12, 0.05, -0.25, 1250.0, -1250.04, 2e3]
    for _ in range(3000):
        tq = rng.uniform(-1600.0, 1600.0, 4)
        st = rng.uniform(-0.8, 0.8, 4)
        for a, scale in ((tq, 1.0), (st, 1e-3)):
            for i in np.flatnonzero(rng.random(4) < 0.15):
                a[i] = rng.choice(special) * scale
        got, want = fast.apply(tq, st), ref.apply_reference(tq, st)
        assert got.torque_nm.tolist() == want.torque_nm.tolist()
        assert got.steer_rad.tolist() == want.steer_rad.tolist()
        assert fast.torque_raw == ref.torque_raw and fast.steer_raw == ref.steer_raw
        assert all(type(r) is int for r in fast.torque_raw + fast.steer_raw)
    assert fast.non_finite_inputs == ref.non_finite_inputs > 0
