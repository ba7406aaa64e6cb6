"""The limiter's compiled step (``Limiter.apply``) against its readable rules.

Oracle: ``Limiter.apply_reference`` (one ``dbc.limits`` helper call per rule, Python ints)
and ``dbc.limits``' raw <-> SI conversions. Exhaustive over every raw target one LSB
beyond the rounding bound, every half-LSB tie, the rate window exactly at and one LSB
over from several anchors, the pre-clamps and non-finite values; property-based over
arbitrary doubles and sequences of steps, safe-state periods and re-anchors.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dbc import limits
from ecu.safety import Limiter
from ecu.safety.limiter import _DEG2RAD, _RAD2DEG

TMAX, TRATE = limits.TORQUE_MAX_RAW, limits.TORQUE_RATE_RAW
SMAX, SRATE = limits.STEER_MAX_RAW, limits.STEER_RATE_RAW


def _pair(torque_raw: list[int], steer_raw: list[int]) -> tuple[Limiter, Limiter]:
    fast, ref = Limiter(), Limiter()
    for lim in (fast, ref):
        lim.torque_raw, lim.steer_raw = list(torque_raw), list(steer_raw)
    return fast, ref


def _same(fast: Limiter, ref: Limiter, tq: list[float], st_: list[float]) -> None:
    """One step of each; outputs bit for bit, raw states and counters equal."""
    got, want = fast.apply(tq, st_), ref.apply_reference(tq, st_)
    assert got.torque_nm.tobytes() == want.torque_nm.tobytes(), (tq, got, want)
    assert got.steer_rad.tobytes() == want.steer_rad.tobytes(), (st_, got, want)
    assert fast.torque_raw == ref.torque_raw and fast.steer_raw == ref.steer_raw
    assert fast.non_finite_inputs == ref.non_finite_inputs
    assert fast.output is got  # the step's commands are the limiter's output, built once


def _demands(lsb_si, bound: int, rate: int, max_raw: int) -> list[float]:
    """SI demands at every raw value from one LSB beyond -bound to one beyond +bound and
    at every half-LSB tie between them; one ulp either side of each tie near the rate
    windows of the anchors and near the magnitude limit and the bound (the rounding's
    decision points where they decide the limit)."""
    near = {a + d for a in ANCHORS(max_raw, rate) for d in range(-rate - 2, rate + 3)}
    near |= {s * m + d for s in (1, -1) for m in (max_raw, bound) for d in range(-2, 3)}
    out = []
    for r in range(-bound - 1, bound + 2):
        tie = lsb_si(r + 0.5)
        out += [lsb_si(r), tie]
        if r in near or r + 1 in near:
            out += [math.nextafter(tie, -math.inf), math.nextafter(tie, math.inf)]
    return out


def ANCHORS(max_raw: int, rate: int) -> list[int]:  # noqa: N802
    """The four wheels' references: 0, both limits and one LSB short of the rate."""
    return [0, max_raw, -max_raw, rate - 1]


def _torque_si(r: float) -> float:
    return r * limits.TORQUE_LSB_NM


def _steer_si(r: float) -> float:
    return math.radians(r * limits.STEER_LSB_DEG)


def test_every_torque_target_and_tie_from_four_anchors() -> None:
    """Every raw torque target from one LSB beyond minus the rounding bound (2 x max) to
    one beyond plus it, and its half-LSB ties, each on four wheels anchored at 0, +-max
    and rate - 1: the rate window (exactly at the rate and one LSB over), the magnitude
    limit and the bound all decided as the rules decide them; also the pre-clamp."""
    values = _demands(_torque_si, 2 * TMAX, TRATE, TMAX)
    values += [1e9, -1e9, math.nextafter(1e9, math.inf), -math.nextafter(1e9, math.inf)]
    anchors = ANCHORS(TMAX, TRATE)
    fast, ref = _pair(anchors, [0] * 4)
    for v in values:
        fast.torque_raw = ref.torque_raw = anchors
        _same(fast, ref, [v] * 4, [0.0] * 4)


def test_every_steer_target_and_tie_from_four_anchors() -> None:
    """The same for every raw steering target (0.01 deg LSB, the radian demand)."""
    values = _demands(_steer_si, 2 * SMAX, SRATE, SMAX)
    values += [1e3, -1e3, math.nextafter(1e3, math.inf), -math.nextafter(1e3, math.inf)]
    anchors = ANCHORS(SMAX, SRATE)
    fast, ref = _pair([0] * 4, anchors)
    for v in values:
        fast.steer_raw = ref.steer_raw = anchors
        _same(fast, ref, [0.0] * 4, [v] * 4)


@pytest.mark.parametrize("sign", [1, -1])
def test_rate_and_magnitude_limits_exactly_and_one_lsb_over(sign: int) -> None:
    """Oracle: Table I in LSBs. From prev, exactly prev + rate passes and one LSB more is
    clamped to prev + rate; at max - 1 LSB, max passes and max + 1 LSB is clamped to max;
    the same in the compiled step and the rule-by-rule reference."""
    cases = (  # (torque anchor, torque target, expected) in raw
        (0, TRATE, TRATE), (0, TRATE + 1, TRATE), (100, 100 + TRATE, 100 + TRATE),
        (100, 101 + TRATE, 100 + TRATE), (TMAX - 1, TMAX, TMAX), (TMAX - 1, TMAX + 1, TMAX),
        (TMAX - TRATE, TMAX + 1, TMAX),
    )
    for anchor, target, want in cases:
        fast, ref = _pair([sign * anchor] * 4, [0] * 4)
        _same(fast, ref, [_torque_si(sign * target)] * 4, [0.0] * 4)
        assert fast.torque_raw == [sign * want] * 4
    cases = ((0, SRATE, SRATE), (0, SRATE + 1, SRATE), (-20, SRATE - 20, SRATE - 20),
             (-20, SRATE - 19, SRATE - 20), (SMAX - 1, SMAX, SMAX), (SMAX - 1, SMAX + 1, SMAX))
    for anchor, target, want in cases:
        fast, ref = _pair([0] * 4, [sign * anchor] * 4)
        _same(fast, ref, [0.0] * 4, [_steer_si(sign * target)] * 4)
        assert fast.steer_raw == [sign * want] * 4


def test_non_finite_and_none_elements() -> None:
    """NaN, +-inf and a None element (numpy's float conversion makes it NaN): torque ramps
    toward 0 at the rate limit, steering holds, each element counted; a missing argument
    or a wrong size raises ValueError, in both forms."""
    fast, ref = _pair([TMAX, -TMAX, 3, -TRATE - 1], [SMAX, -SMAX, 7, 0])
    bad = [math.nan, math.inf, -math.inf, None]
    for _ in range(2):
        _same(fast, ref, bad, bad)
    assert fast.torque_raw == [TMAX - 2 * TRATE, -TMAX + 2 * TRATE, 0, 0]
    assert fast.steer_raw == [SMAX, -SMAX, 7, 0]
    assert fast.non_finite_inputs == 16
    _same(fast, ref, bad, bad)
    assert fast.torque_raw == [0, 0, 0, 0]
    for lim_apply in (Limiter().apply, Limiter().apply_reference):
        with pytest.raises(ValueError):
            lim_apply(None, np.zeros(4))
        with pytest.raises(ValueError):
            lim_apply(np.zeros(4), None)
        with pytest.raises(ValueError):
            lim_apply(np.zeros(5), np.zeros(4))


def test_bus_values_of_every_raw_value_through_the_compiled_step() -> None:
    """Oracle: dbc.limits.torque_raw_to_nm / steer_raw_to_rad for every raw value within
    the limits (exhaustive): a demand of exactly the reference's value (torque) or a held
    angle (steering, NaN demand) leaves the reference and gives the codec's double."""
    lim = Limiter()
    for r0 in range(-TMAX, TMAX + 1, 4):
        chunk = [min(r, TMAX) for r in range(r0, r0 + 4)]
        lim.torque_raw = chunk
        out = lim.apply([limits.torque_raw_to_nm(r) for r in chunk], [math.nan] * 4)
        assert lim.torque_raw == chunk
        assert out.torque_nm.tolist() == [limits.torque_raw_to_nm(r) for r in chunk]
    for r0 in range(-SMAX, SMAX + 1, 4):
        chunk = [min(r, SMAX) for r in range(r0, r0 + 4)]
        lim.steer_raw = chunk
        out = lim.apply(np.zeros(4), [math.nan] * 4)
        assert lim.steer_raw == chunk
        assert out.steer_rad.tolist() == [limits.steer_raw_to_rad(r) for r in chunk]


ANY = st.floats(allow_nan=True, allow_infinity=True)
NEAR = st.one_of(st.floats(-3000.0, 3000.0), st.floats(-1.5, 1.5), ANY,
                 st.integers(-2 * TMAX - 2, 2 * TMAX + 2).map(lambda r: (r + 0.5) * 0.1))
FOUR = st.lists(NEAR, min_size=4, max_size=4)
STEP = st.one_of(
    st.tuples(st.just("apply"), FOUR, FOUR),
    st.tuples(st.just("safe"), st.none(), st.none()),
    st.tuples(st.just("reset"), FOUR, FOUR),
)


@settings(max_examples=300, deadline=None)
@given(steps=st.lists(STEP, min_size=1, max_size=40))
def test_compiled_step_equals_the_rules_on_any_sequence(steps: list) -> None:
    """Property: over any sequence of demands (any doubles), safe-state periods and
    re-anchors, the compiled step and the rule-by-rule reference stay equal, and every
    output lies within the magnitude limit and one period's rate of the one before."""
    fast, ref = Limiter(), Limiter()
    for kind, a, b in steps:
        before = fast.torque_raw + fast.steer_raw
        if kind == "apply":
            _same(fast, ref, a, b)
        elif kind == "safe":
            assert fast.safe_output().torque_nm.tobytes() == ref.safe_output().torque_nm.tobytes()
        else:
            fast.reset(a, b)
            ref.reset(a, b)
            assert fast.torque_raw == ref.torque_raw and fast.steer_raw == ref.steer_raw
            continue
        after = fast.torque_raw + fast.steer_raw
        for i, (p, r) in enumerate(zip(before, after, strict=True)):
            mx, rate = (TMAX, TRATE) if i < 4 else (SMAX, SRATE)
            assert limits.check_command_raw(r, p, mx, rate) is None


@settings(max_examples=500, deadline=None)
@given(x=ANY)
def test_degree_factors_are_maths(x: float) -> None:
    """The compiled step's factors reproduce math.degrees / math.radians bit for bit."""
    for got, want in ((x * _RAD2DEG, math.degrees(x)), (x * _DEG2RAD, math.radians(x))):
        assert got == want or (math.isnan(got) and math.isnan(want))
