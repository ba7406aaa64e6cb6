"""The preset lookup both TOML loaders share (dbc.validate.preset_file)."""

from __future__ import annotations

from pathlib import Path

import pytest

from dbc.validate import InputError, preset_file
from ecu.calibration import Calibration
from plant.params import PRESET_DIR, VehicleParams


def test_a_name_is_the_folders_toml_and_a_path_is_kept(tmp_path: Path) -> None:
    (tmp_path / "alpha.toml").write_text("")
    assert preset_file("alpha", tmp_path, "vehicle") == tmp_path / "alpha.toml"
    elsewhere = tmp_path / "sub" / "beta.toml"  # need not exist: reading it reports that
    assert preset_file(elsewhere, tmp_path, "vehicle") == elsewhere
    assert preset_file(str(elsewhere), tmp_path, "vehicle") == elsewhere


def test_unknown_name_lists_the_folders_presets(tmp_path: Path) -> None:
    for name in ("zeta", "alpha"):
        (tmp_path / f"{name}.toml").write_text("")
    with pytest.raises(InputError) as err:
        preset_file("nosuch", tmp_path, "widget")
    assert str(err.value) == ("unknown widget preset 'nosuch' (expected alpha, zeta or a path "
                              "to a .toml file)")


@pytest.mark.parametrize(("load", "what"), [(VehicleParams.load, "vehicle"),
                                            (Calibration.load, "calibration")])
def test_both_loaders_say_the_same_line(load, what: str) -> None:
    with pytest.raises(InputError) as err:
        load("nosuch")
    assert str(err.value) == (f"unknown {what} preset 'nosuch' (expected default, paper or a "
                              "path to a .toml file)")


def test_both_loaders_find_their_presets() -> None:
    import ecu.calibration

    cal_dir = Path(ecu.calibration.__file__).parent
    assert VehicleParams.load("paper") == VehicleParams.load(PRESET_DIR / "paper.toml")
    assert Calibration.load("paper") == Calibration.load(cal_dir / "paper.toml")
