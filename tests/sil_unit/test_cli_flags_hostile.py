"""Bad run inputs of ``sil run`` and reached through a sweep: one line
``PROG: error: ...``, exit 2, no traceback, nothing run.

Oracle: the house rule for bad input (README: one-line error, exit 2).
"""

from __future__ import annotations

import pytest

from sil.batch import params
from sil.batch.params import SpecError
from sil.cli import main as sil_main


def _one_line_exit_2(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exc:
        sil_main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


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
