"""Bad input, table-driven over every flag and file of ``sil run``, ``python -m ecu`` and
``python -m plant``: one line ``PROG: error: ...`` on stderr, exit 2, no traceback, and
nothing started (no out folder written).

Oracle: the house rule for bad input and the ranges stated in ``--help``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from ecu import reference as reference_file
from plant.params import PRESET_DIR
from sil.scenario import maneuvers

GOOD_TOML = (PRESET_DIR / "default.toml").read_text()
CAL_TOML = (Path(reference_file.__file__).parent / "calibration" / "default.toml").read_text()


def _files(tmp: Path) -> dict[str, Path]:
    """Every kind of broken input file, made fresh in ``tmp``."""
    f = {
        "missing.toml": None,
        "garbage.toml": "this is [not toml = ",
        "incomplete.toml": GOOD_TOML.replace("yaw_inertia_kgm2 = 1800.0", ""),
        "wrong_type.toml": GOOD_TOML.replace("sprung_kg = 1110.0", 'sprung_kg = "heavy"'),
        "negative_mass.toml": GOOD_TOML.replace("sprung_kg = 1110.0", "sprung_kg = -1110.0"),
        "nan_mass.toml": GOOD_TOML.replace("sprung_kg = 1110.0", "sprung_kg = nan"),
        "unknown_key.toml": GOOD_TOML.replace("[mass]", "[mass]\nsprung_kgg = 1.0"),
        "bool.toml": GOOD_TOML.replace("track_m = 1.48", "track_m = true"),
        "cal_incomplete.toml": CAL_TOML.replace("period_s = 0.010", ""),
        "cal_negative.toml": CAL_TOML.replace("tau_steer_s = 0.100", "tau_steer_s = -0.1"),
        "cal_int.toml": CAL_TOML.replace("alloc_qp_max_iter = 50", "alloc_qp_max_iter = 5.5"),
        "cal_unknown.toml": CAL_TOML.replace("[tire]", "[tyre]"),
        "ref_missing.json": None,
        "ref_empty.json": "",
        "ref_garbage.json": "{not json",
        "ref_list.json": "[1, 2]",
        "ref_schema.json": '{"format": "4wis-reference/1", "kind": "path", "s_m": [0, 1]}',
        "ref_strings.json": '{"format": "4wis-reference/1", "kind": "yaw_rate", '
                            '"t_s": [0, 1], "yaw_rate_rad_s": ["a", "b"], "speed_mps": [1, 1]}',
        "ref_nan.json": '{"format": "4wis-reference/1", "kind": "yaw_rate", '
                        '"t_s": [0, 1], "yaw_rate_rad_s": [NaN, 0], "speed_mps": [1, 1]}',
        "a_file": "",
    }
    out = {}
    for name, text in f.items():
        path = tmp / name
        if text is not None:
            path.write_text(text)
        out[name] = path
    return out


# (flags, substring the error line must contain); {name} is replaced by a file of _files()
SIL_RUN = [
    (["--speed", "-5"], "--speed"), (["--speed", "0"], "[5, 200] km/h"),
    (["--speed", "nan"], "--speed"), (["--speed", "inf"], "--speed"),
    (["--speed", "1000"], "--speed"), (["--speed", "fast"], "--speed"),
    (["--mu", "0"], "[0.05, 1.5]"), (["--mu", "-1"], "--mu"), (["--mu", "nan"], "--mu"),
    (["--budget-ms", "0"], "[0.5, 10] ms"), (["--budget-ms", "-3"], "--budget-ms"),
    (["--budget-ms", "inf"], "--budget-ms"),
    (["--fault", "overrun:1:nan"], "overrun:1:nan"), (["--fault", "overrun:1:15:0"], "overrun"),
    (["--fault", "kill-ecu:-1"], "kill-ecu"),
    (["--fault", "kill-plant:1e9"], "not before the run ends"),
    (["--fault", "sensor-drop:2"], "sensor-drop"),
    (["--fault", "foreign-crc:inf"], "foreign-crc"), (["--fault", "bogus:1"], "bogus"),
    (["--fault", "foreign-hijack:nan"], "foreign-hijack"),
    (["--vehicle", "nosuch"], "unknown vehicle preset"),
    (["--vehicle", "{missing.toml}"], "no such file"),
    (["--vehicle", "{garbage.toml}"], "not valid TOML"),
    (["--vehicle", "{incomplete.toml}"], "[mass] yaw_inertia_kgm2: missing"),
    (["--vehicle", "{wrong_type.toml}"], "[mass] sprung_kg: expected a number in (0, 100000] kg"),
    (["--vehicle", "{negative_mass.toml}"], "[mass] sprung_kg: expected a number"),
    (["--vehicle", "{nan_mass.toml}"], "sprung_kg"),
    (["--vehicle", "{unknown_key.toml}"], "unknown keys ['sprung_kgg']"),
    (["--vehicle", "{bool.toml}"], "track_m: expected a number"),
    (["--out", "{a_file}"], "not a folder"),
    (["--out", "/proc/no/such/folder"], "cannot write"),
    (["--mode", "realtime", "--interface", "bogus", "--channel", "x"], "unknown python-can"),
    (["--mode", "realtime", "--interface", "socketcan"], "go together"),
    (["--mode", "realtime", "--channel", "vcan0"], "go together"),
    (["--mode", "realtime", "--interface", "socketcan", "--channel", "nosuch0"],
     "cannot open socketcan bus"),
    (["--mode", "realtime", "--interface", "udp_multicast", "--channel", "239.1.1.1"],
     "private network namespace"),
    (["--interface", "virtual", "--channel", "x"], "realtime only"),
    (["--calibration", "{cal_negative.toml}"], "--calibration: "),
    (["--calibration", "nosuch"], "unknown calibration preset"),
    (["--duration", "0"], "--duration"), (["--duration", "nan"], "--duration"),
    (["--constraint", "hexagon"], "invalid choice"),
    (["--mode", "later"], "invalid choice"),
]

ECU = [
    (["--reference", "{ref_missing.json}"], "no such file"),
    (["--reference", "{ref_empty.json}"], "empty"),
    (["--reference", "{ref_garbage.json}"], "not JSON"),
    (["--reference", "{ref_list.json}"], "expected a JSON object"),
    (["--reference", "{ref_schema.json}"], "column x_m missing"),
    (["--reference", "{ref_strings.json}"], "expected an array of numbers"),
    (["--reference", "{ref_nan.json}"], "not JSON (NaN"),
    (["--reference", "{ref}", "--calibration", "nosuch"], "unknown calibration preset"),
    (["--reference", "{ref}", "--calibration", "{missing.toml}"], "no such file"),
    (["--reference", "{ref}", "--calibration", "{garbage.toml}"], "not valid TOML"),
    (["--reference", "{ref}", "--calibration", "{cal_incomplete.toml}"], "period_s missing"),
    (["--reference", "{ref}", "--calibration", "{cal_negative.toml}"],
     "[actuators] tau_steer_s: expected a number in (0, 1e+09]"),
    (["--reference", "{ref}", "--calibration", "{cal_int.toml}"], "expected an integer"),
    (["--reference", "{ref}", "--calibration", "{cal_unknown.toml}"], "'tyre'"),
    (["--reference", "{ref}", "--budget-ms", "0"], "[0.5, 10] ms"),
    (["--reference", "{ref}", "--duration", "-1"], "--duration"),
    (["--reference", "{ref}", "--duration", "nan"], "--duration"),
    (["--reference", "{ref}", "--rt-priority", "100"], "[0, 99]"),
    (["--reference", "{ref}", "--cpu", "-1"], "--cpu"),
    (["--reference", "{ref}", "--safe-after-overruns", "0"], "[1, 1000]"),
    (["--reference", "{ref}", "--fault", "overrun:1:nan"], "overrun:1:nan"),
    (["--reference", "{ref}", "--bus-kwargs", "{{"], "--bus-kwargs: not JSON"),
    (["--reference", "{ref}", "--bus-kwargs", "[1]"], "expected a JSON object"),
    (["--reference", "{ref}", "--interface", "bogus", "--channel", "x"], "cannot open the bus"),
    (["--reference", "{ref}", "--stats-out", "/no/such/dir/s.json"], "no such folder"),
    ([], "--reference"),
]

PLANT = [
    (["--vehicle", "{incomplete.toml}"], "[mass] yaw_inertia_kgm2: missing"),
    (["--vehicle", "{negative_mass.toml}"], "sprung_kg"),
    (["--vehicle", "nosuch"], "unknown vehicle preset"),
    (["--speed-kmh", "-5"], "[5, 200] km/h"), (["--mu", "0"], "[0.05, 1.5]"),
    (["--mu", "nan"], "--mu"), (["--dt-ms", "0"], "[0.1, 5] ms"),
    (["--duration", "0"], "--duration"), (["--command-timeout-ms", "0"], "[10, 1000] ms"),
    (["--rt-priority", "-1"], "[0, 99]"), (["--fault", "cmd-drop:nan"], "cmd-drop"),
    (["--bus-kwargs", "nope"], "not JSON"),
    (["--interface", "bogus", "--channel", "x"], "cannot open the bus"),
    (["--rows-out", "/no/such/dir/r.jsonl"], "no such folder"),
]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    f = _files(tmp_path)
    ref = tmp_path / "ref.json"
    reference_file.save(maneuvers.build("step-yaw", speed_mps=22.2).reference, ref)
    f["ref"] = ref
    return f


def _sub(flags: list[str], files: dict[str, Path]) -> list[str]:
    out = []
    for a in flags:
        for name, path in files.items():
            a = a.replace("{" + name + "}", str(path))
        out.append(a.replace("{{", "{"))
    return out


def _assert_one_line_exit_2(capsys, call, prog: str, needle: str) -> None:
    with pytest.raises(SystemExit) as exc:
        call()
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: "), err
    assert needle in lines[0], (needle, err)
    assert "Traceback" not in err


@pytest.mark.parametrize(("flags", "needle"), SIL_RUN, ids=[" ".join(f) for f, _ in SIL_RUN])
def test_sil_run_bad_input(flags, needle, files, tmp_path, capsys) -> None:
    from sil.cli import main

    out = tmp_path / "out"
    argv = ["run", "dlc", "--mode", "lockstep", "--quiet", "--no-plots", "--out", str(out),
            *_sub(flags, files)]
    _assert_one_line_exit_2(capsys, lambda: main(argv), "sil", needle)
    assert not (out / "summary.json").exists()


def test_sil_out_holding_an_earlier_run_is_refused_without_force(tmp_path, capsys) -> None:
    from sil.cli import main

    (tmp_path / "ecu_stats.json").write_text('{"cycles": 99999}')
    argv = ["run", "step-yaw", "--mode", "lockstep", "--quiet", "--no-plots", "--out",
            str(tmp_path)]
    _assert_one_line_exit_2(capsys, lambda: main(argv), "sil", "holds an earlier run")


@pytest.mark.parametrize(("flags", "needle"), ECU, ids=[" ".join(f) for f, _ in ECU])
def test_ecu_process_bad_input(flags, needle, files, capsys) -> None:
    from ecu.__main__ import main

    argv = ["--interface", "virtual", "--channel", "bad-input", *_sub(flags, files)]
    if "--interface" in flags:
        argv = _sub(flags, files)
    _assert_one_line_exit_2(capsys, lambda: main(argv), "python -m ecu", needle)


@pytest.mark.parametrize(("flags", "needle"), PLANT, ids=[" ".join(f) for f, _ in PLANT])
def test_plant_process_bad_input(flags, needle, files, capsys) -> None:
    from plant.__main__ import main

    argv = ["--interface", "virtual", "--channel", "bad-input", *_sub(flags, files)]
    if "--interface" in flags:
        argv = _sub(flags, files)
    _assert_one_line_exit_2(capsys, lambda: main(argv), "python -m plant", needle)


def test_help_states_ranges_and_exit_codes() -> None:
    res = subprocess.run([sys.executable, "-m", "sil.cli", "run", "--help"], capture_output=True,
                         text=True, check=True)
    text = " ".join(res.stdout.split())
    for needle in ("[5, 200] km/h", "[0.05, 1.5]", "[0.5, 10] ms", "MS in [0, 1000]",
                   "0 ok", "2 bad input", "3 limit violation", "4 a process crashed",
                   "5 invalid run", "130 interrupted by SIGINT", "143 interrupted by SIGTERM"):
        assert needle in text, needle


def test_bad_input_end_to_end_has_no_traceback(tmp_path) -> None:
    """The installed entry point as a user runs it: one line, exit 2."""
    bad = tmp_path / "v.toml"
    bad.write_text(GOOD_TOML.replace("sprung_kg = 1110.0", "sprung_kg = -1"))
    res = subprocess.run([sys.executable, "-m", "sil.cli", "run", "dlc", "--vehicle", str(bad)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and res.stderr.startswith("sil: error: ")
    assert "Traceback" not in res.stderr
