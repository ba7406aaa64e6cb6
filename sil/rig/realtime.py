"""Real-time SIL: the ECU and the plant as two processes on a virtual CAN bus.

The launcher starts ``python -m ecu`` and waits until it is listening, then starts
``python -m plant``, and logs every frame on the bus to ``bus.blf`` with python-can's
BLF writer while it shows progress from the ECU's status frames. When the maneuver is
over (or a fault kills a process) it stops both with SIGTERM and collects their records.
A process that dies before it is ready, an interrupt, or a crash ends the run early
with a record of what happened; the children get SIGTERM if the launcher itself dies.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can

import dbc
from faults import FaultPlan, run_foreign
from sil.rig.config import RunConfig
from sil.rig.records import BusLogWriter
from sil.rig.transport import Transport

READY_TIMEOUT_S = 60.0
EXIT_GRACE_S = 15.0  # for the processes to finish by themselves after --duration
STOP_GRACE_S = 1.5  # after SIGTERM, before SIGKILL (an interrupt stops both within 2 s)


def _drain_stderr(proc: subprocess.Popen, path: Path, first: str) -> threading.Thread:
    """Copy a child's stderr to a file as it comes (a full pipe would stall the child)."""

    def copy() -> None:
        assert proc.stderr is not None
        with open(path, "w") as fh:
            fh.write(first)
            for line in proc.stderr:
                fh.write(line)

    thread = threading.Thread(target=copy, daemon=True)
    thread.start()
    return thread


class StartupError(RuntimeError):
    """A process exited (or hung) before it printed its ready line."""

    def __init__(self, process: str, rc: int | None, reason: str) -> None:
        super().__init__(f"{process}: {reason}")
        self.process = process
        self.rc = rc
        self.reason = reason


def _wait_ready(proc: subprocess.Popen, name: str, timeout_s: float,
                stop: threading.Event | None = None) -> str:
    """Wait for a child's stderr line that starts with ``name:`` (it prints it when ready).

    Returns everything read so far, that line included (it goes into the stderr file).
    Raises StartupError when the child exits first or is not ready in time."""
    assert proc.stderr is not None
    word = f"{name}:"
    seen: list[str] = []
    result: list[str] = []

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            seen.append(line)
            if line.startswith(word):
                result.append(line)
                return

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout_s
    while reader.is_alive() and time.monotonic() < deadline:
        if stop is not None and stop.is_set():
            raise StartupError(name, proc.poll(), "interrupted before it was ready")
        reader.join(timeout=0.05)
    if result:
        return "".join(seen)
    if reader.is_alive():
        raise StartupError(name, proc.poll(), f"not ready after {timeout_s:g} s")
    rc = proc.wait(timeout=5)
    tail = [line.strip() for line in seen if line.strip()]
    why = tail[-1] if tail else "no output"
    raise StartupError(name, rc, f"exited before it was ready (rc={rc}): {why}")


def _die_with_parent() -> None:
    """In the child, before exec: get SIGTERM when the launcher dies, whatever kills it
    (Linux PR_SET_PDEATHSIG), so no process outlives a killed launcher."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _enlarge_receive_buffer(bus: can.BusABC, size: int = 8 << 20) -> int | None:
    """Give the logger's socket a large receive buffer (udp_multicast datagrams that
    arrive while the logger writes the BLF would otherwise overflow the default one).
    Returns the size granted, or None when the bus has no such socket."""
    import socket

    sock = getattr(getattr(bus, "_multicast", None), "_socket", None) or getattr(bus, "socket",
                                                                                 None)
    if not isinstance(sock, socket.socket):
        return None
    for opt in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
        if opt is None:
            continue
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, size)
            break
        except OSError:
            continue
    return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


LOGGER_NICE = 10
"""Niceness added to the bus logger once both processes run: it stamps nothing itself
(the kernel stamps each frame on receipt), so it may wait; without SCHED_FIFO the ECU
and the plant then do not share the CPU with it on equal terms."""


def _lower_logger_priority() -> int | None:
    """Raise this thread's niceness by ``LOGGER_NICE`` (always allowed; children started
    later would inherit it, so this comes after both processes are up). Returns the new
    niceness, or None where the OS does not allow it."""
    try:
        tid = threading.get_native_id()
        nice = os.getpriority(os.PRIO_PROCESS, tid) + LOGGER_NICE
        os.setpriority(os.PRIO_PROCESS, tid, nice)
        return os.getpriority(os.PRIO_PROCESS, tid)
    except (AttributeError, OSError):
        return None


def run_processes(
    cfg: RunConfig,
    out: Path,
    transport: Transport,
    reference_path: Path,
    duration_s: float,
    progress: Callable[[float, dict], None] | None = None,
    stop: threading.Event | None = None,
    lower_logger: bool = False,
) -> dict:
    """Run one real-time SIL in the current network namespace; return the raw records.

    Never raises for what happens to the processes: a start-up failure, a crash or an
    interrupt (``stop`` set, e.g. by a signal handler) ends the run early, both
    processes are stopped (SIGTERM, then SIGKILL after ``STOP_GRACE_S``) and the raw
    record says what happened. ``bus.blf`` is open from before the first process starts
    until both have exited, so it holds every frame they sent. ``lower_logger``: the
    logging thread lowers its priority once both processes run (for a process that does
    nothing else afterwards: the niceness cannot be taken back without privileges).
    """
    stop = stop or threading.Event()
    plan = FaultPlan.parse(cfg.faults)
    py = sys.executable
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    logger_bus = can.Bus(**transport.can_bus_kwargs())
    rcvbuf = _enlarge_receive_buffer(logger_bus)
    ecu_cmd = [py, "-m", "ecu", *transport.process_args(), "--reference", str(reference_path),
               *cfg.ecu_args(), "--stats-out", str(out / "ecu_stats.json"),
               "--rows-out", str(out / "ecu_rows.npy"), "--duration", f"{duration_s:.3f}"]
    for spec in plan.process_specs("ecu"):  # each process applies the faults of its role
        ecu_cmd += ["--fault", spec]
    plant_cmd = [py, "-m", "plant", *transport.process_args(), *cfg.plant_args(),
                 "--duration", f"{duration_s:.3f}", "--stats-out", str(out / "plant_stats.json"),
                 "--rows-out", str(out / "plant_rows.npy")]
    for spec in plan.process_specs("plant"):
        plant_cmd += ["--fault", spec]
    (out / "commands.json").write_text(json.dumps({"ecu": ecu_cmd, "plant": plant_cmd}, indent=1))
    ecu_log = open(out / "ecu.log", "w")  # noqa: SIM115 - closed below
    plant_log = open(out / "plant.log", "w")  # noqa: SIM115
    ecu: subprocess.Popen | None = None
    plant: subprocess.Popen | None = None
    frames = 0
    status_rx = dbc.StatusReceiver()
    killed: dict[str, float] = {}
    drains: list[threading.Thread] = []
    foreign_sent: dict[str, int] = {}
    stop_foreign = threading.Event()
    foreign_thread: threading.Thread | None = None
    foreign_bus: can.BusABC | None = None
    startup_failure: dict | None = None
    logger_nice: int | None = None
    blf = BusLogWriter(out / "bus.blf")

    def log_pending() -> None:
        nonlocal frames
        while (msg := logger_bus.recv(timeout=0.0)) is not None:
            blf.on_message_received(msg)
            frames += 1
            status_rx.feed(msg)

    def popen(cmd: list[str], log) -> subprocess.Popen:
        return subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=log, text=True, env=env,
                                preexec_fn=_die_with_parent)

    try:
        if plan.foreign:
            # the foreign node's spoofs are built with cantools: its DBC parsed now, in
            # this process, not in the node's thread while the ECU and the plant run
            # (about 0.15 s of CPU in the run's first second, beside their deadlines)
            dbc.codec.database()
        try:
            ecu = popen(ecu_cmd, ecu_log)
            ready = _wait_ready(ecu, "ecu", READY_TIMEOUT_S, stop)
            drains.append(_drain_stderr(ecu, out / "ecu.stderr", ready))
            plant = popen(plant_cmd, plant_log)
            ready = _wait_ready(plant, "plant", READY_TIMEOUT_S, stop)
            drains.append(_drain_stderr(plant, out / "plant.stderr", ready))
        except StartupError as exc:
            startup_failure = {"process": exc.process, "rc": exc.rc, "reason": exc.reason}
        if startup_failure is None:
            logger_nice = _lower_logger_priority() if lower_logger else None
            t_start = time.monotonic()
            end = t_start + duration_s + 0.3
            if plan.foreign:
                foreign_bus = can.Bus(**transport.can_bus_kwargs())
                foreign_thread = threading.Thread(
                    target=lambda: foreign_sent.update(run_foreign(
                        foreign_bus, plan.foreign, duration_s, seed=plan.seed,
                        stop=stop_foreign)),
                    daemon=True)
                foreign_thread.start()
            last_progress = 0.0
            assert ecu is not None and plant is not None
            # Both processes stop by themselves at --duration; the log stays open until
            # both have exited (or the grace time is over), so it misses none of their frames.
            grace_end = end + EXIT_GRACE_S
            while not stop.is_set():
                now = time.monotonic()
                if ecu.poll() is not None and plant.poll() is not None:
                    break
                if now > grace_end:
                    break
                msg = logger_bus.recv(timeout=0.05)
                now = time.monotonic()
                if msg is not None:
                    blf.on_message_received(msg)
                    frames += 1
                    status_rx.feed(msg)
                for fault in plan.kills:
                    victim = plant if fault.process == "plant" else ecu
                    if fault.process not in killed and now - t_start >= fault.t_s:
                        victim.kill()
                        killed[fault.process] = now - t_start
                if progress is not None and now - last_progress > 0.25 and now < end:
                    last_progress = now
                    progress(now - t_start, _status_dict(status_rx.value()))
    finally:
        stop_foreign.set()
        if foreign_thread is not None:
            foreign_thread.join(timeout=2)
        if foreign_bus is not None:
            foreign_bus.shutdown()
        terminated = []
        for name, child in (("plant", plant), ("ecu", ecu)):
            if child is not None and child.poll() is None:
                child.send_signal(signal.SIGTERM)
                terminated.append(name)
        rcs: dict[str, int | None] = {}
        stop_end = time.monotonic() + STOP_GRACE_S
        for name, proc in (("plant", plant), ("ecu", ecu)):
            if proc is None:
                rcs[name] = None
                continue
            try:
                rcs[name] = proc.wait(timeout=max(0.0, stop_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                rcs[name] = proc.wait()
        with contextlib.suppress(Exception):
            log_pending()  # what the processes sent just before they exited
        blf.stop()
        for drain in drains:
            drain.join(timeout=2)
        ecu_log.close()
        plant_log.close()
        logger_bus.shutdown()
    return {"return_codes": rcs, "frames_logged": frames, "killed": killed,
            "foreign_sent": foreign_sent, "terminated_by_launcher": terminated,
            "startup_failure": startup_failure, "logger_receive_buffer_bytes": rcvbuf,
            "logger_nice": logger_nice}


def _status_dict(status: dbc.types.EcuStatus | None) -> dict:
    if status is None:
        return {}
    return {"mode": int(status.mode), "cycle": status.cycle_counter,
            "overruns": status.overrun_count}
