"""Bad flags of ``sil study`` and bad run inputs reached through a sweep: one line
``PROG: error: ...``, exit 2, no traceback, nothing run.

Oracle: the house rule for bad input (README: one-line error, exit 2).
"""

from __future__ import annotations

import pytest

from sil.batch import params
from sil.batch.engine import EngineError
from sil.batch.params import SpecError
from sil.cli import main as sil_main


def _one_line_exit_2(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        sil_main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.fixture
def no_study(monkeypatch):
    """Fail the test if the study would start."""
    from sil.study import runner

    def started(*a, **k):
        raise AssertionError("the study started")

    monkeypatch.setattr(runner, "run_study", started)
    return runner


@pytest.mark.parametrize(("flags", "needle"), [
    (["--out", "{file}"], "--out {file}: exists and is not a folder"),
    (["--out", "/proc/no/such"], "--out /proc/no/such: cannot write"),
    (["--cache", "{file}"], "--cache {file}: exists and is not a folder"),
    (["--jobs", "0"], "argument --jobs: expected a number in [1, 1e+09]"),
    (["--jobs", "many"], "argument --jobs"),
    (["--scheduler", "nohost"], "argument --scheduler: expected tcp://HOST:PORT"),
    (["--groups", "Z"], "--groups: unknown groups ['Z']"),
    (["--groups", ","], "--groups: unknown groups []"),
    (["--mode", "realtime", "--scheduler", "tcp://127.0.0.1:1"],
     "--scheduler applies to --mode lockstep only"),
])
def test_study_bad_flags(flags, needle, tmp_path, capsys, no_study) -> None:
    file = tmp_path / "a_file"
    file.write_text("")
    argv = ["study", "paper", "--out", str(tmp_path / "out"),
            *[f.replace("{file}", str(file)) for f in flags]]
    line = _one_line_exit_2(argv, capsys)
    assert line.startswith("sil study: error: ")
    assert needle.replace("{file}", str(file)) in line, line


def test_study_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch) -> None:
    from sil.study import runner

    def unreachable(*a, **k):
        raise EngineError("cannot reach the Dask scheduler at tcp://127.0.0.1:1: Timed out")

    monkeypatch.setattr(runner, "run_study", unreachable)
    line = _one_line_exit_2(["study", "paper", "--out", str(tmp_path), "--scheduler",
                             "tcp://127.0.0.1:1"], capsys)
    assert line == ("sil study: error: cannot reach the Dask scheduler at tcp://127.0.0.1:1: "
                    "Timed out")


def test_sil_run_bad_fmu_says_sil_error(tmp_path, capsys) -> None:
    line = _one_line_exit_2(["run", "dlc", "--mode", "lockstep", "--plant-fmu",
                             str(tmp_path / "none.fmu")], capsys)
    assert line == f"sil: error: --plant-fmu: no such file: {tmp_path / 'none.fmu'}"
    broken = tmp_path / "broken.fmu"
    broken.write_text("x")
    line = _one_line_exit_2(["run", "dlc", "--mode", "lockstep", "--plant-fmu", str(broken)],
                            capsys)
    assert line.startswith("sil: error: FMU ") and "not a zip file" in line


def test_a_sweep_point_with_a_missing_fmu_is_a_spec_error(tmp_path) -> None:
    """A sweep reports a bad point of its spec (SpecError, one line), never exits from
    inside the point builder."""
    with pytest.raises(SpecError, match=r"--plant-fmu: no such file"):
        params.point_config({"maneuver": "dlc", "plant_fmu": str(tmp_path / "none.fmu")})
    with pytest.raises(SpecError, match=r"--fmu-map needs --plant-fmu"):
        params.point_config({"maneuver": "dlc", "fmu_map": str(tmp_path / "m.toml")})


@pytest.mark.parametrize(("out", "needle"), [
    ("{file}/x.fmu", "{file} is not a folder"),
    ("/proc/no/such/x.fmu", "cannot make its folder"),
    ("{dir}.fmu", "is a folder"),
    ("plant.zip", "must end in .fmu"),
])
def test_fmu_build_bad_out_is_one_line(out, needle, tmp_path, capsys) -> None:
    from plant.fmu.__main__ import main as fmu_main

    file = tmp_path / "a_file"
    file.write_text("")
    (tmp_path / "d.fmu").mkdir()
    subs = {"{file}": str(file), "{dir}": str(tmp_path / "d")}
    for k, v in subs.items():
        out, needle = out.replace(k, v), needle.replace(k, v)
    with pytest.raises(SystemExit) as exc:
        fmu_main(["build", "--out", out])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("python -m plant.fmu: error: "), err
    assert needle in err[0], err


def test_fmu_build_a_failed_write_is_one_line(tmp_path, capsys, monkeypatch) -> None:
    import plant.fmu.build as fmu_build
    from plant.fmu.__main__ import main as fmu_main

    def full(out, vehicle="default"):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(fmu_build, "build_fmu", full)
    with pytest.raises(SystemExit) as exc:
        fmu_main(["build", "--out", str(tmp_path / "x.fmu")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"python -m plant.fmu: error: --out {tmp_path / 'x.fmu'}: cannot write "
                   "(No space left on device)"]


def _batch_args(tmp_path):
    import argparse

    return argparse.Namespace(out=tmp_path / "out", cache=None)


def test_a_batch_command_interrupted_by_ctrl_c_is_one_line_and_130(tmp_path, capsys) -> None:
    from sil.cli import _interruptible

    def handler(args):
        raise KeyboardInterrupt

    assert _interruptible("sweep", handler)(_batch_args(tmp_path)) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"sil sweep: interrupted by SIGINT; the runs finished so far are kept in "
                   f"{tmp_path / 'out' / 'runs'} (the same command continues from there)"]


def test_a_batch_command_stopped_by_sigterm_unwinds_and_is_143(tmp_path, capsys) -> None:
    """SIGTERM raises where it lands, so the command's context managers (the Dask
    cluster) close; the previous SIGTERM handler is restored afterwards."""
    import os
    import signal
    import time

    from sil.cli import _interruptible

    closed = []

    def handler(args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(60)  # interrupted by the handler's exception at once
        finally:
            closed.append(True)
        return 0

    before = signal.getsignal(signal.SIGTERM)
    assert _interruptible("study", handler)(_batch_args(tmp_path)) == 143
    assert closed == [True]
    assert signal.getsignal(signal.SIGTERM) == before
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sil study: interrupted by SIGTERM; "), err

