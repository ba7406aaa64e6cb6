"""Sweep specs, run parameters and criteria: parsed and validated before anything runs.

Oracles: ``sil run``'s own parser (a value a sweep accepts is one ``sil run`` accepts, and
the RunConfig is the one ``sil run`` builds); the RunConfig dataclass (every field but
``mode`` is a parameter); Python's own evaluation of the same boolean expressions for the
criterion truth tables.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import pytest

from sil import cli
from sil.batch import params, spec
from sil.batch.criterion import Criterion, CriterionError
from sil.rig.config import RunConfig

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "sweep-small.toml"


def test_every_runconfig_field_but_mode_is_a_parameter() -> None:
    fields = {f.name for f in dataclasses.fields(RunConfig)}
    assert set(params.parameters()) == fields - {"mode"}
    assert params.lookup("speed").field == "speed_kmh"
    assert params.lookup("budget-ms").field == params.lookup("budget_ms").field == "budget_ms"
    assert params.lookup("fault").field == "faults"


def test_point_config_equals_sil_run_config() -> None:
    """The RunConfig of a point is the one `sil run` builds from the same flags."""
    argv = ["run", "slalom", "--speed", "72.5", "--constraint", "octagon", "--mu", "0.6",
            "--fault", "kill-ecu:1", "--mode", "lockstep"]
    expected = cli.run_config_from_args(cli.build_parser().parse_args(argv))
    got = params.point_config({"maneuver": "slalom", "speed": 72.5, "constraint": "octagon",
                               "mu": 0.6, "fault": "kill-ecu:1"})
    assert got == expected
    # sil run's default speed rule (60 km/h for the circle) applies to points too
    assert params.point_config({"maneuver": "circle"}).speed_kmh == 60.0
    assert params.point_config({}).mode == "lockstep"


def test_example_spec_is_a_2x2_dlc_grid() -> None:
    s = spec.load(EXAMPLE)
    assert len(s.configs) == 4 and {c.maneuver for c in s.configs} == {"dlc"}
    assert {(c.speed_kmh, c.constraint) for c in s.configs} == set(
        itertools.product((70.0, 90.0), ("box", "afv")))
    assert s.swept == ["speed_kmh", "constraint"]
    assert s.plot_axes == ("speed_kmh", "constraint")


def test_list_spec() -> None:
    s = spec.parse({"base": {"maneuver": "step-yaw"},
                    "point": [{"speed": 60}, {"speed": 70, "load": "st"}]})
    assert [(c.speed_kmh, c.load) for c in s.configs] == [(60.0, "ltrpz"), (70.0, "st")]
    assert s.swept == ["speed_kmh", "load"] and s.plot_axes == ("speed_kmh", "load")


BAD_SPECS = {
    "not_toml": ("[grid\nspeed = 1", "not valid TOML"),
    "unknown_top": ("[grdi]\nspeed = [1]", "unknown key(s) grdi"),
    "unknown_param": ("[grid]\nsped = [70, 80]", "unknown parameter 'sped'"),
    "bad_choice": ('[grid]\nconstraint = ["box", "squre"]', "invalid choice: 'squre'"),
    "bad_number": ('[grid]\nspeed = ["fast"]', "expected a number in [5, 200] km/h, got 'fast'"),
    "bool_number": ("[base]\nmu = true\n[grid]\nspeed = [70]", "mu = True: expected a number"),
    "empty_grid": ("[grid]\n", "[grid] is empty"),
    "grid_not_list": ("[grid]\nspeed = 80", "speed_kmh must be a non-empty list"),
    "empty_list": ("[grid]\nspeed = []", "speed_kmh must be a non-empty list"),
    "no_points": ('[base]\nmaneuver = "dlc"', "no points"),
    "both": ("[grid]\nspeed = [70]\n[[point]]\nspeed = 80", "either [grid] or [[point]]"),
    "twice": ("[base]\nspeed = 70\n[grid]\nspeed = [80]", "in both [base] and [grid]"),
    "alias_twice": ("[[point]]\nspeed = 70\nspeed_kmh = 80", "given twice"),
    "mode": ('[base]\nmode = "realtime"\n[grid]\nspeed = [70]', "unknown parameter 'mode'"),
    "plot_metric": ("[grid]\nspeed = [70, 80]\n[plot]\nmetrics = [\"max_lat_err\"]",
                    "unknown metric(s) max_lat_err"),
    "plot_axis": ("[grid]\nspeed = [70, 80]\n[plot]\nx = \"mu\"", "'mu' is not swept"),
    "bad_maneuver": ('[grid]\nmaneuver = ["dlc", "moose"]', "invalid choice: 'moose'"),
}


@pytest.mark.parametrize("name", sorted(BAD_SPECS))
def test_bad_spec_exits_2_with_one_line(name: str, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    text, fragment = BAD_SPECS[name]
    path = tmp_path / "spec.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sil sweep: error: "), err
    assert fragment in err[0]
    assert not out.exists()  # nothing ran, nothing written


def test_missing_spec_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "cannot read spec" in capsys.readouterr().err


@pytest.mark.parametrize("command", [
    ["sweep", str(EXAMPLE)],
    ["envelope", "--maneuver", "dlc", "--from", "60", "--to", "120", "--criterion",
     "cones_struck == 0"],
])
def test_unwritable_out_exits_2_with_one_line(command: list[str], tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """A folder under a file cannot be made: one line, exit 2, before anything runs."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert cli.main([*command, "--out", str(blocker / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write" in err[0], err


def test_bad_scheduler_is_quoted_as_typed(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["sweep", str(EXAMPLE), "--out", str(tmp_path), "--scheduler", "bogus"])
    assert "got 'bogus'" in capsys.readouterr().err


@pytest.mark.parametrize("flags", [["--workers", "0"], ["--scheduler", "nohost"],
                                   ["--connect-timeout", "0"], ["--connect-timeout", "nan"],
                                   ["--connect-timeout", "3600.1"]])
def test_bad_cluster_flags_exit_2(flags: list[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["sweep", str(EXAMPLE), "--out", str(tmp_path), *flags])
    assert exc.value.code == 2


# -- criteria ---------------------------------------------------------------------------

KNOWN = {"cones_struck", "peak_sideslip_deg", "bus_check.ok", "max_lateral_error_m", "ok"}


@pytest.mark.parametrize("text", [
    "__import__('os').system('true')", "open('x')", "cones_struck.__class__",
    "peak_sideslip_deg[0]", "peak_sideslip_deg + 1 < 6", "'a' == 'a'",
    "lambda: 1", "cones_struck if ok else 1", "[1][0] == 1", "cones_struck is None",
    "cones_struck in (0, 1)", "(cones_struck := 1)", "", "cones_struck ==",
])
def test_criterion_rejects_everything_but_comparisons(text: str) -> None:
    with pytest.raises(CriterionError):
        Criterion.parse(text, KNOWN)


def test_criterion_names_are_checked() -> None:
    with pytest.raises(CriterionError, match=r"unknown metric.*cones_hit"):
        Criterion.parse("cones_hit == 0", KNOWN)
    assert Criterion.parse("bus_check.ok and cones_struck == 0", KNOWN).names == {
        "bus_check.ok", "cones_struck"}


def test_criterion_truth_table_matches_python() -> None:
    """Same value as Python's own evaluation on every combination (None makes a
    comparison false)."""
    text = "(cones_struck == 0 and peak_sideslip_deg < 6) or not (-1 < max_lateral_error_m <= 2.5)"
    crit = Criterion.parse(text, KNOWN)
    for c, b, e in itertools.product((0, 1), (5.9, 6.0), (-1.0, 0.3, 2.5, 2.6)):
        py = (c == 0 and b < 6) or not (-1 < e <= 2.5)
        assert crit({"cones_struck": c, "peak_sideslip_deg": b, "max_lateral_error_m": e}) == py
    assert not Criterion.parse("peak_sideslip_deg < 6", KNOWN)({"peak_sideslip_deg": None})
    assert Criterion.parse("not peak_sideslip_deg < 6", KNOWN)({"peak_sideslip_deg": None})
    assert Criterion.parse("bus_check.ok", KNOWN)({"bus_check.ok": True})
    assert not Criterion.parse("ok == false", KNOWN)({"ok": True})


def test_criterion_of_the_issue_uses_real_summary_names() -> None:
    from sil.batch.schema import metric_names

    names = metric_names(RunConfig(maneuver="dlc", mode="lockstep"))
    Criterion.parse("cones_struck == 0 and peak_sideslip_deg < 6", names)
    assert names["bus_check.ok"] == "bool" and "ecu_step_ms.p99" in names


def test_envelope_bad_input_exits_2_before_running(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    base = ["envelope", "--maneuver", "dlc", "--from", "60", "--to", "120", "--out",
            str(tmp_path / "env"), "--quiet"]
    cases = [
        (["--criterion", "cones == 0"], "unknown metric(s) cones"),
        (["--criterion", "os.system('x')"], "Call not allowed"),
        (["--criterion", "cones_struck == 0", "--vary", "constraint"], "not a number"),
        (["--criterion", "cones_struck == 0", "--over", "speed"], "no fixed set of values"),
        (["--criterion", "cones_struck == 0", "--mu", "0.5,x"], "expected numbers"),
        (["--criterion", "cones_struck == 0", "--set", "actuators=warp"], "invalid choice"),
        (["--criterion", "cones_struck == 0", "--tol", "0"], "--tol must be > 0"),
    ]
    for extra, fragment in cases:
        assert cli.main([*base, *extra]) == 2, extra
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("sil envelope: error: "), err
        assert fragment in err[0], (extra, err)
    assert not (tmp_path / "env").exists()
    assert cli.main([*base[:4], "60", "--to", "50", "--criterion", "ok"]) == 2
