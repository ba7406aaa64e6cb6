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
