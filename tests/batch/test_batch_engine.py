"""The Dask engine: sweeps equal single `sil run`s, on a LocalCluster and on a real cluster.

Oracles: `sil run --mode lockstep` itself (a lockstep run is deterministic, so a sweep's
row must equal the summary of the same run made alone, field for field, wall-clock fields
aside); a cluster of `dask scheduler` + `dask worker` processes must give the same table
as the LocalCluster; a cache hit is by definition a run not executed again (its files
keep their modification times); a synthetic runner with a known threshold for the
envelope bisection (the search must bracket it within the tolerance).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from sil import cli
from sil.batch import envelope, spec, table
from sil.batch.criterion import Criterion
from sil.batch.engine import Engine, EngineError
from sil.batch.schema import metric_names, metric_row
from sil.batch.sweep import run_sweep
from sil.rig.config import RunConfig
from sil.rig.run import WALL_CLOCK_FIELDS, deterministic_view
from tests.batch.fakes import THRESHOLD_KMH

SPEEDS = (70, 80)
CONSTRAINTS = ("box", "afv")
SPEC = {"name": "engine-2x2", "base": {"maneuver": "step-yaw"},
        "grid": {"speed": list(SPEEDS), "constraint": list(CONSTRAINTS)}}
#: Row columns that depend on where and when a point ran, not on the run.
PLACE_COLUMNS = {"host", "run_dir", "cached", "ecu_step_ms.p50", "ecu_step_ms.p99",
                 "ecu_step_ms.max", *WALL_CLOCK_FIELDS}


@pytest.fixture(scope="module")
def single_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[float, str], dict]:
    """The four points, each by `sil run --mode lockstep` (in this process)."""
    root = tmp_path_factory.mktemp("single")
    out = {}
    for speed in SPEEDS:
        for constraint in CONSTRAINTS:
            d = root / f"{speed}-{constraint}"
            rc = cli.main(["run", "step-yaw", "--mode", "lockstep", "--speed", str(speed),
                           "--constraint", constraint, "--no-plots", "--quiet", "--out", str(d)])
            assert rc == 0
            out[(float(speed), constraint)] = json.loads((d / "summary.json").read_text())
    return out


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("sweep-local")
    info = run_sweep(spec.parse(SPEC), out, workers=2, progress=False)
    return out, info


def _comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in PLACE_COLUMNS}


def test_local_sweep_rows_equal_single_runs(local_sweep, single_runs) -> None:
    out, info = local_sweep
    assert info["cluster"]["workers"] == 2 and info["cluster"]["threads_per_worker"] == [1]
    assert (info["points"], info["executed"], info["failed"]) == (4, 4, 0)
    rows = table.read(out / "points.parquet")
    assert len(rows) == 4 and [r["point"] for r in rows] == [0, 1, 2, 3]
    for row in rows:
        ref = single_runs[(row["speed_kmh"], row["constraint"])]
        expected = metric_row(deterministic_view(ref))
        for name, value in expected.items():
            if name in PLACE_COLUMNS:
                continue
            assert row[name] == value, name
        assert row["status"] == "ok" and row["error"] is None
        stored = json.loads((Path(row["run_dir"]) / "summary.json").read_text())
        assert deterministic_view(stored) == deterministic_view(ref)
        assert (Path(row["run_dir"]) / "trace.csv").stat().st_size > 0
    csv_lines = (out / "points.csv").read_text().splitlines()
    assert len(csv_lines) == 5 and "max_yaw_rate_error_deg_s" in csv_lines[0]
    sweep = json.loads((out / "sweep.json").read_text())
    assert sweep["spec"] == SPEC and len(sweep["code_version"]) == 16
    assert sweep["machine"]["cpu_count"] == os.cpu_count()
    for fig in sweep["figures"]:
        assert (out / fig).read_bytes()[:4] == b"\x89PNG"


def test_cache_hits_rerun_nothing(local_sweep) -> None:
    out, _ = local_sweep
    rows = table.read(out / "points.parquet")
    stamps = {r["run_dir"]: (Path(r["run_dir"]) / "run_meta.json").stat().st_mtime_ns
              for r in rows}
    again_dir = out / "again"
    info = run_sweep(spec.parse(SPEC), again_dir, workers=2, progress=False,
                     cache_dir=out / "runs", plots=False)
    assert (info["executed"], info["cached"]) == (0, 4)
    assert info["cluster"]["workers"] == 0  # no cluster was even started
    again = table.read(again_dir / "points.parquet")
    assert all(r["cached"] for r in again)
    assert [_comparable(r) for r in again] == [_comparable(r) for r in rows]
    assert {r["run_dir"]: (Path(r["run_dir"]) / "run_meta.json").stat().st_mtime_ns
            for r in again} == stamps


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def _run_processes(pid: int) -> list[int]:
    """The run processes under process ``pid`` (spawned children of its children)."""
    import psutil

    found = []
    for child in psutil.Process(pid).children():
        for grand in child.children():
            cmd = " ".join(grand.cmdline())
            if "spawn_main" in cmd and "resource_tracker" not in cmd:
                found.append(grand.pid)
    return found


@pytest.mark.timeout(300)
@pytest.mark.parametrize("daemon", [True, False], ids=["daemonic-fallback", "run-process"])
def test_real_scheduler_and_workers_give_the_same_table(local_sweep, tmp_path: Path,
                                                        daemon: bool) -> None:
    """`dask scheduler` and `dask worker --nworkers 2 --nthreads 1` as separate processes:
    with Dask's default daemonic workers the runs stay in the workers' task threads, with
    ``DASK_DISTRIBUTED__WORKER__DAEMON=False`` each worker has its run process."""
    out_local, _ = local_sweep
    dask_cli = str(Path(sys.executable).parent / "dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = []
    try:
        procs.append(subprocess.Popen(
            [dask_cli, "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], stdout=subprocess.DEVNULL,
            stderr=(logs / "scheduler.log").open("w")))
        procs.append(subprocess.Popen(
            [dask_cli, "worker", address, "--nworkers", "2", "--nthreads", "1",
             "--no-dashboard", "--host", "127.0.0.1"], stdout=subprocess.DEVNULL,
            stderr=(logs / "worker.log").open("w"), cwd=tmp_path,
            env=dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON=str(daemon))))
        out = tmp_path / "sweep-cluster"
        info = run_sweep(spec.parse(SPEC), out, scheduler=address, workers=2, progress=False,
                         plots=False)
        assert info["cluster"]["scheduler"] == address and not info["cluster"]["local_cluster"]
        assert info["cluster"]["workers"] == 2 and info["executed"] == 4
        assert len(_run_processes(procs[1].pid)) == (0 if daemon else 2)
        remote = table.read(out / "points.parquet")
        local = table.read(out_local / "points.parquet")
        assert [_comparable(r) for r in remote] == [_comparable(r) for r in local]
    finally:
        for proc in reversed(procs):
            _stop(proc)
    assert all(p.poll() is not None for p in procs)


def test_unreachable_scheduler_is_an_engine_error(tmp_path: Path) -> None:
    port = _free_port()
    with pytest.raises(EngineError, match="cannot reach the Dask scheduler"), Engine(
            tmp_path, scheduler=f"tcp://127.0.0.1:{port}", connect_timeout_s=2,
            progress=False) as eng:
        eng.add(RunConfig(maneuver="step-yaw", mode="lockstep"))


def test_connect_timeout_flag_bounds_the_wait_for_an_unreachable_scheduler(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Oracle: the flag's value reaches the engine, so the one-line error names it."""
    path = tmp_path / "s.toml"
    path.write_text('[base]\nmaneuver = "step-yaw"\n[grid]\nspeed = [70]\n')
    rc = cli.main(["sweep", str(path), "--out", str(tmp_path / "o"), "--quiet",
                   "--scheduler", f"tcp://127.0.0.1:{_free_port()}", "--connect-timeout", "1.5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "after 1.5 s" in err[0], err


def test_a_point_that_raises_is_a_failed_row(tmp_path: Path) -> None:
    s = spec.parse({"base": {"maneuver": "dlc"},
                    "grid": {"speed": [70, 90], "constraint": ["box", "afv"]}})
    info = run_sweep(s, tmp_path, workers=2, progress=False, processes=False,
                     runner="tests.batch.fakes:box_raises_runner")
    assert (info["executed"], info["failed"]) == (4, 2)
    rows = table.read(tmp_path / "points.parquet")
    assert len(rows) == 4
    for row in rows:
        if row["constraint"] == "box":
            assert row["status"] == "failed" and row["cones_struck"] is None
            assert row["error"] == f"RuntimeError: synthetic failure at {row['speed_kmh']:g} km/h"
            assert row["speed_kmh"] in (70.0, 90.0) and row["run_dir"] is None
        else:
            assert row["status"] == "ok" and row["error"] is None
            assert row["cones_struck"] == 0
    assert len(info["failures"]) == 2 and "Traceback" in info["failures"][0]["error"]
    # failed points are not cached: a re-run tries them again
    again = run_sweep(s, tmp_path, workers=2, progress=False, processes=False, plots=False,
                      runner="tests.batch.fakes:box_raises_runner")
    assert (again["cached"], again["executed"], again["failed"]) == (2, 2, 2)


@pytest.mark.timeout(240)
def test_a_worker_that_dies_is_retried(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The run kills its worker process once; Dask reschedules it on a new worker."""
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.setenv("SIL_TEST_MARKER_DIR", str(markers))
    cfg = RunConfig(maneuver="dlc", mode="lockstep", speed_kmh=75.0)
    with Engine(tmp_path / "cache", workers=1, progress=False,
                runner="tests.batch.fakes:dies_once_runner") as eng:
        records = eng.run([cfg])
    (rec,) = records.values()
    assert "error" not in rec, rec.get("error")
    assert (markers / "died-75").exists() and rec["summary"]["cones_struck"] == 0


def test_envelope_bisection_finds_the_known_threshold(tmp_path: Path) -> None:
    """Against a synthetic car that passes up to THRESHOLD_KMH x mu."""
    names = metric_names(RunConfig(maneuver="dlc", mode="lockstep"))
    crit = Criterion.parse("cones_struck == 0 and peak_sideslip_deg < 6", names)
    factors = envelope.parse_over("constraint", {})
    targets = envelope.targets(["dlc"], factors, {})
    search = envelope.Search(targets, [1.0, 0.7], "speed", 60.0, 120.0, 1.0, crit)
    with Engine(tmp_path / "cache", workers=2, processes=False, progress=False,
                runner="tests.batch.fakes:threshold_runner") as eng:
        results = search.run(eng)
    assert len(results) == 8
    for res in results:
        limit = THRESHOLD_KMH[res.target.value] * res.mu
        if limit < 60.0:
            assert res.status == "none-pass" and res.max_pass is None
        else:
            assert res.status == "bracketed", (res.target.label, res.mu)
            assert res.max_pass <= limit < res.min_fail
            assert res.min_fail - res.max_pass <= 1.0
            # bisection: two ends plus about log2(60 / 1) probes
            assert len(res.probes) <= 2 + 7
    assert next(r for r in results if r.target.value == "afv" and r.mu == 1.0).target.is_default
    paths = envelope.write_report(results, "speed_kmh", crit.text, tmp_path,
                                  {"from": 60.0, "to": 120.0, "tol": 1.0})
    md = paths[1].read_text()
    assert "| dlc | 1 | constraint | afv | True | 101.25 | 102.188 | bracketed | 8 |" in md
    assert "none-pass" in md
    from sil.batch.plots import envelope_figures

    (png,) = envelope_figures(results, "speed_kmh", 60.0, 120.0, tmp_path)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_envelope_all_pass_and_shared_runs(tmp_path: Path) -> None:
    """A range entirely below the threshold passes; the baseline's runs are shared."""
    crit = Criterion.parse("cones_struck == 0", {"cones_struck"})
    targets = envelope.targets(["dlc"], envelope.parse_over("constraint=afv,load", {}), {})
    search = envelope.Search(targets, [1.0], "speed", 60.0, 80.0, 2.0, crit)
    with Engine(tmp_path / "cache", workers=1, processes=False, progress=False,
                runner="tests.batch.fakes:threshold_runner") as eng:
        results = search.run(eng)
        executed = eng.executed
    assert all(r.status == "all-pass" and r.max_pass == 80.0 for r in results)
    # 5 targets x 2 probes; constraint=afv and load=ltrpz are the same config (the baseline)
    assert len(results) == 5 and executed == 8


def test_sil_envelope_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`sil envelope` on real lockstep step-yaw runs: a criterion every probe meets gives
    all-pass, one no probe meets none-pass; report, table and figure are written."""
    out = tmp_path / "env"
    argv = ["envelope", "--maneuver", "step-yaw", "--vary", "speed", "--from", "60", "--to",
            "80", "--tol", "20", "--over", "constraint=box|afv", "--mu", "1.0", "--workers",
            "2", "--out", str(out), "--quiet"]
    assert cli.main([*argv, "--criterion", "bus_check.ok and limit_violations == 0"]) == 0
    doc = json.loads((out / "envelope.json").read_text())
    assert [r["status"] for r in doc["results"]] == ["all-pass", "all-pass"]
    assert all(r["max_pass_speed_kmh"] == 80.0 and r["runs"] == 2 for r in doc["results"])
    assert (doc["executed"], doc["vary"], doc["over"]) == (4, "speed_kmh", ["constraint"])
    assert (out / "envelope_step-yaw.png").read_bytes()[:4] == b"\x89PNG"
    assert "| step-yaw | 1 | constraint | afv | True | 80 | - | all-pass | 2 |" in (
        out / "envelope.md").read_text()
    assert len((out / "envelope.csv").read_text().splitlines()) == 3
    # same runs again, from the cache, under a criterion nothing meets
    assert cli.main([*argv, "--criterion", "peak_sideslip_deg < 0"]) == 0
    doc = json.loads((out / "envelope.json").read_text())
    assert [r["status"] for r in doc["results"]] == ["none-pass", "none-pass"]
    assert doc["executed"] == 0 and doc["cached"] == 4
    capsys.readouterr()


def test_sil_sweep_command_from_the_cache(local_sweep, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """`sil sweep SPEC --out DIR --cache ...`: exit 0, the same table, nothing run."""
    out_local, _ = local_sweep
    path = tmp_path / "spec.toml"
    path.write_text('name = "engine-2x2"\n[base]\nmaneuver = "step-yaw"\n[grid]\n'
                    'speed = [70, 80]\nconstraint = ["box", "afv"]\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--cache", str(out_local / "runs"),
                     "--quiet", "--no-plots"]) == 0
    assert "4 points (0 run, 4 cached, 0 failed)" in capsys.readouterr().out
    assert [_comparable(r) for r in table.read(out / "points.parquet")] == [
        _comparable(r) for r in table.read(out_local / "points.parquet")]
