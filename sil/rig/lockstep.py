"""Lockstep SIL: the same ECU core, plant, codec, E2E and monitor on virtual time.

Frames are stamped with virtual time, so a run is deterministic and much faster than real
time. Without frame faults a period's sensor frames pass as one ``dbc.burst.FrameBurst``
(IDs, DLCs, a matrix of bytes) from the plant's encoder to the ECU's receiver and the bus
log, and the ECU's frames to the plant's intake and the log as its monitor passed them;
with frame faults or a foreign node every frame is a ``can.Message`` on python-can's
``virtual`` bus inside the process, through the fault wrappers (the same frames and
records either way; tested byte for byte). The timing
mirrors the real-time rig: the plant publishes its sensor frames at t_k, the ECU runs
``ecu_offset_s`` later (as the real ECU phases its schedule after the sensor burst),
and its commands take effect ``command_delay_s`` after t_k (the real plant applies
a command at the internal step after it arrives).
"""

from __future__ import annotations

import collections
import gc
import queue
import time
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import can
from can.interfaces.virtual import VirtualBus

import dbc
from dbc.burst import FrameBurst
from dbc.codec import MESSAGE_SLOTS_KNOWN
from ecu.node import EcuCore
from ecu.options import Options
from ecu.reference import Reference
from faults import FaultPlan, ForeignNode, overrun_hook, wrap_bus
from plant import Plant, VehicleParams
from plant.core import PlantCore, truth_table_for
from sil.rig.config import RunConfig
from sil.rig.records import BusLogWriter, RunRecords
from sil.rig.rows import CycleRows

if TYPE_CHECKING:
    from plant.fmu.host import FmuPlant

GC_PERIODS = 100  # lockstep cycles between two young-generation collections
# zlib level of bus.blf's containers: level 1 compresses a DLC's log in about a quarter
# of the CPU time of the default level (6) for a file about 6 % larger (the same frames)
BLF_COMPRESSION_LEVEL = 1


class _SingleThreadQueue(collections.deque):
    """The part of ``queue.Queue`` the virtual bus uses, without locks (lockstep is one
    thread: a locked queue's put/get cost more than the rest of a frame's trip)."""

    def put_nowait(self, item: can.Message) -> None:
        self.append(item)

    def put(self, item: can.Message, block: bool = True, timeout: float | None = None) -> None:
        self.append(item)

    def get(self, block: bool = True, timeout: float | None = None) -> can.Message:
        try:
            return self.popleft()
        except IndexError:
            raise queue.Empty from None


class LockstepBus(VirtualBus):
    """python-can's virtual bus for one-thread lockstep runs.

    Same channel registry and bus interface as ``can.Bus(interface="virtual")``, so frames
    still pass through python-can; two costs are removed: ``Message.__deepcopy__`` per
    frame and recipient (about 23 us) becomes the Message constructor, and each bus's
    receive queue is a lock-free deque (all nodes run in the calling thread).
    """

    def __init__(self, channel: str, **kwargs) -> None:
        super().__init__(channel=channel, **kwargs)
        fast = _SingleThreadQueue()
        queues = cast(list[Any], self.channel)  # the channel's queues, shared by its buses
        queues[queues.index(self.queue)] = fast
        self.queue = fast  # type: ignore[assignment]
        self.sent = 0  # frames this node put on the wire

    def drain(self) -> list[can.Message]:
        """Every frame waiting in this bus's queue, oldest first, through its filters:
        the frames a ``recv(timeout=0)`` loop returns, without a call per frame."""
        self._check_if_open()
        q = cast(_SingleThreadQueue, self.queue)
        if not q:
            return []
        msgs = list(q)
        q.clear()
        if self._filters is None:
            return msgs
        return [m for m in msgs if self._matches_filters(m)]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver one received copy of ``msg`` to every other bus on the channel.

        The copy is shared by the recipients: no receiver in the rig changes a received
        frame (the fault wrappers copy a frame before they corrupt it; a test checks that
        every frame reaches the log as it was sent), so one copy per frame is what a copy
        per recipient was.
        """
        self._check_if_open()
        self.sent += 1
        rx = None
        own = self.queue
        for bus_queue in cast(list[_SingleThreadQueue], self.channel):
            if bus_queue is own:
                continue
            if rx is None:
                rx = received_copy(msg)
            bus_queue.append(rx)

    def send_all(self, msgs: list[can.Message], t: float) -> None:
        """Stamp each frame with ``t`` and ``send`` it, in order, in one call (the
        frames' trip as ``send`` makes it; tested equal)."""
        self._check_if_open()
        own = self.queue
        others = [q for q in cast(list[_SingleThreadQueue], self.channel) if q is not own]
        copy = received_copy
        for msg in msgs:
            msg.timestamp = t
            if others:
                rx = copy(msg)
                for bus_queue in others:
                    bus_queue.append(rx)
        self.sent += len(msgs)


def send_burst(bus: can.BusABC, msgs: list[can.Message], t: float) -> None:
    """Put ``msgs`` on ``bus`` stamped ``t``: a lockstep bus takes the burst at once, a
    wrapped one (frame faults) frame by frame so its faults act as on a real send."""
    if isinstance(bus, LockstepBus):
        bus.send_all(msgs, t)
        return
    for msg in msgs:
        msg.timestamp = t
        bus.send(msg)


def received_copy_reference(msg: can.Message) -> can.Message:
    """The frame as a receiver gets it off the virtual wire: the sender's fields, a copy
    of its data, no channel, ``is_rx``."""
    return can.Message(
        timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=bytearray(msg.data),
        channel=None, is_rx=True,
    )


def received_copy(msg: can.Message) -> can.Message:
    """``received_copy_reference`` with the message's slots stored directly (the
    constructor's work for these arguments; tested equal)."""
    if not MESSAGE_SLOTS_KNOWN:
        return received_copy_reference(msg)
    rx = _new_object(can.Message)
    rx.timestamp = msg.timestamp
    rx.arbitration_id = msg.arbitration_id
    rx.is_extended_id = msg.is_extended_id
    rx.is_remote_frame = remote = msg.is_remote_frame
    rx.is_error_frame = msg.is_error_frame
    rx.channel = None
    rx.is_fd = False
    rx.is_rx = True
    rx.bitrate_switch = False
    rx.error_state_indicator = False
    rx.data = bytearray() if remote else bytearray(msg.data)
    rx.dlc = msg.dlc
    return rx


_new_object = object.__new__


def received(bus: can.BusABC) -> list[can.Message]:
    """Frames waiting on ``bus``: a lockstep bus is drained at once, a wrapped one
    (frame faults) is read frame by frame so its faults act as on a real receive."""
    if isinstance(bus, LockstepBus):
        return bus.drain()
    out = []
    while (msg := bus.recv(timeout=0.0)) is not None:
        out.append(msg)
    return out


class VirtualClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t




def _warm_up_rows(plant: Plant | FmuPlant) -> None:
    """The array path's compiled receive (rows, staleness, value) on a throw-away
    receiver: loaded from numba's cache before the first cycle, not in it."""
    rx = dbc.SensorReceiver(clock=lambda: 0.0)
    encoder = dbc.SensorEncoder()
    for k in range(2):
        burst = FrameBurst.from_messages(encoder.encode(plant.sensors(), force_all=True), 0.0)
        rx.feed_frames(burst, 0.01 * k)
        rx.stale(0.01 * k)
        rx.value()


def make_plant(cfg: RunConfig) -> Plant | FmuPlant:
    """The native plant, or the FMU behind the plant's seam when ``cfg.plant_fmu`` is set."""
    params = VehicleParams.load(cfg.vehicle)
    if cfg.plant_fmu:
        from plant.fmu.host import FmuPlant

        return FmuPlant(cfg.plant_fmu, params, map_path=cfg.fmu_map, vx0=cfg.speed_mps,
                        mu=cfg.mu, actuators=cfg.actuators, sensors=cfg.sensors, seed=cfg.seed)
    return Plant(params, vx0=cfg.speed_mps, mu=cfg.mu, actuators=cfg.actuators,
                 sensors=cfg.sensors, seed=cfg.seed)


def run_lockstep(
    cfg: RunConfig,
    reference: Reference,
    duration_s: float,
    out: Path,
    period_s: float = 0.010,
    ecu_offset_s: float = 0.0003,
    command_delay_s: float | Sequence[float] = 0.002,
    stop: Callable[[], bool] | None = None,
    bursts: bool | None = None,
) -> RunRecords:
    """Run one maneuver in lockstep; return the same records as the real-time rig.

    Faults (``cfg.faults``, parsed into a ``FaultPlan``) act as in the real-time rig: each
    side's bus is wrapped with its frame faults (``faults.wrap_bus``), a foreign node sends
    on its own bus, ECU overruns come from ``faults.overrun_hook`` and a killed node stops
    sending and receiving (the car keeps rolling). ``bus.blf`` holds what was on the wire:
    written by a logger node on the same virtual channel, or on the array path from the
    bursts and frames as they pass. ``stop`` (checked once per
    cycle) ends the run early with the records so far (an interrupt).

    ``command_delay_s``: when the ECU's commands take effect after t_k, one value for every
    period or a schedule, one per period (the last one for the periods past its end: a
    probe of the real-time rig's varying effect times, ``scripts/rt_chatter.py``).

    ``bursts``: how frames pass between the nodes. Without frame faults and foreign node
    (``None``, the default, or ``True``), each period's sensor frames go from the plant's
    encoder to the ECU's receiver and the bus log as one ``dbc.burst.FrameBurst`` (IDs,
    DLCs and a matrix of bytes), and the ECU's frames, as its monitor passed them, to the
    plant's intake and the log without a copy: the frames, records and summary of the
    python-can path, every frame byte for byte in ``bus.blf`` (tested equal). With frame
    faults or a foreign node (or ``bursts=False``) every frame is a ``can.Message`` on
    python-can's virtual bus, through the fault wrappers, as on a real bus.
    """
    clock = VirtualClock()
    delays: list[float] | None = None
    fixed_delay_s = 0.0
    if isinstance(command_delay_s, (int, float)):
        fixed_delay_s = float(command_delay_s)
    else:
        delays = [float(d) for d in command_delay_s]
        if not delays or not all(0.0 <= d < period_s for d in delays):
            raise ValueError("command_delay_s: a schedule of delays in [0, period_s)")
    channel = f"lockstep-{uuid.uuid4().hex}"
    plan = FaultPlan.parse(cfg.faults)
    t_kill_plant = plan.kill_time("plant")
    t_kill_ecu = plan.kill_time("ecu")
    logger_bus = LockstepBus(channel=channel, preserve_timestamps=True)
    plant_wire = LockstepBus(channel=channel, preserve_timestamps=True)
    ecu_wire = LockstepBus(channel=channel, preserve_timestamps=True)
    plant_bus = wrap_bus(plant_wire, plan.frames_for("plant"), clock=clock, seed=plan.seed,
                         t0_s=0.0)
    ecu_bus = wrap_bus(ecu_wire, plan.frames_for("ecu"), clock=clock, seed=plan.seed, t0_s=0.0)
    foreign = ForeignNode(plan.foreign, seed=plan.seed, t0_s=0.0) if plan.foreign else None
    foreign_bus = LockstepBus(channel=channel, preserve_timestamps=True) if foreign else None
    overrun = overrun_hook(plan.overruns, seed=plan.seed)
    direct = plant_bus is plant_wire and ecu_bus is ecu_wire and foreign is None
    if bursts and not direct:
        raise ValueError("frame bursts need a run without frame faults and foreign node")
    direct = direct and bursts is not False
    budget_s = cfg.budget_ms * 1e-3
    plant = make_plant(cfg)
    core = EcuCore(cfg.ecu_calibration(), Options(**cfg.options()), reference,
                   clock=clock)
    # records as columns (no Python objects per row); an FMU plant's rows stay dicts
    truth_table = truth_table_for(plant)
    plant_rows: list[dict] = []
    ecu_rows = CycleRows()
    plant_core = PlantCore(plant, clock=clock, truth_table=truth_table,
                           on_row=plant_rows.append if truth_table is None else None)
    frames = 0
    overruns = missed = 0
    overran = False

    def send(bus, frame: can.Message, t: float) -> None:
        frame.timestamp = t
        bus.send(frame)

    def foreign_turn(t: float) -> None:
        if foreign is None or foreign_bus is None:
            return
        for msg in received(foreign_bus):
            foreign.observe(msg)
        for frame in foreign.frames_until(t):
            send(foreign_bus, frame, frame.timestamp)

    plant_core.warm_up()  # compiled paths loaded before the first cycle, not in it
    if direct:
        _warm_up_rows(plant)
    n_cycles = round(duration_s / period_s)
    # Garbage collection as in the real-time ECU (ecu.rt): the heap built so far (modules,
    # maneuver, solver, JIT kernels) is frozen out of the collector's reach, automatic
    # passes are off, and the young generation is collected once per GC_PERIODS cycles.
    # The loop makes no reference cycles of its own (its rows are kept, the rest is freed
    # by reference counting), so the automatic older-generation passes over the growing
    # rows (tens of milliseconds per DLC) found nothing; a cycle made anyway (a fault
    # path) is still collected within GC_PERIODS cycles.
    gc_enabled = gc.isenabled()
    gc.freeze()
    gc.disable()
    t_wall = time.perf_counter()
    first_cycle_unix_s: float | None = None
    with BusLogWriter(out / "bus.blf", background=True,
                      compression_level=BLF_COMPRESSION_LEVEL) as blf:

        def log_wire() -> int:
            msgs = logger_bus.drain()
            blf.log(msgs)
            return len(msgs)

        log_burst = blf.log_burst
        log = blf.log
        # the per-period calls, looked up once
        publish_burst = plant_core.publish_burst
        integrate_to = plant_core.integrate_to
        receive_all = plant_core.receive_all
        feed_frames = core.feed_frames
        cycle = core.cycle
        release = core.release
        append_row = ecu_rows.append
        sensor_burst: FrameBurst | None = None  # direct: the ECU's and the plant's inbox
        command_frames: list[can.Message] = []
        try:
            for k in range(n_cycles + 1):
                if stop is not None and stop():
                    break
                if k % GC_PERIODS == GC_PERIODS - 1:
                    gc.collect(0)
                t_k = k * period_s
                clock.t = t_k
                if direct:  # the car keeps rolling after a kill
                    burst = publish_burst(t_k)
                    if t_k < t_kill_plant:
                        n = len(burst.ids)
                        plant_wire.sent += n
                        log_burst(burst)
                        frames += n
                        sensor_burst = burst
                else:
                    sensor_frames = plant_core.publish(t_k)
                    if t_k < t_kill_plant:
                        send_burst(plant_bus, sensor_frames, t_k)
                    foreign_turn(t_k)
                    frames += log_wire()
                if k == n_cycles:
                    break
                clock.t = t_k + ecu_offset_s
                if first_cycle_unix_s is None:
                    first_cycle_unix_s = time.time()
                if t_k < t_kill_ecu:
                    if not direct:
                        core.feed_all(received(ecu_bus))
                    elif sensor_burst is not None:
                        feed_frames(sensor_burst)
                    result = cycle(clock.t, overran)
                    delay_s = overrun(k, t_k) if overrun is not None else 0.0
                    t_done = clock.t + delay_s  # virtual time: compute itself takes none
                    overran = delay_s > budget_s - ecu_offset_s
                    if overran:
                        overruns += 1
                        missed += 1 + int(delay_s // period_s)
                        sent = core.discard(result)
                    else:
                        sent = release(result, clock.t)
                    if direct:
                        for msg in sent:
                            msg.timestamp = t_done
                        ecu_wire.sent += len(sent)
                        log(sent)
                        frames += len(sent)
                        command_frames = sent
                    else:
                        send_burst(ecu_bus, sent, t_done)
                    append_row(result, clock.t, t_done, overran)
                sensor_burst = None
                if not direct:
                    foreign_turn(clock.t)
                    frames += log_wire()
                t_cmd = t_k + (fixed_delay_s if delays is None
                               else delays[min(k, len(delays) - 1)])
                integrate_to(t_cmd)
                clock.t = t_cmd
                if t_k < t_kill_plant:
                    receive_all(command_frames if direct else received(plant_bus),
                                           t_cmd)
                command_frames = []
                integrate_to(t_k + period_s)
        finally:
            gc.unfreeze()
            if gc_enabled:
                gc.enable()
            close = getattr(plant, "close", None)
            if close is not None:
                close()
    for bus in (plant_bus, ecu_bus, logger_bus, foreign_bus):
        if bus is not None:
            bus.shutdown()
    loop_wall_s = time.perf_counter() - t_wall
    from sil.scenario.metrics import percentiles  # after the loop: off the start-up path

    step_us = ecu_rows.column("step_us")
    step_ms = percentiles((step_us * 1e-3).tolist() if step_us is not None
                          else (r["step_us"] * 1e-3 for r in ecu_rows))
    return RunRecords(
        plant_rows=truth_table if truth_table is not None else plant_rows,
        ecu_rows=ecu_rows,
        ecu=core.summary() | {
            "overruns": overruns,
            "missed_command_periods": missed,
            "ecu_step_ms": step_ms,
            "deadline_budget_ms": cfg.budget_ms,
            "frames_sent_on_wire": ecu_wire.sent,
        },
        plant=plant_core.summary() | {"frames_sent_on_wire": plant_wire.sent},
        frames_logged=frames,
        return_codes={"plant": 0, "ecu": 0},
        killed={k.process: k.t_s for k in plan.kills if k.t_s < duration_s},
        foreign_sent=dict(foreign.sent) if foreign is not None else {},
        loop_wall_s=loop_wall_s,
        first_cycle_unix_s=first_cycle_unix_s,
    )
