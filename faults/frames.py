"""Frame faults: the spec parser and the python-can bus wrapper that applies them.

The wrapper is seeded and driven by an injected clock, so a lockstep run with faults is
deterministic; its fault logic never raises into the caller (an internal error passes the
frame through unchanged and is counted in ``stats["error"]``).
"""

from __future__ import annotations

import heapq
import itertools
import random
import time
from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import can

from dbc import codec
from dbc.e2e import crc8_from_register

Clock = Callable[[], float]

FRAME_KINDS = ("drop", "burst", "delay", "dup", "replay", "stuck", "corrupt", "crc")
TARGETS = ("sensor", "cmd", "status")
_ARGS: dict[str, tuple[int, int]] = {  # kind -> (min, max) number of numeric args
    "drop": (1, 1),
    "burst": (2, 2),
    "delay": (1, 2),
    "dup": (1, 1),
    "replay": (1, 2),
    "stuck": (2, 2),
    "corrupt": (1, 1),
    "crc": (1, 1),
}


def _all_specs() -> dict[int, codec.FrameSpec]:
    return {
        s.frame_id: s
        for s in (*codec.sensor_specs(), *codec.command_specs(), *codec.status_specs())
    }


def target_ids(target: str) -> frozenset[int]:
    return {
        "sensor": codec.SENSOR_FRAME_IDS,
        "cmd": codec.COMMAND_FRAME_IDS,
        "status": codec.STATUS_FRAME_IDS,
    }[target]


def parse_selectors(sels: Iterable[str], universe: frozenset[int]) -> tuple[frozenset[int], bool]:
    """Selectors -> (frame IDs, on_tx). No name or ID selector: the whole ``universe``."""
    by_name = {s.name: s.frame_id for s in _all_specs().values()}
    ids: set[int] = set()
    tx = False
    for sel in sels:
        sel = sel.strip()
        if not sel:
            continue
        if sel == "tx":
            tx = True
        elif sel in by_name:
            ids.add(by_name[sel])
        elif sel.lower().startswith("0x"):
            ids.add(int(sel, 16))
        else:
            raise ValueError(f"unknown frame selector {sel!r}")
    if ids and not ids <= universe:
        raise ValueError(f"selector IDs {sorted(ids)} are outside the target's frame set")
    return (frozenset(ids) if ids else universe), tx


@dataclass(frozen=True)
class FrameFault:
    """One parsed frame fault: what, on which IDs, on which side."""

    spec: str
    target: str
    kind: str
    args: tuple[float, ...]
    ids: frozenset[int]
    on_tx: bool

    @property
    def rate(self) -> float:
        return self.args[0]


def parse_frame_fault(spec: str) -> FrameFault:
    """Parse ``TARGET-KIND:ARGS[@SEL,...]``; raises ValueError with the reason."""
    body, _, sel = spec.partition("@")
    head, *arg_strs = body.split(":")
    target, _, kind = head.partition("-")
    if target not in TARGETS or kind not in FRAME_KINDS:
        raise ValueError(f"unknown frame fault {spec!r}")
    lo, hi = _ARGS[kind]
    if not lo <= len(arg_strs) <= hi:
        raise ValueError(f"{spec!r}: {kind} takes {lo}..{hi} arguments")
    try:
        args = tuple(float(a) for a in arg_strs)
    except ValueError:
        raise ValueError(f"{spec!r}: arguments must be numbers") from None
    if any(a != a or a < 0.0 for a in args):  # NaN or negative
        raise ValueError(f"{spec!r}: arguments must be non-negative numbers")
    if kind in ("drop", "dup", "replay", "corrupt", "crc") and args[0] > 1.0:
        raise ValueError(f"{spec!r}: a rate is a probability in [0, 1]")
    ids, tx = parse_selectors(sel.split(",") if sel else (), target_ids(target))
    return FrameFault(spec, target, kind, args, ids, tx)


def _copy(msg: can.Message, data: bytearray | None = None) -> can.Message:
    return can.Message(
        timestamp=msg.timestamp,
        arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id,
        is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame,
        channel=msg.channel,
        dlc=msg.dlc,
        data=bytearray(msg.data) if data is None else data,
        is_fd=msg.is_fd,
        is_rx=msg.is_rx,
        check=False,
    )


@dataclass
class _State:
    """Per-fault mutable state: RNG, replay history, frozen counters."""

    rng: random.Random
    history: dict[int, deque[tuple[float, can.Message]]] = field(default_factory=dict)
    frozen: dict[int, int] = field(default_factory=dict)


class FaultChain:
    """Applies a list of frame faults, in order, to one direction of traffic."""

    def __init__(self, faults: Sequence[FrameFault], seed: int = 0) -> None:
        self.faults = tuple(faults)
        # str seeds are hashed deterministically by random.Random (not PYTHONHASHSEED)
        self._states = [_State(random.Random(f"{seed}/{i}/{f.spec}")) for i, f in
                        enumerate(self.faults)]
        self._e2e = {fid: s.crc_register for fid, s in _all_specs().items()}
        self.stats: Counter[str] = Counter()

    def apply(self, msg: can.Message, t_rel_s: float) -> list[tuple[float, can.Message]]:
        """The deliveries of one frame as (extra delay s, frame); empty when lost."""
        out: list[tuple[float, can.Message]] = [(0.0, msg)]
        for fault, st in zip(self.faults, self._states, strict=True):
            if msg.arbitration_id not in fault.ids or msg.is_extended_id:
                continue
            out = self._one(fault, st, out, t_rel_s)
            if not out:
                break
        return out

    def _one(self, f: FrameFault, st: _State, out: list[tuple[float, can.Message]],
             t: float) -> list[tuple[float, can.Message]]:
        k, a, rng = f.kind, f.args, st.rng
        if k == "drop":
            if rng.random() < a[0]:
                self.stats[f.spec] += 1
                return []
        elif k == "burst":
            if a[0] <= t < a[0] + a[1] / 1000.0:
                self.stats[f.spec] += 1
                return []
        elif k == "delay":
            extra = a[0] / 1000.0 + (rng.uniform(0.0, a[1] / 1000.0) if len(a) > 1 else 0.0)
            self.stats[f.spec] += 1
            return [(d + extra, m) for d, m in out]
        elif k == "dup":
            if rng.random() < a[0]:
                self.stats[f.spec] += 1
                return out + [(d, _copy(m)) for d, m in out]
        elif k == "replay":
            return self._replay(f, st, out, t)
        elif k == "stuck":
            if a[0] <= t < a[0] + a[1] / 1000.0:
                return [(d, self._freeze(f, st, m)) for d, m in out]
            st.frozen.clear()
        elif k == "corrupt":
            if rng.random() < a[0]:
                self.stats[f.spec] += 1
                return [(d, self._flip_bit(rng, m)) for d, m in out]
        elif k == "crc" and rng.random() < a[0]:
            self.stats[f.spec] += 1
            res = []
            for d, m in out:
                data = bytearray(m.data)
                if data:
                    data[0] ^= rng.randint(1, 255)
                res.append((d, _copy(m, data)))
            return res
        return out

    def _replay(self, f: FrameFault, st: _State, out: list[tuple[float, can.Message]],
                t: float) -> list[tuple[float, can.Message]]:
        age_s = (f.args[1] if len(f.args) > 1 else 50.0) / 1000.0
        fid = out[0][1].arbitration_id
        hist = st.history.setdefault(fid, deque())
        extra: list[tuple[float, can.Message]] = []
        if st.rng.random() < f.args[0]:
            old = None
            for t_h, m_h in hist:  # oldest first: keep the newest frame that is old enough
                if t - t_h >= age_s - 1e-12:
                    old = m_h
                else:
                    break
            if old is not None:
                self.stats[f.spec] += 1
                extra.append((out[0][0], _copy(old)))
        for _, m in out:
            hist.append((t, _copy(m)))
        while len(hist) > 2 and t - hist[1][0] >= age_s - 1e-12:
            hist.popleft()  # keep one frame older than the age, drop the rest
        return out + extra

    def _freeze(self, f: FrameFault, st: _State, m: can.Message) -> can.Message:
        data = bytearray(m.data)
        reg = self._e2e.get(m.arbitration_id)
        if reg is None or len(data) < 2:
            return m
        fid = m.arbitration_id
        frozen = st.frozen.setdefault(fid, data[1] & 0x0F)
        if data[1] & 0x0F == frozen:
            return m
        self.stats[f.spec] += 1
        data[1] = (data[1] & 0xF0) | frozen
        data[0] = crc8_from_register(reg, memoryview(data)[1:])
        return _copy(m, data)

    @staticmethod
    def _flip_bit(rng: random.Random, m: can.Message) -> can.Message:
        data = bytearray(m.data)
        if len(data) >= 2:
            bit = rng.randrange(8 * (len(data) - 1))
            data[1 + bit // 8] ^= 1 << (bit % 8)
        return _copy(m, data)


class FaultyBus(can.BusABC):
    """A python-can bus that injects frame faults on receive and/or send of an inner bus.

    Delayed frames wait in a queue: received ones are returned by ``recv`` once due (a
    blocking ``recv`` wakes for them), their receive stamp moved by the delay (a receiver
    that reckons from stamps sees them arrive late); sent ones go out at the next
    ``send``/``recv`` call after they are due (or ``flush_pending()``). ``stats`` counts,
    per fault spec, how often it acted, and ``"error"`` for internal errors (frame passed
    through unchanged).
    """

    def __init__(
        self,
        bus: can.BusABC,
        rx_faults: Sequence[FrameFault] = (),
        tx_faults: Sequence[FrameFault] = (),
        clock: Clock = time.monotonic,
        seed: int = 0,
        t0_s: float | None = None,
    ) -> None:
        self._bus = bus
        self._clock = clock
        self._t0 = t0_s
        self._rx = FaultChain(rx_faults, seed)
        self._tx = FaultChain(tx_faults, seed + 7919)
        self._rx_q: list[tuple[float, int, can.Message]] = []
        self._tx_q: list[tuple[float, int, can.Message]] = []
        self._seq = itertools.count()
        self.errors = 0
        self.channel_info = f"faults({getattr(bus, 'channel_info', '?')})"
        super().__init__(channel=getattr(bus, "channel", "faults"))

    @property
    def inner(self) -> can.BusABC:
        return self._bus

    @property
    def stats(self) -> dict[str, int]:
        out = dict(self._rx.stats)
        for k, v in self._tx.stats.items():
            out[k] = out.get(k, 0) + v
        if self.errors:
            out["error"] = self.errors
        return out

    def _t_rel(self, now: float) -> float:
        if self._t0 is None:
            self._t0 = now
        return now - self._t0

    def _ingest(self, chain: FaultChain, q: list, msg: can.Message, now: float,
                restamp: bool = False) -> None:
        """Queue the deliveries of ``msg`` at ``now`` plus their delays. With ``restamp``
        (received frames) each delivery's timestamp is the inner bus's receive stamp of
        ``msg`` plus its delay: a delayed frame arrived that much later on the wire, and a
        replayed or duplicated one arrived with the frame that carried it."""
        try:
            deliveries = chain.apply(msg, self._t_rel(now))
        except Exception:  # fault logic must never break the caller: pass the frame through
            self.errors += 1
            deliveries = [(0.0, msg)]
        stamp = msg.timestamp
        for delay, m in deliveries:
            if restamp:
                m.timestamp = stamp + delay
            heapq.heappush(q, (now + delay, next(self._seq), m))

    def _due(self, q: list, now: float) -> can.Message | None:
        if q and q[0][0] <= now:
            return heapq.heappop(q)[2]
        return None

    def flush_pending(self) -> None:
        """Send every delayed outgoing frame that is due now."""
        now = self._clock()
        while (m := self._due(self._tx_q, now)) is not None:
            self._bus.send(m)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        now = self._clock()
        self._ingest(self._tx, self._tx_q, msg, now)
        while (m := self._due(self._tx_q, now)) is not None:
            self._bus.send(m, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        self.flush_pending()
        start = self._clock()
        while True:
            now = self._clock()
            m = self._due(self._rx_q, now)
            if m is not None:
                return m
            left = None if timeout is None else max(0.0, start + timeout - now)
            if self._rx_q:
                until_due = max(0.0, self._rx_q[0][0] - now)
                left = until_due if left is None else min(left, until_due)
            raw = self._bus.recv(timeout=left)
            if raw is not None:
                self._ingest(self._rx, self._rx_q, raw, self._clock(), restamp=True)
                continue
            now = self._clock()
            if timeout is not None and now >= start + timeout:
                return self._due(self._rx_q, now)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True  # pragma: no cover - recv is overridden

    def shutdown(self) -> None:
        if not self._is_shutdown:
            self._bus.shutdown()
        super().shutdown()


def wrap_bus(
    bus: can.BusABC,
    frame_faults: Sequence[FrameFault],
    clock: Clock = time.monotonic,
    seed: int = 0,
    t0_s: float | None = None,
) -> can.BusABC:
    """Wrap ``bus`` with ``frame_faults`` (receive-side and ``@tx`` ones); none: unwrapped."""
    if not frame_faults:
        return bus
    rx = [f for f in frame_faults if not f.on_tx]
    tx = [f for f in frame_faults if f.on_tx]
    return FaultyBus(bus, rx, tx, clock=clock, seed=seed, t0_s=t0_s)
