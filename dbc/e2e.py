"""End-to-end protection, AUTOSAR E2E Profile 1 style (see docs/can.md).

CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF) over the message's 16-bit Data ID
(low byte, then high byte; folded in, never transmitted) followed by payload bytes 1..n-1.
The CRC sits in byte 0, the 4-bit alive counter (0..14, 15 is invalid) in bits 8..11.

The CRC arithmetic is crccheck's ``Crc8SaeJ1850``. For speed the byte-wise step is
tabulated once at import *by calling crccheck* (no hand-written table), and the register
after the Data ID is precomputed per message; tests check equality with
``Crc8SaeJ1850.calc`` on random data.
"""

from __future__ import annotations

from crccheck.crc import Crc8SaeJ1850

COUNTER_MODULO = 15  # alive counter runs 0..14; 15 never sent
COUNTER_INVALID = 15
CRC_XOR_OUT = Crc8SaeJ1850.xor_output()

# CRC_STEP[r] = register after feeding one zero byte into register r; for a non-reflected
# CRC-8 the next register for byte b is CRC_STEP[r ^ b]. Computed with crccheck.
CRC_STEP: tuple[int, ...] = tuple(
    Crc8SaeJ1850(initvalue=r).process(b"\x00").final() ^ CRC_XOR_OUT for r in range(256)
)


def data_id_register(data_id: int) -> int:
    """CRC register after the Data ID's low and high byte (the per-message start value)."""
    if not 0 <= data_id <= 0xFFFF:
        raise ValueError(f"Data ID {data_id} is not 16-bit")
    return Crc8SaeJ1850().process(bytes((data_id & 0xFF, data_id >> 8))).final() ^ CRC_XOR_OUT


def crc8_from_register(register: int, payload: bytes | bytearray | memoryview) -> int:
    """Finish the CRC from a precomputed register over ``payload`` (bytes 1..n-1)."""
    step = CRC_STEP
    r = register
    for b in payload:
        r = step[r ^ b]
    return r ^ CRC_XOR_OUT


def e2e_crc(data_id: int, payload: bytes | bytearray) -> int:
    """CRC-8 of a frame: Data ID folded in, then ``payload`` (the frame without byte 0)."""
    return crc8_from_register(data_id_register(data_id), payload)


def counter_delta(new: int, old: int) -> int:
    """Forward distance from ``old`` to ``new`` on the 0..14 alive-counter ring."""
    return (new - old) % COUNTER_MODULO
