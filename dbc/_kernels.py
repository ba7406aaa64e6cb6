"""Compiled frame building: the sensor frames of one period from a flat value vector.

The numba form of the codec's generated frame builders (``dbc._codegen._encoder_source``
with saturation) for every due message at once: per signal the heading wrap
(``math.remainder``), the finite check, degrees, scaling, saturation at the raw range,
half-even rounding, the little-endian packing with the alive counter, then the E2E CRC.
The same operations in the same order, so the bytes are those of the generated builders
(tested equal on random and boundary values).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# columns of the signal tables
SIG_CHANNEL, SIG_RAW_MIN, SIG_RAW_MAX, SIG_DEGREES, SIG_START, SIG_LENGTH, SIG_WRAP = range(7)
SIG_SCALE, SIG_OFFSET = range(2)
MSG_SIG_BEGIN, MSG_SIG_END, MSG_LENGTH, MSG_CRC_REGISTER = range(4)
FRAME_BYTES = 8  # one row of the output per frame (classic CAN)


@njit(cache=True)
def remainder(x: float, y: float) -> float:
    """IEEE remainder of finite ``x`` by finite, nonzero ``y``: CPython's
    ``math.remainder`` step by step (exact, so bit-identical)."""
    absx = abs(x)
    absy = abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # half-way: the even multiple
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


@njit(cache=True)
def encode_frames(values: np.ndarray, due: np.ndarray, counters: np.ndarray,
                  sig_i: np.ndarray, sig_f: np.ndarray, msg: np.ndarray,
                  crc_step: np.ndarray, crc_xor_out: int, deg_per_rad: float,
                  wrap: float, out: np.ndarray) -> int:
    """Frame ``j`` of message ``due[j]`` with alive counter ``counters[j]`` into
    ``out[j, :length]``; returns -1, or the first ``j`` whose message has a non-finite
    value (the caller raises as the generated builder does; ``out`` is then partial)."""
    for j in range(due.size):
        k = due[j]
        word = np.uint64(counters[j]) << np.uint64(8)
        for s in range(msg[k, MSG_SIG_BEGIN], msg[k, MSG_SIG_END]):
            v = values[sig_i[s, SIG_CHANNEL]]
            if sig_i[s, SIG_WRAP]:
                if not math.isfinite(v):
                    return j
                v = remainder(v, wrap)
            if not math.isfinite(v):
                return j
            if sig_i[s, SIG_DEGREES]:
                v = v * deg_per_rad
            offset = sig_f[s, SIG_OFFSET]
            q = v / sig_f[s, SIG_SCALE] if offset == 0.0 else (v - offset) / sig_f[s, SIG_SCALE]
            lo = sig_i[s, SIG_RAW_MIN]
            hi = sig_i[s, SIG_RAW_MAX]
            if q >= hi:
                r = hi
            elif q <= lo:
                r = lo
            else:
                r = np.int64(np.rint(q))
            mask = (np.int64(1) << sig_i[s, SIG_LENGTH]) - 1
            word |= np.uint64(r & mask) << np.uint64(sig_i[s, SIG_START])
        n = msg[k, MSG_LENGTH]
        for b in range(n):
            out[j, b] = np.uint8((word >> np.uint64(8 * b)) & np.uint64(0xFF))
        crc = np.int64(msg[k, MSG_CRC_REGISTER])
        for b in range(1, n):
            crc = np.int64(crc_step[crc ^ out[j, b]])
        out[j, 0] = crc ^ crc_xor_out
    return -1


# columns of the decoder's signal table (``decode_frames``)
DEC_RAW_MIN, DEC_RAW_MAX, DEC_DEGREES, DEC_START, DEC_LENGTH, DEC_SIGNED = range(6)
# decode_frames' verdicts per frame
DECODED, REJECT_CRC, REJECT_COUNTER, REJECT_RANGE, NOT_DECODED = range(5)


@njit(cache=True)
def decode_frames(data: np.ndarray, kinds: np.ndarray, sig_i: np.ndarray, sig_f: np.ndarray,
                  msg: np.ndarray, crc_step: np.ndarray, crc_xor_out: int,
                  counter_invalid: int, rad_per_deg: float, status: np.ndarray,
                  counters: np.ndarray, values: np.ndarray) -> None:
    """The generated frame checks and decoders (``dbc._codegen._decoder_source``) over a
    burst: frame ``j`` is message ``kinds[j]`` (< 0: not decoded, NOT_DECODED), its bytes
    the next ``length`` of ``data`` (the frames' bytes end to end). Per frame: the E2E CRC,
    the alive counter's invalid value, then each signal's raw range, in that order, as
    ``status[j]`` (DECODED or the first reject); for a decoded frame its counter and its
    signals' SI values in ``values[j, :n]`` (the same float operations in the same order)."""
    pos = 0
    for j in range(kinds.size):
        k = kinds[j]
        if k < 0:
            status[j] = NOT_DECODED
            continue
        base = pos
        pos += msg[k, MSG_LENGTH]
        status[j] = _decode_one(data, base, j, k, sig_i, sig_f, msg, crc_step, crc_xor_out,
                                counter_invalid, rad_per_deg, counters, values)


# receive_rows' verdicts beyond decode_frames' (the checks before decoding)
ROW_UNKNOWN_ID, ROW_NOT_MINE, ROW_LENGTH = 5, 6, 7
ID_UNKNOWN, ID_NOT_MINE = -1, -2  # id_kind entries of IDs that are not this receiver's
MAX_STANDARD_ID = 0x7FF  # id_kind covers the 11-bit IDs


@njit(cache=True)
def _decode_one(data: np.ndarray, base: int, j: int, k: int, sig_i: np.ndarray,
                sig_f: np.ndarray, msg: np.ndarray, crc_step: np.ndarray, crc_xor_out: int,
                counter_invalid: int, rad_per_deg: float, counters: np.ndarray,
                values: np.ndarray) -> int:
    """Frame ``j``, message ``k``, its bytes from ``data[base]``: the verdict; for a
    decoded frame its counter in ``counters[j]`` and its values in ``values[j]``."""
    n = msg[k, MSG_LENGTH]
    crc = np.int64(msg[k, MSG_CRC_REGISTER])
    for b in range(1, n):
        crc = np.int64(crc_step[crc ^ np.int64(data[base + b])])
    if crc ^ crc_xor_out != np.int64(data[base]):
        return REJECT_CRC
    c = np.int64(data[base + 1]) & 15
    if c == counter_invalid:
        return REJECT_COUNTER
    word = np.uint64(0)
    for b in range(n):
        word |= np.uint64(data[base + b]) << np.uint64(8 * b)
    begin = msg[k, MSG_SIG_BEGIN]
    for s in range(begin, msg[k, MSG_SIG_END]):
        length = sig_i[s, DEC_LENGTH]
        mask = (np.uint64(1) << np.uint64(length)) - np.uint64(1)
        r = np.int64((word >> np.uint64(sig_i[s, DEC_START])) & mask)
        if sig_i[s, DEC_SIGNED] and (r >> (length - 1)) & 1:
            r -= np.int64(1) << length
        if r < sig_i[s, DEC_RAW_MIN] or r > sig_i[s, DEC_RAW_MAX]:
            return REJECT_RANGE
        v = r * sig_f[s, SIG_SCALE] + sig_f[s, SIG_OFFSET]
        if sig_i[s, DEC_DEGREES]:
            v = v * rad_per_deg
        values[j, s - begin] = v
    counters[j] = c
    return DECODED


# columns of the receive state (``receive_rows``, ``stale_rows``): integers and times
ST_COUNTER, ST_HAS_COUNTER, ST_HAS_T_REF, ST_HAS_T_LAST, ST_STALE_COUNTED, ST_HAS_VALUES = (
    range(6))
ST_T_REF, ST_T_LAST, ST_TIMEOUT = range(3)
ROW_RESYNC = 8  # receive_rows: the frame only set the counter reference
# receive_rows' params
P_CRC_XOR_OUT, P_COUNTER_INVALID, P_COUNTER_MODULO, P_MAX_COUNTER_DELTA = range(4)


@njit(cache=True)
def receive_rows(meta: np.ndarray, rows: np.ndarray, id_kind: np.ndarray, sig_i: np.ndarray,
                 sig_f: np.ndarray, msg: np.ndarray, crc_step: np.ndarray, params: np.ndarray,
                 t: float, rad_per_deg: float, st_i: np.ndarray, st_f: np.ndarray,
                 st_v: np.ndarray, out: np.ndarray, scratch: np.ndarray) -> int:
    """Over a burst of standard-ID data frames as rows (frame ``j``: ID ``meta[0, j]``, DLC
    ``meta[1, j]``, its bytes ``rows[j, :DLC]``) the receiver's checks before decoding: an
    ID outside ``id_kind`` or marked ID_UNKNOWN is ROW_UNKNOWN_ID, one marked ID_NOT_MINE
    (the other direction's) ROW_NOT_MINE, a DLC other than the message's length
    ROW_LENGTH; every other frame is message ``id_kind[ID]``, checked and decoded as
    ``decode_frames`` does it (counter in ``out[3, j]``, values in ``scratch[j]``); then,
    per decoded frame at time ``t``, the receiver's rule for a
    frame that passed E2E and range (``dbc.receivers._Receiver._take`` without a veto) on
    the receive state as arrays (message ``k``'s row of ``st_i``, ``st_f``, ``st_v``):
    a silence beyond the timeout noticed once (``out[2, j]`` = 1: "stale" counted before
    the frame's verdict), the resync (``ROW_RESYNC``), the counter step ("counter"), else
    accepted (``DECODED``, its values into ``st_v[k]``). ``out[0, j]`` the frame's message
    (-1: not decoded), ``out[1, j]`` its verdict. Returns how many frames were anything
    but accepted without a silence (0: a nominal burst)."""
    flat = rows.reshape(-1)
    width = rows.shape[1]
    crc_xor_out = params[P_CRC_XOR_OUT]
    counter_invalid = params[P_COUNTER_INVALID]
    modulo = params[P_COUNTER_MODULO]
    max_delta = params[P_MAX_COUNTER_DELTA]
    events = 0
    for j in range(meta.shape[1]):
        fid = meta[0, j]
        out[0, j] = -1
        out[2, j] = 0
        k = id_kind[fid] if 0 <= fid < id_kind.size else ID_UNKNOWN
        if k == ID_NOT_MINE:
            out[1, j] = ROW_NOT_MINE
            events += 1
            continue
        if k < 0:
            out[1, j] = ROW_UNKNOWN_ID
            events += 1
            continue
        if meta[1, j] != msg[k, MSG_LENGTH]:
            out[1, j] = ROW_LENGTH
            events += 1
            continue
        out[0, j] = k
        verdict = _decode_one(flat, width * j, j, k, sig_i, sig_f, msg, crc_step, crc_xor_out,
                              counter_invalid, rad_per_deg, out[3], scratch)
        if verdict == DECODED:
            counter = out[3, j]
            timeout = st_f[k, ST_TIMEOUT]
            if (st_i[k, ST_HAS_T_LAST] and t - st_f[k, ST_T_LAST] > timeout
                    and not st_i[k, ST_STALE_COUNTED]):
                st_i[k, ST_STALE_COUNTED] = 1
                out[2, j] = 1
            resync = not st_i[k, ST_HAS_T_REF] or t - st_f[k, ST_T_REF] > timeout
            if not resync:
                ref = st_i[k, ST_COUNTER] if st_i[k, ST_HAS_COUNTER] else counter
                delta = (counter - ref) % modulo
                if delta == 0 or delta > max_delta:
                    verdict = REJECT_COUNTER
            if verdict == DECODED:
                st_i[k, ST_COUNTER] = counter
                st_i[k, ST_HAS_COUNTER] = 1
                st_f[k, ST_T_REF] = t
                st_i[k, ST_HAS_T_REF] = 1
                if resync:
                    verdict = ROW_RESYNC
                else:
                    st_f[k, ST_T_LAST] = t
                    st_i[k, ST_HAS_T_LAST] = 1
                    for s in range(msg[k, MSG_SIG_END] - msg[k, MSG_SIG_BEGIN]):
                        st_v[k, s] = scratch[j, s]
                    st_i[k, ST_HAS_VALUES] = 1
                    st_i[k, ST_STALE_COUNTED] = 0
        out[1, j] = verdict
        if verdict != DECODED or out[2, j]:
            events += 1
    return events


@njit(cache=True)
def stale_rows(st_i: np.ndarray, st_f: np.ndarray, t: float, flags: np.ndarray) -> int:
    """``dbc.receivers._Receiver.stale`` on the receive state as arrays: ``flags[k]`` 1 for
    a stale message, 2 for one whose silence is counted now (``st_i``'s flag set);
    returns the number of stale messages."""
    n = 0
    for k in range(st_i.shape[0]):
        flags[k] = 0
        has = st_i[k, ST_HAS_T_LAST]
        if not has or t - st_f[k, ST_T_LAST] > st_f[k, ST_TIMEOUT]:
            n += 1
            flags[k] = 1
            if has and not st_i[k, ST_STALE_COUNTED]:
                st_i[k, ST_STALE_COUNTED] = 1
                flags[k] = 2
    return n
