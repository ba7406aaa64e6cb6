"""The codec's integer bit packer against cantools' own encode/decode.

Oracle: cantools ``Message.encode``/``decode`` with scaling off, over random in-range raw
values of every message (the fast path must produce byte-identical frames).
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from dbc.codec import _pack_fast, command_specs, frame_from_raw, sensor_specs, status_specs

SPECS = [*sensor_specs(), *command_specs(), *status_specs()]


@st.composite
def frame_raw(draw):
    spec = draw(st.sampled_from(SPECS))
    raw = [draw(st.integers(s.raw_min, s.raw_max)) for s in spec.signals]
    return spec, raw, draw(st.integers(0, 14))


@settings(max_examples=400, deadline=None)
@given(frame_raw())
def test_fast_pack_equals_cantools(case) -> None:
    """Same bytes as cantools (CRC included), and cantools decodes the same raw values."""
    spec, raw, counter = case
    fast = _pack_fast(spec, raw, counter)
    named = {s.name: r for s, r in zip(spec.signals, raw, strict=True)}
    ref = frame_from_raw(spec.name, named, counter)
    assert bytes(fast.data) == bytes(ref.data)
    dec = spec.message.decode(bytes(fast.data), decode_choices=False, scaling=False)
    assert [dec[s.name] for s in spec.signals] == raw and dec["Counter"] == counter


# --- the fused encoder against its reference (_to_raw per signal, then _pack_fast) ---------
_VALUE = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.floats(-1e4, 1e4)


def _outcome(frame, k, spec, value):
    try:
        m = frame(k, spec, value)
    except ValueError as exc:
        return ("error", str(exc))
    return (m.arbitration_id, bytes(m.data), m.dlc, m.is_extended_id)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_fused_encoder_equals_reference(data) -> None:
    """Byte-identical frames, or the same ValueError, for any value: in range, saturated
    (sensors), out of range (commands), non-finite, and headings to be wrapped."""
    import numpy as np

    from dbc import CommandEncoder, Commands, SensorEncoder, Sensors
    from dbc.codec import StatusEncoder
    from dbc.types import EcuMode, EcuStatus

    arr = lambda: np.array([data.draw(_VALUE) for _ in range(4)])  # noqa: E731
    sens = Sensors(**{k: data.draw(_VALUE) for k in (
        "ax_mps2", "ay_mps2", "az_mps2", "yaw_rate_rad_s", "roll_rate_rad_s",
        "pitch_rate_rad_s", "roll_rad", "pitch_rad", "heading_rad", "vx_mps", "vy_mps", "x_m",
        "y_m")}, wheel_speed_rad_s=arr(), steer_rad=arr(), susp_travel_m=arr(),
        torque_nm=arr(), wheel_load_n=arr())
    cmds = Commands(torque_nm=arr(), steer_rad=arr())
    status = EcuStatus(cycle_counter=data.draw(st.integers(0, 10**6)),
                       mode=data.draw(st.sampled_from(list(EcuMode))),
                       overrun_count=data.draw(st.integers(0, 10**4)),
                       solver_status=data.draw(st.integers(-10, 1)),
                       solver_iterations=data.draw(st.integers(0, 300)),
                       step_time_us=data.draw(st.floats(0, 1e6)))
    for cls, value in ((SensorEncoder, sens), (CommandEncoder, cmds), (StatusEncoder, status)):
        fast, ref = cls(), cls()
        for _ in range(2):  # the alive counter advances alike
            for k, spec in enumerate(fast._specs):
                got = _outcome(fast._frame, k, spec, value)
                want = _outcome(ref._frame_reference, k, spec, value)
                assert got == want, spec.name


# --- the compiled decoders against their reference and against cantools -------------------
@st.composite
def frame_word(draw):
    """A message and any bit pattern of its length (raw values in and out of range)."""
    spec = draw(st.sampled_from(SPECS))
    return spec, draw(st.integers(0, (1 << (8 * spec.length)) - 1))


@settings(max_examples=500, deadline=None)
@given(frame_word(), st.booleans())
def test_compiled_decoder_equals_reference_and_cantools(case, good_crc) -> None:
    """Oracles: crccheck's CRC over Data ID + payload for the "crc" verdict; the readable
    decoder (bit-identical values, "range" exactly when it gives None); cantools' scaled
    decode of the same bytes for the values."""
    import math

    from crccheck.crc import Crc8SaeJ1850

    from dbc.codec import _decode_reference, _frame_decoder

    spec, word = case
    data = bytearray(word.to_bytes(spec.length, "little"))
    crc = Crc8SaeJ1850.calc(bytes((spec.data_id & 0xFF, spec.data_id >> 8)) + data[1:])
    if good_crc:
        data[0] = crc
    word = int.from_bytes(data, "little")
    got = _frame_decoder(spec.name)(data)
    if data[0] != crc:
        assert got == "crc"
        return
    if data[1] & 0x0F == 15:
        assert got == "counter"
        return
    want = _decode_reference(spec, word)
    if want is None:
        assert got == "range"
        return
    assert got == (data[1] & 0x0F, want)
    raw = spec.message.decode(bytes(data), decode_choices=False, scaling=False)
    assert all(s.raw_min <= raw[s.name] <= s.raw_max for s in spec.signals)
    scaled = spec.message.decode(bytes(data), decode_choices=False, scaling=True)
    for sig, v in zip(spec.signals, got[1], strict=True):
        ref = math.radians(scaled[sig.name]) if sig.degrees else scaled[sig.name]
        assert math.isclose(v, ref, rel_tol=1e-12, abs_tol=1e-12), sig.name


def test_decode_reference_flags_out_of_range_raw() -> None:
    """The reference decoder accepts each signal's raw values at the DBC range limits and
    gives None one LSB beyond them, where the signal's bits can hold that value (oracle:
    the DBC [min|max])."""
    from dbc.codec import _decode_reference

    for spec in SPECS:
        for k, sig in enumerate(spec.signals):
            lo_bits = -(1 << (sig.length - 1)) if sig.signed else 0
            hi_bits = (1 << (sig.length - 1)) - 1 if sig.signed else (1 << sig.length) - 1
            cases = [(sig.raw_min, True), (sig.raw_max, True), (sig.raw_min - 1, False),
                     (sig.raw_max + 1, False)]
            for raw, inside in cases:
                if not lo_bits <= raw <= hi_bits:
                    continue
                word = 0
                for j, other in enumerate(spec.signals):
                    r = raw if j == k else other.raw_min
                    word |= (r & ((1 << other.length) - 1)) << other.start
                assert (_decode_reference(spec, word) is not None) == inside, (sig.name, raw)


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_compiled_value_builders_equal_field_assembly(data) -> None:
    """``value()`` of the sensor and command receivers equals the generic per-signal
    assembly (``_fields``) for any decoded values, and is None while a message is missing."""
    import numpy as np

    from dbc import CommandReceiver, Commands, SensorReceiver, Sensors

    for cls, typ in ((SensorReceiver, Sensors), (CommandReceiver, Commands)):
        rx = cls(clock=lambda: 0.0)
        missing = data.draw(st.integers(-1, len(rx._specs) - 1))
        for k, spec in enumerate(rx._specs):
            if k != missing:
                rx._slot_list[k].values = tuple(
                    data.draw(st.floats(-1e4, 1e4)) for _ in spec.signals)
        got = rx.value()
        if missing >= 0:
            assert got is None and rx._fields() is None
            continue
        want = typ(**rx._fields())
        for name, w in vars(want).items():
            g = getattr(got, name)
            if isinstance(w, np.ndarray):
                assert g.dtype == np.float64 and np.array_equal(g, w), name
            else:
                assert g == w, name
