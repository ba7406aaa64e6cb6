"""A foreign node on the bus: spoofed frames with our IDs, and unknown IDs at high rate.

Attacks (``foreign-KIND:HZ[@sensor|cmd|NAME,...]``, parsed by :func:`parse_foreign`):

* ``foreign-crc:HZ``: a copy of the last real frame of one of our IDs (valid-looking data,
  the next counter) with a wrong CRC. Expected reaction: rejected as "crc", counted.
* ``foreign-counter:HZ``: a copy of the last real frame with a *valid* CRC but the same
  alive counter (a repeat). Expected reaction: rejected as "counter", counted; the
  receiver's counter reference does not move, so real traffic is unaffected.
* ``foreign-unknown:HZ``: frames with IDs outside the DBC (standard and extended), random
  length and data. Expected reaction: rejected as "unknown_id" / "length", counted.
* ``foreign-overlimit:T_S[@NAME,...]``: from T_S on, right after each real command frame,
  a spoof with a valid CRC, the next alive counter and an over-limit value (the first
  signal of the frame beyond its magnitude limit). Expected reaction: the actuator
  intake rejects every spoof as a limit violation and keeps accepting the real frames (a
  rejected frame moves no receiver state); the ECU reports a foreign sender.
* ``foreign-hijack:T_S[@NAME,...]``: from T_S on, right after each real command frame, a
  spoof with a valid CRC and the next alive counter that ramps the steering (+0.25 deg
  per period, half the rate limit) and a yaw-moment torque split (left wheels +250 Nm,
  right wheels -250 Nm per period) from the values it first heard, within every limit:
  E2E and the limits cannot tell it from the ECU (it takes over the counter sequence, so
  the real frames become repeats). Expected reaction: the ECU's command-feedback
  monitor sees the actuators leave what it commanded (DEGRADED, then SAFE with reason
  ``command_feedback``) and reports the foreign sender.

The node only spoofs an ID after it has *seen* a real frame of it (it copies that frame's
data), so it never introduces values the real sender did not produce. Deterministic given
the seed and the times it is asked at: ``frames_until(t)`` is the lockstep interface,
``run_foreign`` the thread/process interface against a live bus.
"""

from __future__ import annotations

import random
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can

from dbc import codec, limits
from dbc.e2e import COUNTER_MODULO, crc8_from_register
from faults.frames import parse_selectors, target_ids

_SPECS = (*codec.sensor_specs(), *codec.command_specs(), *codec.status_specs())
_KNOWN_IDS = frozenset(s.frame_id for s in _SPECS)
_UNKNOWN_STD = tuple(i for i in range(0x800) if i not in _KNOWN_IDS)
_COMMAND_SPECS = {s.frame_id: s for s in codec.command_specs()}
_HIJACK_STEP_RAW = {"TrqDem_FL": limits.TORQUE_RATE_RAW // 2,
                    "TrqDem_RL": limits.TORQUE_RATE_RAW // 2,
                    "TrqDem_FR": -(limits.TORQUE_RATE_RAW // 2),
                    "TrqDem_RR": -(limits.TORQUE_RATE_RAW // 2),
                    **{f"StrDem_{w}": limits.STEER_RATE_RAW // 2 for w in ("FL", "FR", "RL", "RR")}}


FOREIGN_KINDS = ("crc", "counter", "unknown", "overlimit", "hijack")
REACTIVE_FOREIGN_KINDS = ("overlimit", "hijack")  # answer real frames; argument: start T_S


@dataclass(frozen=True)
class ForeignSpec:
    """A foreign node's attack: ``kind`` at ``rate_hz`` on ``ids`` (for crc/counter), or,
    for a reactive kind, in answer to each real frame of ``ids`` from ``start_s`` on."""

    spec: str
    kind: str
    rate_hz: float
    ids: frozenset[int]
    start_s: float = 0.0


def parse_foreign(spec: str) -> ForeignSpec:
    """Parse ``foreign-KIND:HZ[@sensor|cmd|NAME,...]`` (default IDs: sensor and command)."""
    body, _, sel = spec.partition("@")
    head, _, arg = body.partition(":")
    kind = head.removeprefix("foreign-")
    if not head.startswith("foreign-") or kind not in FOREIGN_KINDS:
        raise ValueError(f"unknown foreign fault {spec!r}")
    reactive = kind in REACTIVE_FOREIGN_KINDS
    try:
        value = float(arg)
    except ValueError:
        what = "the start time must be a number of s" if reactive else \
            "the rate must be a number of Hz"
        raise ValueError(f"{spec!r}: {what}") from None
    if reactive and not 0.0 <= value < 1e6:
        raise ValueError(f"{spec!r}: start time must be in [0, 1e6) s")
    if not reactive and not 0.0 < value <= 100_000.0:  # (NaN fails both comparisons)
        raise ValueError(f"{spec!r}: rate must be in (0, 1e5] Hz")
    ids: set[int] = set()
    names = []
    for s in sel.split(",") if sel else ():
        if s in ("sensor", "cmd"):
            ids |= target_ids(s)
        else:
            names.append(s)
    if names:
        ids |= parse_selectors(names, codec.SENSOR_FRAME_IDS | codec.COMMAND_FRAME_IDS)[0]
    if reactive:
        if ids - codec.COMMAND_FRAME_IDS:
            raise ValueError(f"{spec!r}: {kind} attacks only command frames")
        return ForeignSpec(spec, kind, 0.0, frozenset(ids or codec.COMMAND_FRAME_IDS), value)
    if not ids:
        ids = set(codec.SENSOR_FRAME_IDS | codec.COMMAND_FRAME_IDS)
    return ForeignSpec(spec, kind, value, frozenset(ids))


class ForeignNode:
    """Produces the foreign frames of a set of attack specs on a time grid."""

    def __init__(self, attacks: Sequence[ForeignSpec], seed: int = 0, t0_s: float = 0.0) -> None:
        self.attacks: tuple[ForeignSpec, ...] = tuple(attacks)
        self._rng = [random.Random(f"{seed}/foreign/{i}/{a.spec}") for i, a in
                     enumerate(self.attacks)]
        self._next_n = [0] * len(self.attacks)
        self._t0 = t0_s
        self._last: dict[int, bytes] = {}
        self._regs = {s.frame_id: s.crc_register for s in _SPECS}
        self.sent: Counter[str] = Counter()
        self._heard: list[can.Message] = []  # real command frames not answered yet
        # what this node sent lately (heard back over udp_multicast, it is no real frame)
        self._own: deque[tuple[int, bytes]] = deque(maxlen=64)
        self._hijack: dict[int, dict[str, int]] = {}
        self._reactive = any(a.kind in REACTIVE_FOREIGN_KINDS for a in self.attacks)

    def observe(self, msg: can.Message) -> None:
        """Learn the last real frame of one of our IDs (what the spoofs copy)."""
        if not msg.is_extended_id and msg.arbitration_id in _KNOWN_IDS and len(msg.data) >= 2:
            if (msg.arbitration_id, bytes(msg.data)) in self._own:
                return
            self._last[msg.arbitration_id] = bytes(msg.data)
            if self._reactive and msg.arbitration_id in _COMMAND_SPECS:
                self._heard.append(msg)

    def _answer(self, attack: ForeignSpec, real: can.Message) -> can.Message | None:
        """The reactive spoof for one real command frame: valid CRC, the next counter."""
        fid = real.arbitration_id
        raw = codec.command_raw(real)
        if fid not in attack.ids or raw is None:
            return None
        spec = _COMMAND_SPECS[fid]
        values = {k: v for k, v in raw.items() if k not in ("CRC", "Counter")}
        if attack.kind == "overlimit":
            first = spec.signals[0].name
            max_raw, _ = limits.COMMAND_SIGNAL_LIMITS[first]
            values[first] = max_raw + max(1, max_raw // 10)
        else:  # hijack: ramp away from what it first heard, within every limit
            state = self._hijack.setdefault(fid, values)
            for name in state:
                max_raw, _ = limits.COMMAND_SIGNAL_LIMITS[name]
                state[name] = max(-max_raw, min(max_raw, state[name] + _HIJACK_STEP_RAW[name]))
            values = dict(state)
        counter = (raw["Counter"] + 1) % COUNTER_MODULO
        return codec.frame_from_raw(spec.name, values, counter)

    def frames_until(self, t_s: float) -> list[can.Message]:
        """Every foreign frame due at or before ``t_s`` not produced yet, in time order."""
        out: list[tuple[float, int, can.Message]] = []
        heard, self._heard = self._heard, []
        for i, attack in enumerate(self.attacks):
            if attack.kind in REACTIVE_FOREIGN_KINDS:
                if t_s - self._t0 < attack.start_s - 1e-12:
                    continue
                for real in heard:
                    msg = self._answer(attack, real)
                    if msg is not None:
                        msg.timestamp = t_s
                        out.append((t_s, i, msg))
                        self._own.append((msg.arbitration_id, bytes(msg.data)))
                        self.sent[attack.spec] += 1
                continue
            period = 1.0 / attack.rate_hz
            while self._t0 + self._next_n[i] * period <= t_s + 1e-12:
                t = self._t0 + self._next_n[i] * period
                self._next_n[i] += 1
                msg = self._make(attack, self._rng[i])
                if msg is not None:
                    msg.timestamp = t
                    out.append((t, i, msg))
                    self.sent[attack.spec] += 1
        out.sort(key=lambda e: (e[0], e[1]))
        return [m for _, _, m in out]

    def _make(self, attack: ForeignSpec, rng: random.Random) -> can.Message | None:
        if attack.kind == "unknown":
            if rng.random() < 0.25:
                fid, ext = rng.randrange(0x800, 0x2000_0000), True
            else:
                fid, ext = rng.choice(_UNKNOWN_STD), False
            n = rng.randrange(9)
            return can.Message(arbitration_id=fid, is_extended_id=ext,
                               data=bytes(rng.randrange(256) for _ in range(n)))
        seen = sorted(fid for fid in attack.ids if fid in self._last)
        if not seen:
            return None
        fid = rng.choice(seen)
        data = bytearray(self._last[fid])
        reg = self._regs[fid]
        if attack.kind == "crc":
            data[1] = (data[1] & 0xF0) | (((data[1] & 0x0F) + 1) % COUNTER_MODULO)
            data[0] = crc8_from_register(reg, memoryview(data)[1:]) ^ rng.randint(1, 255)
        else:  # "counter": valid CRC, repeated alive counter
            data[0] = crc8_from_register(reg, memoryview(data)[1:])
        return can.Message(arbitration_id=fid, is_extended_id=False, data=data)


def run_foreign(
    bus: can.BusABC,
    attacks: Sequence[ForeignSpec],
    duration_s: float,
    seed: int = 0,
    clock: Callable[[], float] = time.monotonic,
    stop: threading.Event | None = None,
) -> dict[str, int]:
    """Attack ``bus`` for ``duration_s`` (or until ``stop`` is set); returns frames sent.

    Runs in the calling thread: start it with ``threading.Thread(target=run_foreign, ...)``
    or in its own process. Never raises on bus errors (counted as "send_error").
    """
    # the spoofs are built with cantools: its DBC is parsed before the clock starts, not in
    # the node's first answers (which would then come late, in a burst, out of sequence,
    # and a hijack would never take over the counter sequence)
    codec.database()
    t0 = clock()
    node = ForeignNode(attacks, seed=seed, t0_s=t0)
    errors = 0
    while (stop is None or not stop.is_set()) and clock() - t0 < duration_s:
        msg = bus.recv(timeout=0.001)
        while msg is not None:
            node.observe(msg)
            msg = bus.recv(timeout=0.0)
        for frame in node.frames_until(clock()):
            try:
                bus.send(frame)
            except (can.CanError, OSError):
                errors += 1
    out = dict(node.sent)
    if errors:
        out["send_error"] = errors
    return out
