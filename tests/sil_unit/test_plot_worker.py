"""Figures rendered by the plot worker: the same three PNGs as in-process, errors reported."""

from __future__ import annotations

from pathlib import Path

from sil.rig.config import RunConfig
from sil.rig.plot_worker import PlotWorker
from sil.rig.run import run

FIGURES = ("path.png", "yaw_rate.png", "friction_plane.png")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_worker_writes_the_run_figures(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("SIL_CACHE_DIR", str(tmp_path / "cache"))
    cfg = RunConfig(maneuver="step-yaw", mode="lockstep", duration_s=1.5)
    worker = PlotWorker()
    run(cfg, tmp_path / "bg", progress=False, plot_worker=worker)
    assert worker.join() is None
    run(cfg, tmp_path / "fg", progress=False, plots=True)
    for name in FIGURES:
        bg, fg = (tmp_path / d / name for d in ("bg", "fg"))
        assert bg.read_bytes()[:8] == PNG_MAGIC
        # same figure: the PNG's size differs only by compression noise, if at all
        assert abs(bg.stat().st_size - fg.stat().st_size) < 0.02 * fg.stat().st_size, name


def test_worker_reports_a_failed_figure(tmp_path: Path) -> None:
    worker = PlotWorker()
    worker.submit(None, "afv", None, tmp_path)
    err = worker.join()
    assert err is not None and "Error" in err


def test_worker_ignores_sigint(tmp_path: Path) -> None:
    """Ctrl-C reaches the whole process group; the worker survives it (the run stops and
    still hands over its trace). The worker blocks SIGINT from the fork on, so the signal
    may come at once."""
    import os
    import signal

    worker = PlotWorker()
    os.kill(worker._proc.pid, signal.SIGINT)
    worker.submit(None, "afv", None, tmp_path)  # a bad job: the worker answers with an error
    err = worker.join()
    assert err is not None and "Error" in err, err
    assert worker._proc.exitcode == 0


def test_a_killed_worker_is_an_error_line_not_a_broken_pipe(tmp_path: Path) -> None:
    """A SIGTERM to the process group kills the worker; the run's submit and join then
    report it in one line instead of raising BrokenPipeError."""
    import os
    import signal

    worker = PlotWorker()
    os.kill(worker._proc.pid, signal.SIGTERM)
    worker._proc.join()
    worker.submit(None, "afv", None, tmp_path)
    assert worker.join() == "plot worker killed by SIGTERM"
