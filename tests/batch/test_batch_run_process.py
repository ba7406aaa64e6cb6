"""Each worker's runs in a persistent run process: where runs happen, and that no run
process outlives its worker or the cluster (oracle: the pids the runs report, the kernel's
process table)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import psutil
import pytest

from sil.batch.engine import Engine
from sil.rig.config import RunConfig


def _cfgs(*speeds: float) -> list[RunConfig]:
    return [RunConfig(maneuver="dlc", mode="lockstep", speed_kmh=s) for s in speeds]


def _gone(pids: set[int], within_s: float = 10.0) -> set[int]:
    """Which of ``pids`` are still alive (zombies count as gone) after ``within_s``."""
    deadline = time.monotonic() + within_s
    while True:
        alive = set()
        for pid in pids:
            try:
                if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                    alive.add(pid)
            except psutil.NoSuchProcess:
                pass
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.2)


@pytest.mark.timeout(240)
def test_runs_happen_in_one_run_process_per_worker_which_ends_with_the_cluster(
        tmp_path: Path) -> None:
    with Engine(tmp_path / "cache", workers=2, progress=False,
                runner="tests.batch.fakes:pids_runner") as eng:
        records = eng.run(_cfgs(60, 70, 80, 90, 100, 110))
        worker_pids = set(eng.client.run(os.getpid).values())
    runs = [r["summary"] for r in records.values()]
    assert all("error" not in r for r in records.values())
    run_pids = {s["run_pid"] for s in runs}
    assert {s["run_ppid"] for s in runs} <= worker_pids  # children of the workers
    assert not run_pids & worker_pids  # and not the workers themselves
    assert len(run_pids) <= 2  # one persistent run process per worker, not one per run
    assert _gone(run_pids | worker_pids) == set()


@pytest.mark.timeout(240)
def test_a_worker_that_cannot_have_children_runs_in_its_task_thread(tmp_path: Path) -> None:
    """A daemonic worker process (Dask's default for `dask worker`) falls back cleanly."""
    with Engine(tmp_path / "cache", workers=1, progress=False,
                runner="tests.batch.fakes:pids_runner",
                worker_config={"distributed.worker.daemon": True}) as eng:
        records = eng.run(_cfgs(60, 70))
        worker_pids = set(eng.client.run(os.getpid).values())
    assert all("error" not in r for r in records.values())
    assert {r["summary"]["run_pid"] for r in records.values()} == worker_pids


@pytest.mark.timeout(240)
def test_a_killed_worker_takes_its_run_process_along_and_the_run_is_retried(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.setenv("SIL_TEST_MARKER_DIR", str(markers))
    with Engine(tmp_path / "cache", workers=1, progress=False,
                runner="tests.batch.fakes:kills_worker_once_runner") as eng:
        records = eng.run(_cfgs(75))
        (rec,) = records.values()
        first_run_pid, killed_worker = map(int, (markers / "killed-75").read_text().split())
        assert "error" not in rec, rec.get("error")
        assert rec["summary"]["run_ppid"] != killed_worker  # ran again on a new worker
        # the first run process ended with its worker, while the cluster still runs
        assert _gone({first_run_pid, killed_worker}) == set()
