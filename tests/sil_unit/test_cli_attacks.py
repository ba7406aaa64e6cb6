"""Hostile input to the command lines a new user meets first: an output path that is a
folder, a bit rate of zero, a free-length run too long to build, a step-yaw shorter than
its step, an FMU path that is a folder, and a forced re-run over an earlier run's files.

Oracle: the house rule for bad input (README: one line ``PROG: error: ...``, exit 2, no
traceback, nothing started) and, for ``--force``, README's promise that no record of an
earlier run survives into the new one.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ecu import reference as reference_file
from sil.rig import validate
from sil.scenario import maneuvers


def _run(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *argv], capture_output=True, text=True, check=False,
                          timeout=120)


def _one_line_exit_2(res: subprocess.CompletedProcess, prog: str, needle: str) -> None:
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"{prog}: error: ") and "Traceback" not in res.stderr
    assert needle in lines[0], (needle, lines[0])


@pytest.mark.parametrize("flag", ["--stats-out", "--rows-out"])
def test_ecu_output_path_that_is_a_folder_is_refused_before_the_run(flag, tmp_path) -> None:
    ref = tmp_path / "ref.json"
    reference_file.save(maneuvers.build("step-yaw", speed_mps=22.2).reference, ref)
    res = _run(["-m", "ecu", "--interface", "virtual", "--channel", "attack", "--reference",
                str(ref), "--duration", "0.05", flag, str(tmp_path)])
    _one_line_exit_2(res, "python -m ecu", f"{tmp_path}: is a folder")
    assert "ecu: bus" not in res.stderr  # refused before the bus was opened


def test_ecu_cpu_it_may_not_run_on_is_refused_before_the_run(tmp_path) -> None:
    """Oracle: the CPUs the kernel lets this process use (``os.sched_getaffinity``)."""
    ref = tmp_path / "ref.json"
    reference_file.save(maneuvers.build("step-yaw", speed_mps=22.2).reference, ref)
    cpu = max(os.sched_getaffinity(0)) + 1
    res = _run(["-m", "ecu", "--interface", "virtual", "--channel", "attack", "--reference",
                str(ref), "--duration", "0.05", "--cpu", str(cpu)])
    _one_line_exit_2(res, "python -m ecu", f"--cpu {cpu}: not a CPU this process may run on")
    assert "ecu: bus" not in res.stderr


@pytest.mark.parametrize("flag", ["--stats-out", "--rows-out"])
def test_plant_output_path_that_is_a_folder_is_refused_before_the_run(flag, tmp_path) -> None:
    res = _run(["-m", "plant", "--interface", "virtual", "--channel", "attack",
                "--duration", "0.05", flag, str(tmp_path)])
    _one_line_exit_2(res, "python -m plant", f"{tmp_path}: is a folder")


@pytest.mark.parametrize("bitrate", ["0", "-1", "2000000", "5e5"])
@pytest.mark.parametrize("argv", [["-m", "dbc", "busload"], ["-m", "sil.cli", "busload"]],
                         ids=["dbc", "sil"])
def test_busload_bitrate_out_of_range_is_one_line(argv, bitrate) -> None:
    res = _run([*argv, "--bitrate", bitrate])
    prog = "python -m dbc" if argv[1] == "dbc" else "sil"
    _one_line_exit_2(res, prog, "argument --bitrate: expected")
    assert "[10000, 1e+06] bit/s" in res.stderr


def test_dbc_unknown_command_is_one_line() -> None:
    _one_line_exit_2(_run(["-m", "dbc", "nosuch"]), "python -m dbc", "invalid choice")


def test_busload_at_a_valid_bitrate_scales_the_load() -> None:
    """Oracle: a frame's share of the bus is its bits over the bit rate, so halving the
    rate doubles the total load."""
    def total(bitrate: str) -> float:
        res = _run(["-m", "dbc", "busload", "--bitrate", bitrate])
        assert res.returncode == 0, res.stderr
        return float(res.stdout.strip().splitlines()[-1].split(":")[-1].strip(" %"))

    assert total("250000") == pytest.approx(2.0 * total("500000"), abs=0.11)


@pytest.mark.parametrize(("flags", "needle"), [
    (["circle", "--duration", "1e5"], "argument --duration: expected a number in (0, 3600] s"),
    (["circle", "--duration", "3600.001"], "(0, 3600] s"),
    (["step-yaw", "--duration", "0.5"], "--duration 0.5: step-yaw steps at 1 s"),
    (["step-yaw", "--duration", "1"], "--duration 1: step-yaw steps at 1 s"),
    (["dlc", "--plant-fmu", "{tmp}"], "--plant-fmu {tmp}: is a folder"),
])
def test_sil_run_bad_duration_and_fmu_folder(flags, needle, tmp_path) -> None:
    flags = [f.replace("{tmp}", str(tmp_path)) for f in flags]
    out = tmp_path / "out"
    res = _run(["-m", "sil.cli", "run", *flags, "--mode", "lockstep", "--no-plots",
                "--out", str(out)])
    _one_line_exit_2(res, "sil", needle.replace("{tmp}", str(tmp_path)))
    assert not out.exists()


def test_run_api_checks_the_duration_range_too() -> None:
    from sil.rig.config import RunConfig

    with pytest.raises(ValueError, match=r"--duration: expected a number in \(0, 3600\] s"):
        validate.check_config(RunConfig(maneuver="circle", mode="lockstep", duration_s=1e6))


def test_force_clears_every_file_a_run_writes(tmp_path: Path) -> None:
    """Every file name a run or its plots write is a record ``--force`` deletes (a plot or
    a launcher error of an earlier run left beside the new records would be taken for
    the new run's)."""
    src = Path(validate.__file__).parents[1]
    written = set()
    import re

    for py in [*src.glob("rig/*.py"), *src.glob("scenario/*.py")]:
        written |= set(re.findall(r'"([a-z_]+\.(?:png|txt|json|jsonl|npy|csv|blf|log|stderr))"',
                                  py.read_text()))
    written -= {"sweep.json"}  # not a run's record
    missing = sorted(written - set(validate.RECORD_FILES))
    assert missing == [], missing
    for name in validate.RECORD_FILES:
        (tmp_path / name).write_text("old")
    validate.prepare_out(tmp_path, force=True)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [
    ["run", "dlc", "--mode", "lockstep", "--out", ""],
    ["run", "dlc", "--plant-fmu", ""],
    ["study", "paper", "--out", ""],
    ["study", "paper", "--cache", " "],
    ["sweep", "", "--out", "{tmp}"],
    ["sweep", "{tmp}/s.toml", "--out", ""],
    ["envelope", "--from", "60", "--to", "80", "--criterion", "cones_struck == 0", "--out", ""],
], ids=["run-out", "run-fmu", "study-out", "study-cache", "sweep-spec", "sweep-out",
        "envelope-out"])
def test_an_empty_path_is_bad_input_not_the_current_folder(argv, tmp_path) -> None:
    """``Path("")`` is ``.``: an empty --out once wrote a whole study's figures into the
    folder the user stood in."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    res = subprocess.run([sys.executable, "-m", "sil.cli", *argv], capture_output=True,
                         text=True, check=False, timeout=120, cwd=tmp_path)
    prog = "sil" if argv[0] == "run" else f"sil {argv[0]}"
    _one_line_exit_2(res, prog, "expected a path, got an empty string")
    assert list(tmp_path.iterdir()) == []


def test_study_with_an_empty_groups_list_is_refused(tmp_path) -> None:
    res = _run(["-m", "sil.cli", "study", "paper", "--groups", "", "--out",
                str(tmp_path / "out")])
    _one_line_exit_2(res, "sil study", "--groups: unknown groups []")
    assert not (tmp_path / "out").exists()


def test_sweep_spec_that_is_not_utf8_is_one_line(tmp_path) -> None:
    spec = tmp_path / "s.toml"
    spec.write_bytes(b"\xff\xfe name = 1")
    res = _run(["-m", "sil.cli", "sweep", str(spec), "--out", str(tmp_path / "out")])
    _one_line_exit_2(res, "sil sweep", f"spec {spec} is not UTF-8 text")
    assert not (tmp_path / "out").exists()
