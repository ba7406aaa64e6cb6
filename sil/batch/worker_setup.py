"""Set-up and shutdown of the LocalCluster's worker processes (imported once a cluster starts).

The workers of a LocalCluster belong to the client: Ctrl-C reaches every process of the
terminal's process group, but only the client should act on it (it cancels the sweep
and closes the cluster); a worker that took the interrupt itself would die with a
traceback and be restarted by its nanny. Workers started with ``dask worker`` on other
hosts are left as they are.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import signal
import threading
import traceback
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

from distributed.diagnostics.plugin import WorkerPlugin

T = TypeVar("T")

#: What a worker logs (with a traceback) when the scheduler closes the connection of a
#: heartbeat in flight: at the end of a sweep, when the cluster shuts down, nothing is wrong.
HEARTBEAT_FAILED = "Failed to communicate with scheduler during heartbeat."


class LocalWorkerSetup(WorkerPlugin):
    """Each LocalCluster worker: ignore SIGINT, import the run code once at start."""

    name = "sil-local-worker"

    def __init__(self, modules: Iterable[str]) -> None:
        self.modules = tuple(modules)

    def setup(self, worker: object) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        for module in self.modules:
            importlib.import_module(module)


class _DropShutdownHeartbeat(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.getMessage() != HEARTBEAT_FAILED


def quiet_shutdown(dask_worker: object) -> None:
    """On a worker about to be closed by its cluster: no more heartbeats, and the one in
    flight may fail without a traceback."""
    callbacks = getattr(dask_worker, "periodic_callbacks", {})
    if "heartbeat" in callbacks:
        callbacks["heartbeat"].stop()
    log = logging.getLogger("distributed.worker")
    if not any(isinstance(f, _DropShutdownHeartbeat) for f in log.filters):
        log.addFilter(_DropShutdownHeartbeat())


@contextlib.contextmanager
def ignoring_interrupts() -> Iterator[None]:
    """SIGINT ignored meanwhile (main thread only; elsewhere a no-op): child processes
    started in it inherit the ignore."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


# -- the run process: a worker's runs in a child process with a GIL of its own ----------

#: How often the run process checks that its worker is still there [s].
WATCH_PARENT_S = 0.5


def _run_process_init(modules: tuple[str, ...]) -> None:
    """In the run process: exit when the worker is gone, leave Ctrl-C to the client,
    import the run code once."""
    import os

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def watch() -> None:  # a worker killed outright leaves no run process behind
        import time

        while os.getppid() == parent:
            time.sleep(WATCH_PARENT_S)
        os._exit(1)

    threading.Thread(target=watch, name="sil-watch-worker", daemon=True).start()
    for module in modules:
        importlib.import_module(module)


def _warm() -> int:
    import os

    return os.getpid()


class RunProcessDiedError(RuntimeError):
    """The run process died during a call (a run killed it)."""


def _run_process_main(conn, modules: tuple[str, ...]) -> None:
    """The run process: calls from its worker, one at a time, until the pipe closes."""
    _run_process_init(modules)
    while True:
        try:
            fn, args = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply = (True, fn(*args))
        except BaseException as exc:  # back to the worker's task, as the task's error
            reply = (False, exc)
        try:
            conn.send(reply)
        except Exception:  # an unpicklable result or exception
            conn.send((False, RuntimeError(traceback.format_exc())))


class _RunChild:
    """A spawned child process and the pipe to it (no semaphores: nothing for the
    resource tracker to warn about when a worker is killed)."""

    def __init__(self, modules: tuple[str, ...]) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        self.conn, child_conn = ctx.Pipe()
        self.proc = ctx.Process(target=_run_process_main, args=(child_conn, modules),
                                name="sil-run-process")
        self.proc.start()
        child_conn.close()
        self.lock = threading.Lock()

    def call(self, fn: Callable[..., T], *args: object) -> T:
        with self.lock:
            try:
                self.conn.send((fn, args))
                ok, value = self.conn.recv()
            except (EOFError, OSError, BrokenPipeError) as exc:
                raise RunProcessDiedError(
                    f"the run process ended (exit code {self.proc.exitcode})") from exc
        if not ok:
            raise value
        return value

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.join(5.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(5.0)
        self.conn.close()


class RunProcess(WorkerPlugin):
    """Each worker runs its points in one persistent child process (spawned once, run
    code imported, numba kernels loaded at its first run) while the worker's task
    thread waits on it without the GIL: Dask's event loop (heartbeats, comms, monitors)
    then never takes the GIL from a run, nor stalls one when the OS deschedules it.

    The child exits within :data:`WATCH_PARENT_S` when its worker dies, is shut down
    with the worker otherwise, and ignores SIGINT. Where the worker cannot have
    children (a daemonic worker process, e.g. ``dask worker`` with its nanny and Dask's
    default ``distributed.worker.daemon: True``) the worker runs points in its task thread
    as before and logs why once.
    """

    name = "sil-run-process"

    def __init__(self, modules: Iterable[str]) -> None:
        self.modules = tuple(modules)

    async def setup(self, worker: object) -> None:
        global _RUN_PROCESS
        import asyncio

        stop_run_process()
        try:
            child = await asyncio.to_thread(_start_run_process, self.modules)
        except Exception as exc:  # no child possible here: runs stay in the task thread
            logging.getLogger("distributed.worker").warning(
                "sil: runs stay in the worker's task thread (no run process: %r)", exc)
            return
        _RUN_PROCESS = child

    def teardown(self, worker: object) -> None:
        _CLOSING.set()
        stop_run_process()


def _start_run_process(modules: tuple[str, ...]) -> _RunChild:
    _RUN_MODULES[:] = modules
    child = _RunChild(modules)
    try:
        child.call(_warm)
    except BaseException:
        child.stop()
        raise
    return child


def stop_run_process() -> None:
    """End this worker's run process now, a run in it included (the worker is closing:
    its task was cancelled or is rescheduled elsewhere)."""
    global _RUN_PROCESS
    child, _RUN_PROCESS = _RUN_PROCESS, None
    if child is not None:
        child.stop()


def in_run_process(fn: Callable[..., T], *args: object) -> T:
    """``fn(*args)`` in this worker's run process, or here when it has none. A run process
    that died (the run killed it) is replaced and the call raises, so Dask retries the task."""
    global _RUN_PROCESS
    child = _RUN_PROCESS
    if child is None:
        return fn(*args)
    try:
        return child.call(fn, *args)
    except RunProcessDiedError:
        if _CLOSING.is_set():
            # the worker is closing and ended the run: its task is cancelled or goes to
            # another worker; report nothing (as a run in the task thread, ended with the
            # worker process) instead of an error over a closing connection
            threading.Event().wait()
        if _RUN_PROCESS is child:  # not when the worker is closing (it ended the child)
            child.stop()
            try:
                _RUN_PROCESS = _start_run_process(tuple(_RUN_MODULES))
            except Exception:
                _RUN_PROCESS = None
        raise


def run_process_pid() -> int | None:
    """The pid of this worker's run process (None: runs in the task thread)."""
    child = _RUN_PROCESS
    return None if child is None else child.call(_warm)


_RUN_PROCESS: _RunChild | None = None
_RUN_MODULES: list[str] = []
_CLOSING = threading.Event()
