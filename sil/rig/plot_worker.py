"""Run plots rendered in a worker process while the run's summary is printed.

The worker is forked early (before the lockstep loop) and imports matplotlib on the other
core while the run proceeds; when the trace is ready it receives the maneuver, the trace
and the output folder, renders path, yaw-rate and friction-plane figures and exits.
``join`` waits for it and returns a one-line error, or None when every figure was written.
Where ``fork`` is not available the figures are rendered in the calling process.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import signal
import traceback
from multiprocessing.connection import Connection
from pathlib import Path


def render(man, label: str, trace, out: Path) -> None:
    """The four figures of one run (same output as calling the plot functions in turn)."""
    from sil.rig import plots

    plots.plot_path(man, {label: trace}, out / "path.png")
    plots.plot_yaw_rate(man, {label: trace}, out / "yaw_rate.png")
    plots.plot_friction_plane(trace, out / "friction_plane.png")
    plots.plot_commands(trace, out / "commands.png", f"{man.name}, {label}")


def _serve(conn: Connection) -> None:
    # Ctrl-C reaches the whole process group: the run stops on it and still hands this
    # worker its (partial) trace, so the worker ignores it and exits when its pipe closes
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked across the fork
    try:
        import sil.rig.plots  # noqa: F401  (the slow import, overlapped with the run)

        try:
            job = conn.recv()
        except EOFError:  # the run ended without a trace
            return
        if job is None:
            return
        render(*job)
        conn.send(None)
    except Exception as exc:
        tb = traceback.format_exc(limit=3).strip().splitlines()
        conn.send(f"{type(exc).__name__}: {exc} ({tb[-2].strip() if len(tb) > 1 else ''})")
    finally:
        conn.close()


class PlotWorker:
    """One forked process that renders one run's figures."""

    def __init__(self) -> None:
        self._conn: Connection | None = None
        self._proc = None
        self._inline: tuple | None = None
        self._lost: str | None = None
        if "fork" in mp.get_all_start_methods():
            parent, child = mp.get_context("fork").Pipe()
            self._proc = mp.get_context("fork").Process(target=_serve, args=(child,),
                                                         daemon=True, name="sil-plots")
            # SIGINT blocked until the child ignores it: a Ctrl-C during the start-up
            # cannot kill it with a traceback
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            try:
                self._proc.start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            child.close()
            self._conn = parent

    def submit(self, man, label: str, trace, out: Path) -> None:
        """Hand the finished run to the worker (or keep it for ``join`` without fork)."""
        if self._conn is None:
            self._inline = (man, label, trace, out)
            return
        try:
            self._conn.send((man, label, trace, out))
        except OSError:  # the worker died (e.g. a SIGTERM to the process group)
            self._lost = self._gone()

    def _gone(self) -> str:
        assert self._proc is not None
        self._proc.join(timeout=5.0)
        code = self._proc.exitcode
        if code is not None and code < 0:
            with contextlib.suppress(ValueError):
                return f"plot worker killed by {signal.Signals(-code).name}"
        return f"plot worker exited (exit code {code})"

    def cancel(self) -> None:
        """Stop the worker without rendering (the run failed before its trace existed)."""
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.send(None)
        if self._proc is not None:
            self._proc.join(timeout=5.0)

    def join(self) -> str | None:
        """Wait until every figure is written; an error line, or None on success."""
        if self._conn is None:
            if self._inline is None:
                return None
            try:
                render(*self._inline)
            except Exception as exc:
                return f"{type(exc).__name__}: {exc}"
            return None
        if self._lost is not None:
            return self._lost
        try:
            err = self._conn.recv()
        except (EOFError, OSError):
            return self._gone()
        assert self._proc is not None  # set with the connection
        self._proc.join()
        if err is None and self._proc.exitcode != 0:
            err = f"plot worker exit code {self._proc.exitcode}"
        return err
