"""The virtual tire test rig and the fit of the ECU's brush model (sil/tirefit.py)."""

from __future__ import annotations

import dataclasses
import shutil
import tomllib

import numpy as np
import pytest
from scipy.optimize import least_squares

from ecu.calibration import Calibration
from plant import VehicleParams
from plant.params import PRESET_DIR
from sil import tirefit
from sil.cli import main as sil_main

CAR = VehicleParams.load("default")


def test_fit_of_a_brush_plant_returns_its_own_parameters():
    """Oracle: the data's generating model. A plant on the brush tire (20, 17, mu 1) is
    fitted back exactly by the ECU's brush model, with zero residual."""
    fit = tirefit.fit_brush(dataclasses.replace(CAR, tire_model="brush"))
    assert fit.cs_per_fz == pytest.approx(CAR.cs_per_fz, rel=1e-9)
    assert fit.ca_per_fz == pytest.approx(CAR.ca_per_fz, rel=1e-9)
    assert fit.mu_nominal == pytest.approx(1.0, rel=1e-9)
    assert fit.rows[-1]["max_n"] < 1e-6


def test_fit_equals_scipy_least_squares_and_is_a_minimum():
    """Oracle: scipy.optimize.least_squares (trust-region reflective) on the same residual;
    and the cost rises when any parameter moves 0.5 % either way."""
    data = tirefit.run_rig(CAR)
    fit = tirefit.fit_brush(CAR)
    theta = np.array([fit.cs_per_fz, fit.ca_per_fz, fit.mu_nominal])
    ref = least_squares(lambda t: tirefit.brush_residual(t, data), [20.0, 17.0, 1.0],
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    np.testing.assert_allclose(theta, ref.x, rtol=1e-6)
    cost = float(np.sum(tirefit.brush_residual(theta, data) ** 2))
    for j in range(3):
        for s in (-1.0, 1.0):
            t = theta.copy()
            t[j] *= 1.0 + s * 0.005
            assert np.sum(tirefit.brush_residual(t, data) ** 2) > cost


def test_rig_sweep_and_residual_statistics():
    """The rig covers pure x, pure y and combined slip at three loads; the "all" row is the
    RMS / max of the vector force error over every point (checked by hand here)."""
    data = tirefit.run_rig(CAR)
    assert set(np.unique(data.test)) == {"pure-x", "pure-y", "combined"}
    np.testing.assert_allclose(np.unique(data.fz_n), tirefit.rig_loads_n(CAR))
    pure_y = data.test == "pure-y"
    assert np.all(data.kappa[pure_y] == 0.0) and np.all(data.fy_n[pure_y] * data.alpha_rad[
        pure_y] <= 0.0)  # paper sign on the rig too
    fit = tirefit.fit_brush(CAR)
    theta = np.array([fit.cs_per_fz, fit.ca_per_fz, fit.mu_nominal])
    r = tirefit.brush_residual(theta, data)
    err = np.hypot(r[: data.kappa.size], r[data.kappa.size :])
    last = fit.rows[-1]
    assert last["rms_n"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert last["max_n"] == pytest.approx(err.max())
    assert len(fit.rows) == 3 * 4 + 1


def test_write_calibration_keeps_every_other_line(tmp_path):
    """Only the three [tire] values change; comments, order and other sections stay."""
    src = Calibration.load("default")
    path = tmp_path / "cal.toml"
    shutil.copy(tirefit.calibration_path("default"), path)
    before = path.read_text().splitlines()
    tirefit.write_calibration(path, {"cs_per_fz": 18.5, "ca_per_fz": 15.25, "mu_nominal": 0.9})
    after = path.read_text().splitlines()
    changed = [(a, b) for a, b in zip(before, after, strict=True) if a != b]
    assert len(changed) == 3
    for a, b in changed:
        if "#" in a:
            assert a[a.index("#"):] == b[b.index("#"):]
    cal = Calibration.load(path)
    assert (cal.cs_per_fz, cal.ca_per_fz, cal.mu_nominal) == (18.5, 15.25, 0.9)
    assert cal.yaw_kp == src.yaw_kp and cal.relaxation_y_rear_m == src.relaxation_y_rear_m
    doc = tomllib.loads(path.read_text())
    assert doc["tire"]["cs_per_fz"] == 18.5
    with pytest.raises(ValueError, match=r"\[tire\] has no \['nope'\]"):
        tirefit.write_calibration(path, {"nope": 1.0})


def test_cli_fit_tire_writes_and_reports(tmp_path, capsys):
    path = tmp_path / "cal.toml"
    shutil.copy(tirefit.calibration_path("default"), path)
    tirefit.write_calibration(path, {"cs_per_fz": 10.0, "ca_per_fz": 10.0, "mu_nominal": 0.5})
    assert sil_main(["fit-tire", "--vehicle", "default", "--calibration", str(path),
                     "--write"]) == 0
    out = capsys.readouterr().out
    assert "fitted brush" in out and "rms N" in out and str(path) in out
    fit = tirefit.fit_brush(CAR)
    cal = Calibration.load(path)
    assert cal.ca_per_fz == pytest.approx(fit.ca_per_fz, abs=1e-4)


def _exit_2(argv: list[str], capsys) -> str:
    """``sil`` with ``argv``: exit 2 and the one error line it printed."""
    with pytest.raises(SystemExit) as exc:
        sil_main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_bad_input_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((PRESET_DIR / "default.toml").read_text().replace(
        'model = "magic-formula"', 'model = "mf"'))
    assert _exit_2(["fit-tire", "--vehicle", str(bad)], capsys) == (
        f"sil fit-tire: error: --vehicle: {bad}: [tire] model = 'mf' is not one of "
        "'magic-formula', 'brush'")
    # sil run: one line "sil: error: ...", exit 2
    _exit_2(["run", "dlc", "--mode", "lockstep", "--vehicle", str(bad)], capsys)
    good = tmp_path / "good.toml"
    shutil.copy(PRESET_DIR / "default.toml", good)
    assert "needs --calibration" in _exit_2(["fit-tire", "--vehicle", str(good), "--write"],
                                            capsys)
    for mu in ("0", "nan", "inf", "-1", "2"):
        assert "[0.05, 1.5]" in _exit_2(["fit-tire", "--mu", mu], capsys)


@pytest.mark.parametrize(("text", "needle"), [
    (None, "no calibration file"),
    ("garbage = [", "not valid TOML"),
    ("", "missing"),
])
def test_a_bad_calibration_to_write_is_refused_before_the_fit(tmp_path, capsys, text,
                                                              needle):
    """The file --write would change is checked first: nothing is fitted or written."""
    path = tmp_path / "cal.toml"
    if text is not None:
        path.write_text(text)
    line = _exit_2(["fit-tire", "--calibration", str(path), "--write"], capsys)
    assert line.startswith("sil fit-tire: error: --calibration") and needle in line, line
    assert capsys.readouterr().out == ""  # no fit report: refused before the fit
    if text is not None:
        assert path.read_text() == text


def test_calibration_without_write_is_refused(capsys):
    assert "add --write" in _exit_2(["fit-tire", "--calibration", "paper"], capsys)


def test_curve_summary_reads_the_peaks():
    """Oracle: the PAC2002 peak D/Fz = p_d1 + p_d2 dfz (mu = 1) of the plant tire, found by
    the rig's sweep within its resolution (0.01 slip ratio, 0.5 deg); a brush plant
    saturates at exactly mu = 1 inside the sweep."""
    c = CAR.magic_formula
    for row in tirefit.curve_summary(tirefit.run_rig(CAR)):
        dfz = (row["load_n"] - c.fz0_n) / c.fz0_n
        assert row["mu_x"] == pytest.approx(c.p_dx1 + c.p_dx2 * dfz, abs=2e-3)
        assert row["mu_y"] == pytest.approx(c.p_dy1 + c.p_dy2 * dfz, abs=2e-3)
        assert row["ky_per_fz"] > 10.0 and row["kx_per_fz"] > 10.0
    for row in tirefit.curve_summary(tirefit.run_rig(dataclasses.replace(CAR,
                                                                          tire_model="brush"))):
        assert row["mu_x"] == pytest.approx(1.0, rel=1e-12)
        assert row["mu_y"] == pytest.approx(1.0, rel=1e-12)
