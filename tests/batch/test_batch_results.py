"""How results reach the cache, and how a sweep ends (finished, or by Ctrl-C).

Oracles: the probe file is read back with its token or not at all; a worker that sees
the cache folder runs the point inside it (the runner reports its folder), one that does
not runs it elsewhere and the client writes the same entry (same files, same summary);
Ctrl-C to the whole process group, as a terminal sends it, ends `sil sweep` with exit 130,
one line on stderr and no traceback from any process.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sil.batch import engine as engine_mod
from sil.batch import spec, table
from sil.batch.engine import META_FILE, Engine, sees_probe
from sil.batch.sweep import run_sweep
from sil.rig.config import RunConfig

CONFIGS = [RunConfig(maneuver="dlc", mode="lockstep", speed_kmh=v, constraint=c)
           for v in (70.0, 90.0) for c in ("box", "afv")]


def test_probe_is_seen_only_with_its_token(tmp_path: Path) -> None:
    probe = tmp_path / ".probe"
    assert not sees_probe(str(probe), "t1")  # no file yet: remembered as not seen
    probe.write_text("t2")
    assert sees_probe(str(probe), "t2")
    assert not sees_probe(str(probe), "t3")
    assert not sees_probe(str(tmp_path / "elsewhere" / ".probe"), "t2")


def _entries(cache: Path) -> dict[str, tuple[dict, dict, list[str]]]:
    out = {}
    for d in sorted(p for p in cache.iterdir() if p.is_dir()):
        meta = json.loads((d / META_FILE).read_text())
        summary = json.loads((d / "summary.json").read_text())
        summary.pop("ran_in")
        out[d.name] = (summary, {k: v for k, v in meta.items() if k not in ("wall_s",)},
                       sorted(p.name for p in d.iterdir()))
    return out


def _run(cache: Path, **kw: object) -> dict[str, dict]:
    with Engine(cache, workers=2, progress=False, runner="tests.batch.fakes:where_runner",
                **kw) as eng:
        records = eng.run(CONFIGS)
    assert not any(cache.glob(".probe-*")) and not any(cache.glob(".*.part"))
    return records


def test_workers_that_see_the_cache_write_the_entries(tmp_path: Path) -> None:
    """Worker processes on this machine write into the cache; with shared_cache=False
    they send the files back; the entries are the same."""
    direct = _run(tmp_path / "direct")
    shipped = _run(tmp_path / "shipped", shared_cache=False)
    for rec in direct.values():
        assert Path(rec["summary"]["ran_in"]) == (tmp_path / "direct").resolve()
        assert Path(rec["summary"]["out_dir"]) == tmp_path / "direct" / rec["key"]
    for rec in shipped.values():
        assert not Path(rec["summary"]["ran_in"]).is_relative_to(tmp_path)
    assert set(direct) == set(shipped)
    a, b = _entries(tmp_path / "direct"), _entries(tmp_path / "shipped")
    for key in a:
        (sa, ma, fa), (sb, mb, fb) = a[key], b[key]
        assert fa == fb == ["note.txt", META_FILE, "summary.json"]
        assert ma == mb and {k: v for k, v in sa.items() if k != "out_dir"} == {
            k: v for k, v in sb.items() if k != "out_dir"}


def test_a_worker_that_does_not_see_the_probe_sends_the_files(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """As a worker on another host: the probe is not there, the client writes the entry."""
    monkeypatch.setattr(engine_mod, "sees_probe", lambda path, token: False)
    with Engine(tmp_path / "cache", workers=1, processes=False, progress=False,
                runner="tests.batch.fakes:where_runner") as eng:
        records = eng.run(CONFIGS[:2])
    for rec in records.values():
        assert not Path(rec["summary"]["ran_in"]).is_relative_to(tmp_path)
        entry = Path(rec["run_dir"])
        assert (entry / "note.txt").read_text() == f"{rec['config']['speed_kmh']}\n"
        assert json.loads((entry / META_FILE).read_text())["files"] == ["note.txt"]


def _spec_file(tmp_path: Path, speeds: list[float]) -> Path:
    path = tmp_path / "slow.toml"
    path.write_text(f'name = "slow"\n[base]\nmaneuver = "dlc"\n[grid]\nspeed = {speeds}\n')
    return path


def _group_pids(pgid: int) -> dict[int, int | None]:
    """Live (not zombie) processes of process group ``pgid``: pid -> its grandparent's."""
    import psutil

    pids: dict[int, int | None] = {}
    for p in psutil.process_iter(["status"]):
        try:
            if os.getpgid(p.pid) == pgid and p.info["status"] != psutil.STATUS_ZOMBIE:
                parent = p.parent()
                pids[p.pid] = parent.ppid() if parent is not None else None
        except (ProcessLookupError, PermissionError, psutil.Error):
            pass
    return pids


@pytest.mark.timeout(120)
def test_ctrl_c_ends_a_sweep_with_130_and_one_line(tmp_path: Path) -> None:
    """SIGINT to the process group of `sil sweep` (workers included), as Ctrl-C does."""
    code = ("import functools, sys; from sil.batch import sweep\n"
            "sweep.run_sweep = functools.partial(sweep.run_sweep, "
            "runner='tests.batch.fakes:slow_runner')\n"
            "from sil import cli as main_cli\n"
            "sys.exit(main_cli.main(sys.argv[1:]))\n")
    out = tmp_path / "out"
    # two quick points finish, two slow ones are running when the interrupt comes
    argv = [sys.executable, "-c", code, "sweep", str(_spec_file(tmp_path, [60, 70, 190, 200])),
            "--out", str(out), "--workers", "2", "--no-plots", "--quiet"]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 90
        cache = out / "runs"
        while time.monotonic() < deadline:
            if cache.exists() and len([p for p in cache.iterdir()
                                       if p.is_dir() and not p.name.startswith(".")]) == 2:
                break
            time.sleep(0.2)
        time.sleep(1.0)
        group = _group_pids(proc.pid)  # the client, nannies, workers, run processes
        os.killpg(proc.pid, signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
        # what the client did not wait for (a run process watching for its worker's end,
        # the resource tracker) follows within a second or two
        deadline = time.monotonic() + 5.0
        while (left := _group_pids(proc.pid)) and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    # among them the run processes: children of the workers, the client's children
    assert len([p for p, grand in group.items() if grand == proc.pid]) >= 2, group
    assert not left, f"processes outlived the sweep: {left}"
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("sil sweep: interrupted after"), lines
    info = json.loads((out / "sweep.json").read_text())
    assert info["interrupted"] and info["points"] == 4 and info["points_done"] <= 2
    assert [r["speed_kmh"] for r in table.read(out / "points.parquet")] == [
        60.0, 70.0][:info["points_done"]]


def test_a_finished_sweep_prints_no_shutdown_traceback(tmp_path: Path) -> None:
    """A whole `sil sweep` on a LocalCluster of worker processes: stderr stays empty."""
    code = ("import functools, sys; from sil.batch import sweep\n"
            "sweep.run_sweep = functools.partial(sweep.run_sweep, "
            "runner='tests.batch.fakes:threshold_runner')\n"
            "from sil import cli\n"
            "sys.exit(cli.main(sys.argv[1:]))\n")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    for _ in range(2):
        out = tmp_path / f"out{_}"
        proc = subprocess.run(
            [sys.executable, "-c", code, "sweep", str(_spec_file(tmp_path, [60, 70, 80])),
             "--out", str(out), "--workers", "2", "--no-plots", "--quiet"],
            capture_output=True, text=True, env=env, timeout=120, check=False)
        assert proc.returncode == 0, proc.stderr
        assert [ln for ln in proc.stderr.splitlines() if ln.strip()] == []
        assert "3 points (3 run" in proc.stdout


def test_interrupted_sweep_keeps_finished_points(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """KeyboardInterrupt while collecting: the table holds what finished, flagged."""
    real = Engine.completed

    def two_then_interrupt(self):
        for n, item in enumerate(real(self)):
            if n == 2:
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(Engine, "completed", two_then_interrupt)
    s = spec.parse({"base": {"maneuver": "dlc"}, "grid": {"speed": [60, 70, 80, 90]}})
    info = run_sweep(s, tmp_path, workers=1, progress=False, processes=False,
                     runner="tests.batch.fakes:threshold_runner")
    assert info["interrupted"] and info["points_done"] == 2
    rows = table.read(tmp_path / "points.parquet")
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)


def test_quiet_shutdown_stops_heartbeats_and_drops_only_that_log() -> None:
    """The one log record of a heartbeat cut off by the cluster's shutdown is dropped."""
    import logging

    from sil.batch.worker_setup import HEARTBEAT_FAILED, quiet_shutdown

    class Callback:
        running = True

        def stop(self) -> None:
            self.running = False

    class FakeWorker:
        def __init__(self) -> None:
            self.periodic_callbacks = {"heartbeat": Callback(), "keep-alive": Callback()}

    worker = FakeWorker()
    log = logging.getLogger("distributed.worker")
    before = list(log.filters)
    # engines with thread workers in this process may have added it already
    log.filters[:] = [f for f in before if type(f).__name__ != "_DropShutdownHeartbeat"]
    try:
        quiet_shutdown(worker)
        quiet_shutdown(worker)  # twice: one filter
        assert not worker.periodic_callbacks["heartbeat"].running
        assert worker.periodic_callbacks["keep-alive"].running
        assert sum(type(f).__name__ == "_DropShutdownHeartbeat" for f in log.filters) == 1

        def rec(msg: str) -> logging.LogRecord:
            return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, msg,
                                     None, None)

        assert not log.filter(rec(HEARTBEAT_FAILED))
        assert log.filter(rec("Unexpected exception during heartbeat. Closing worker."))
    finally:
        log.filters[:] = before


def test_expected_duration_is_the_built_maneuvers() -> None:
    """The longest-first order of a sweep uses the duration the run will have: against
    the maneuver actually built for the point (course maneuvers scale with speed)."""
    from sil.batch.params import point_config
    from sil.batch.sweep import expected_duration_s
    from sil.rig.run import build_maneuver

    for params in ({"maneuver": "dlc", "speed": 60}, {"maneuver": "dlc", "speed": 97.5},
                   {"maneuver": "slalom", "speed": 70}, {"maneuver": "step-yaw"},
                   {"maneuver": "circle", "duration": 12.5}):
        cfg = point_config(params)
        assert expected_duration_s(cfg) == pytest.approx(build_maneuver(cfg).duration_s,
                                                         rel=0.02), params
