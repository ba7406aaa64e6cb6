"""The variable map: unit table, resolution against an FMU, bad maps as one-line errors."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib

import pytest

from plant.fmu.mapping import UNITS, MapError, load
from sil.cli import main as sil_main


def test_unit_table_factors() -> None:
    """Oracle: the definitions of the units (SI value of one unit)."""
    assert UNITS["km/h"] == ("speed", 1 / 3.6)
    assert UNITS["deg"][1] * 180 == pytest.approx(math.pi)
    assert UNITS["deg/s"][1] == UNITS["deg"][1]
    assert UNITS["rpm"][1] == pytest.approx(2 * math.pi / 60)
    assert UNITS["g"] == ("acceleration", 9.80665)
    assert UNITS["kN"][1] == 1e3 and UNITS["kN.m"][1] == 1e3 and UNITS["N.m"][1] == 1.0
    assert UNITS["mph"][1] == pytest.approx(1609.344 / 3600)


def test_default_map_fits_our_export(plant_fmu) -> None:
    m = load(plant_fmu)
    assert (m.actuators_model, m.sensors_model) == ("fmu", "rig")
    assert len(m.inputs) == 8 and all(b.factor == 1.0 for b in m.inputs.values())
    assert m.step_s == 0.001 and m.can_vary_step
    assert m.actuator_parameter is not None


def test_pointmass_map_converts_units_and_signs(pointmass_fmu, pointmass_map, tmp_path) -> None:
    m = load(pointmass_fmu, pointmass_map)
    assert m.inputs["steer_FL"].factor == pytest.approx(math.pi / 180)
    assert m.inputs["torque_RR"].factor == 1e3
    assert m.outputs["vx_mps"].factor == pytest.approx(1 / 3.6)
    assert m.outputs["ay_mps2"].factor == 9.80665
    assert m.outputs["roll_rad"].variable is None and m.outputs["roll_rad"].constant == 0.0
    flipped = pointmass_map.read_text().replace(
        'y_m = { name = "pos_y", unit = "m" }', 'y_m = { name = "pos_y", unit = "mm", sign = -1 }')
    (tmp_path / "m.toml").write_text(flipped)
    assert load(pointmass_fmu, tmp_path / "m.toml").outputs["y_m"].factor == -1e-3


def _edit(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new)


BAD_MAPS = {
    "missing variable": (('x_m = { name = "pos_x", unit = "m" }',
                          'x_m = { name = "pos_xx", unit = "m" }'), "has no variable 'pos_xx'"),
    "wrong causality": (('x_m = { name = "pos_x", unit = "m" }',
                         'x_m = { name = "T_fl", unit = "m" }'), "causality 'input'"),
    "unknown unit": (('heading_rad = { name = "psi_deg", unit = "deg" }',
                      'heading_rad = { name = "psi_deg", unit = "grad" }'), "unknown unit 'grad'"),
    "wrong dimension": (('vx_mps = { name = "speed_kmh", unit = "km/h" }',
                         'vx_mps = { name = "speed_kmh", unit = "deg" }'),
                        "measures angle, expected speed"),
    "missing signal": (('y_m = { name = "pos_y", unit = "m" }\n', ''), "y_m is missing"),
    "unknown signal": (('[outputs]\n', '[outputs]\nspeed = { value = 1.0 }\n'),
                       "unknown rig signal 'speed'"),
    "bad sign": (('x_m = { name = "pos_x", unit = "m" }',
                  'x_m = { name = "pos_x", unit = "m", sign = 2 }'), "sign must be 1 or -1"),
    "bad model": (('[actuators]\nmodel = "rig"', '[actuators]\nmodel = "both"'),
                  "model must be 'rig' or 'fmu'"),
    "not toml": (('[fmu]', '[fmu'), "not valid TOML"),
    "rig actuator signal given": (('[outputs]\n',
                                   '[outputs]\nsteer_rad_FL = { value = 0.0 }\n'),
                                  "comes from the rig's actuator model"),
}


@pytest.mark.parametrize("case", sorted(BAD_MAPS))
def test_bad_map_is_a_one_line_error_exit_2(case, pointmass_fmu, pointmass_map, tmp_path,
                                            capsys) -> None:
    (old, new), expect = BAD_MAPS[case]
    bad = tmp_path / "bad.toml"
    bad.write_text(_edit(pointmass_map.read_text(), old, new))
    with pytest.raises(MapError, match=expect.replace("(", r"\(")):
        load(pointmass_fmu, bad)
    with pytest.raises(SystemExit) as exc:
        sil_main(["run", "dlc", "--mode", "lockstep", "--plant-fmu", str(pointmass_fmu),
                  "--fmu-map", str(bad), "--out", str(tmp_path / "run")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sil: error: ") and expect in err[0], err
    assert not (tmp_path / "run").exists()  # nothing started


def test_plant_process_bad_map_exits_2_without_traceback(pointmass_fmu, pointmass_map,
                                                         tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(_edit(pointmass_map.read_text(), 'name = "pos_x"', 'name = "nope"'))
    r = subprocess.run([sys.executable, "-m", "plant", "--interface", "virtual", "--channel",
                        "x", "--fmu", str(pointmass_fmu), "--fmu-map", str(bad), "--duration",
                        "0.1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert "has no variable 'nope'" in r.stderr.strip().splitlines()[-1]


def test_missing_fmu_and_map_without_fmu_are_usage_errors(tmp_path, capsys) -> None:
    for argv in (["--plant-fmu", str(tmp_path / "none.fmu")],
                 ["--fmu-map", str(tmp_path / "m.toml")]):
        with pytest.raises(SystemExit) as exc:
            sil_main(["run", "dlc", "--mode", "lockstep", *argv])
        assert exc.value.code == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_pointmass_map_is_valid_toml(pointmass_map) -> None:
    assert tomllib.loads(pointmass_map.read_text())["actuators"]["model"] == "rig"
