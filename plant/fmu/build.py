"""Packing the plant as an FMU: the slave script, ``plant/`` and ``dbc/``, the vehicle preset."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import plant
from dbc.validate import preset_file
from plant.params import PRESET_DIR, VehicleParams

_SLAVE = Path(__file__).with_name("slave.py")
_SCRIPT_NAME = "vehicle_plant.py"
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc")


def preset_path(vehicle: str) -> Path:
    """The TOML file of a preset name or path (loaded once here so a bad one fails early)."""
    path = preset_file(vehicle, PRESET_DIR, "vehicle")
    VehicleParams.load(path)
    return path


def build_fmu(out: Path, vehicle: str = "default") -> Path:
    """Build the co-simulation FMU of the plant with ``vehicle`` embedded; returns its path."""
    from pythonfmu.builder import FmuBuilder

    import dbc

    toml = preset_path(vehicle)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="plant_fmu_") as tmp:
        stage = Path(tmp)
        script = stage / _SCRIPT_NAME
        shutil.copy2(_SLAVE, script)
        for pkg in (plant, dbc):
            src = Path(str(pkg.__file__)).parent
            shutil.copytree(src, stage / "pkgs" / src.name, ignore=_IGNORE)
        shutil.copy2(toml, stage / "pkgs" / "vehicle.toml")
        files = [stage / "pkgs" / "plant", stage / "pkgs" / "dbc", stage / "pkgs" / "vehicle.toml"]
        built = FmuBuilder.build_FMU(script, dest=out, project_files=files)
    return Path(built)
