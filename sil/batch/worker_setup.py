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
from collections.abc import Iterable, Iterator

from distributed.diagnostics.plugin import WorkerPlugin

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
            pool, ready = _spawn_run_process(self.modules)
            await asyncio.wait_for(asyncio.wrap_future(ready), timeout=300)
        except Exception as exc:  # no child possible here: runs stay in the task thread
            logging.getLogger("distributed.worker").warning(
                "sil: runs stay in the worker's task thread (no run process: %r)", exc)
            return
        _RUN_PROCESS = pool

    def teardown(self, worker: object) -> None:
        stop_run_process()


def _spawn_run_process(modules: tuple[str, ...]):
    """A one-process pool (its process started now) and the future of its first call."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_run_process_init, initargs=(modules,))
    _RUN_MODULES[:] = modules
    return pool, pool.submit(_warm)


def _start_run_process(modules: tuple[str, ...]):
    pool, ready = _spawn_run_process(modules)
    try:
        ready.result(timeout=300)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    return pool


def stop_run_process() -> None:
    """End this worker's run process now, a run in it included (the worker is closing:
    its task was cancelled or is rescheduled elsewhere)."""
    global _RUN_PROCESS
    pool, _RUN_PROCESS = _RUN_PROCESS, None
    if pool is None:
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.join(5.0)
        if proc.is_alive():
            proc.kill()
            proc.join(5.0)


def in_run_process(fn, *args: object) -> object:
    """``fn(*args)`` in this worker's run process, or here when it has none. A run process
    that died (the run killed it) is replaced and the call raises, so Dask retries the task."""
    global _RUN_PROCESS
    from concurrent.futures.process import BrokenProcessPool

    pool = _RUN_PROCESS
    if pool is None:
        return fn(*args)
    try:
        return pool.submit(fn, *args).result()
    except BrokenProcessPool:
        pool.shutdown(wait=False, cancel_futures=True)
        try:
            _RUN_PROCESS = _start_run_process(tuple(_RUN_MODULES))
        except Exception:
            _RUN_PROCESS = None
        raise


def run_process_pid() -> int | None:
    """The pid of this worker's run process (None: runs in the task thread)."""
    pool = _RUN_PROCESS
    if pool is None:
        return None
    return pool.submit(_warm).result()


_RUN_PROCESS = None
_RUN_MODULES: list[str] = []
