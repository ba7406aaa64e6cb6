"""The ``sil`` command: run a maneuver with the ECU driving the car over a virtual CAN bus."""

from __future__ import annotations

import argparse
import atexit
import inspect
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path
from typing import NoReturn

from dbc.__main__ import BITRATE
from dbc.limits import CONTROL_PERIOD_S
from dbc.validate import (
    BUDGET_MS,
    MU,
    SPEED_KMH,
    InputError,
    OneLineParser,
    fail,
    path_arg,
    ranged,
    seed,
)
from sil.rig import outcome
from sil.rig.config import RUN_DURATION_S, RunConfig
from sil.scenario.speeds import default_speed_kmh


def _path_text(text: str) -> str:
    """A path flag kept as text (RunConfig holds strings): empty is refused."""
    path_arg(text)
    return text


def _add_run_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run one maneuver (real time over the bus, or lockstep)",
                       error_prog="sil", formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="exit codes (the first that applies, in this order: 130/143, 4, "
                              "3, 5):\n" + outcome.exit_code_table())
    p.add_argument("maneuver", choices=["step-yaw", "dlc", "dlc-gentle", "dlc-limit", "slalom",
                                        "circle"])
    p.add_argument("--constraint", default="afv", choices=["box", "octagon", "circle", "afv"])
    p.add_argument("--load", default="ltrpz", choices=["st", "ltxy", "ltrpz", "true"])
    p.add_argument("--objective", default="jd", choices=["jz", "jd"])
    p.add_argument("--steering", default="ff", choices=["normal", "ff"])
    p.add_argument("--compensation", default="auto", choices=["auto", "on", "off"],
                   help="eq. (24) actuator-lag compensation (auto: with objective jd only)")
    p.add_argument("--calibration", default="",
                   help="ECU calibration preset or TOML path (default: the vehicle's own)")
    p.add_argument("--speed", type=ranged(SPEED_KMH), default=None, metavar="KMH",
                   help=f"speed, in {SPEED_KMH} (default 80; 60 for circle)")
    p.add_argument("--mu", type=ranged(MU), default=1.0,
                   help=f"road friction coefficient, in {MU}")
    p.add_argument("--vehicle", default="default", help="default | paper | PATH to a TOML preset")
    p.add_argument("--actuators", default="hardware",
                   choices=["hardware", "lag-only", "rate-only", "ideal"])
    p.add_argument("--sensors", default="realistic", choices=["realistic", "ideal"],
                   help="realistic: the vehicle preset's sensor parts (noise, bias, drift, "
                        "encoder quantisation); ideal: the plant's true values")
    p.add_argument("--seed", type=seed, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--plant-fmu", type=_path_text, metavar="PATH.fmu",
                   help="an FMI 2.0 co-simulation FMU as the car instead of the native plant "
                        "(docs/fmi.md)")
    p.add_argument("--fmu-map", type=_path_text, metavar="MAP.toml",
                   help="the FMU's variable map (default: our own export's names)")
    p.add_argument("--ecu-actuators", default=None,
                   choices=["hardware", "lag-only", "rate-only", "ideal"],
                   help="actuator model the ECU assumes and compensates (default: the plant's "
                        "--actuators; another value studies a mismatched calibration)")
    p.add_argument("--mode", default="realtime", choices=["realtime", "lockstep"])
    p.add_argument("--interface", help="python-can interface to use as given (no namespace)")
    p.add_argument("--channel", help="python-can channel to use as given")
    p.add_argument("--budget-ms", type=ranged(BUDGET_MS), default=10.0,
                   help=f"ECU deadline budget, in {BUDGET_MS}")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="fault to inject (several allowed; grammar in faults/__init__.py): "
                        "kill-plant:T_S, kill-ecu:T_S, overrun:T_S:MS[:N] (T_S in [0, 1e6) s, "
                        "MS in [0, 1000], N in [1, 1e6]), overrun-random:RATE:MS (RATE in "
                        "[0, 1]), sensor-/cmd-/status-KIND:ARGS (rates in [0, 1]), "
                        "foreign-crc|counter|unknown:HZ (HZ in (0, 1e5]), "
                        "foreign-overlimit|hijack:T_S")
    p.add_argument("--out", type=path_arg,
                   help="output folder (default: a new folder under runs/); "
                        "one that holds an earlier run is refused unless --force")
    p.add_argument("--force", action="store_true",
                   help="replace the records of an earlier run in --out")
    p.add_argument("--duration", type=ranged(RUN_DURATION_S), default=None, metavar="S",
                   help=f"simulated time for circle and step-yaw, in {RUN_DURATION_S} "
                        "(default 20 and 5)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--quiet", action="store_true")


def _check_fmu(args: argparse.Namespace) -> None:
    """A bad FMU or map is bad input: one line, exit 2, before any process starts."""
    if args.plant_fmu is None:
        if args.fmu_map is not None:
            _usage_error("--fmu-map needs --plant-fmu")
        return
    from plant.fmu.mapping import MapError, load

    if Path(args.plant_fmu).is_dir():
        _usage_error(f"--plant-fmu {args.plant_fmu}: is a folder, expected an .fmu file")
    if not Path(args.plant_fmu).is_file():
        _usage_error(f"--plant-fmu: no such file: {args.plant_fmu}")
    try:
        fmu_map = load(args.plant_fmu, args.fmu_map)
    except MapError as exc:
        _usage_error(str(exc))
    if fmu_map.actuators_model == "fmu" and args.actuators != "hardware" \
            and fmu_map.actuator_parameter is None:
        _usage_error(f"map {fmu_map.source}: the FMU models its own actuators and has no "
                     f"'actuators' parameter: --actuators {args.actuators} cannot apply")


def _usage_error(message: str) -> NoReturn:
    """Bad run input: an InputError, which ``sil run`` reports in one line (exit 2) and
    ``sil sweep`` as a bad point of its spec."""
    raise InputError(message)


def run_config_from_args(args: argparse.Namespace) -> RunConfig:
    """The RunConfig of parsed ``sil run`` arguments (``sil sweep`` builds its points here
    too, so a check made here or in the parser applies to both)."""
    speed = args.speed if args.speed is not None else default_speed_kmh(args.maneuver)
    if args.duration is not None and not (args.duration > 0.0 and math.isfinite(args.duration)):
        raise ValueError("--duration must be a positive number of seconds")
    cfg = RunConfig(maneuver=args.maneuver, constraint=args.constraint, load=args.load,
                    objective=args.objective, steering=args.steering,
                    compensation=args.compensation, calibration=args.calibration,
                    speed_kmh=speed, mu=args.mu, vehicle=args.vehicle,
                    actuators=args.actuators, ecu_actuators=args.ecu_actuators,
                    mode=args.mode, budget_ms=args.budget_ms, faults=tuple(args.fault),
                    sensors=args.sensors, seed=args.seed, duration_s=args.duration,
                    plant_fmu=args.plant_fmu, fmu_map=args.fmu_map)
    _check_fmu(args)
    from plant.params import VehicleParams
    from sil.rig.run import build_maneuver

    VehicleParams.load(args.vehicle)  # PresetError, SensorConfigError: one line, file and key
    if args.maneuver == "step-yaw" and args.duration is not None:
        from sil.scenario.free_maneuvers import build_step_yaw

        step_s = inspect.signature(build_step_yaw).parameters["step_time_s"].default
        if args.duration <= step_s:
            raise ValueError(f"--duration {args.duration:g}: step-yaw steps at {step_s:g} s; "
                             "give a longer duration")
    try:
        build_maneuver(cfg)
    except ValueError as exc:  # a duration the maneuver cannot take
        if args.duration is None:
            raise
        raise ValueError(f"--duration {args.duration:g}: {exc}") from None
    return cfg


def _cmd_run(args: argparse.Namespace) -> int:
    from sil.rig.run import run

    try:
        cfg = run_config_from_args(args)
    except ValueError as exc:
        fail("sil", str(exc))
    # lockstep: the plot worker imports matplotlib on the other core while the loop runs;
    # real time: it starts after the run, never beside the two real-time processes
    worker = None
    if not args.no_plots and cfg.mode == "lockstep":
        from sil.rig.plot_worker import PlotWorker

        worker = PlotWorker()
    try:
        summary = run(cfg, args.out, args.interface, args.channel, progress=not args.quiet,
                      plots=not args.no_plots and worker is None, plot_worker=worker,
                      force=args.force)
    except InputError as exc:
        if worker is not None:
            worker.cancel()
        fail("sil", str(exc))
    except BaseException:
        if worker is not None:
            worker.cancel()
        raise
    code = summary["exit_code"]
    print_summary(summary)
    if worker is not None and (err := worker.join()) is not None:
        print(f"sil: plots failed: {err}", file=sys.stderr)  # the run's outcome stands
    if code == outcome.EXIT_OK:
        return code
    why = {
        outcome.EXIT_CRASHED: f"process crashed: {summary['crash_reason']}",
        outcome.EXIT_LIMIT_VIOLATION: "limit violation "
        + f"(intake {summary['limit_violations']}, bus check {summary['bus_check']['status']})",
        outcome.EXIT_INVALID_RUN: "invalid run: " + "; ".join(summary["invalid_reasons"]),
    }.get(code, f"interrupted by {summary.get('interrupted_by')}, both processes stopped")
    print(f"sil: {why}", file=sys.stderr)
    return code


def _fmt(v: object, unit: str = "", digits: int = 2) -> str:
    if isinstance(v, float):
        return f"{v:.{digits}f}{unit}"
    return f"{v}{unit}"


def print_summary(s: dict) -> None:
    step, lat = s["ecu_step_ms"], s["sensor_to_command_ms"]
    lines = [
        f"maneuver {s['maneuver']}  mode {s['mode']}  transport {s['transport']}",
        f"options {json.dumps(s['options'])}  sensors {s['config'].get('sensors')} "
        f"(seed {s['config'].get('seed')})  duration {_duration(s)}  "
        f"cycles {s['cycles']}",
        f"timing   overruns {s['overruns']}  missed periods {s['missed_command_periods']}  "
        f"step p50/p99/max {_fmt(step['p50'], digits=3)}/{_fmt(step['p99'], digits=3)}/"
        f"{_fmt(step['max'], digits=3)} ms  sensor->command p99 {_fmt(lat['p99'], ' ms', 3)}",
        f"safety   limit violations {s['limit_violations']}  monitor blocks {s['monitor_blocks']}  "
        f"e2e rejects {s['e2e_rejects_total']}  safe state {s['safe_state_entered']}"
        + (f" ({s['safe_state_reason']})" if s["safe_state_reason"] else "")
        + f"  bus check {'ok' if s['bus_check']['ok'] else 'FAILED'}",
        f"tracking max lateral error {_fmt(s.get('max_lateral_error_m'), ' m', 3)}  "
        f"mean {_fmt(s.get('mean_lateral_error_m'), ' m', 3)}  "
        f"max yaw-rate error {_fmt(s.get('max_yaw_rate_error_deg_s'), ' deg/s')}",
        _chatter_line(s.get("command_chatter")),
        f"written to {s['out_dir']}",
    ]
    print("\n".join(lines))


def _duration(s: dict) -> str:
    """The maneuver's length, and where an interrupted run stopped (its ECU cycles)."""
    text = f"{s['duration_s']:.2f} s"
    if s.get("interrupted"):
        text += (f" (stopped by {s.get('interrupted_by')} after {s['cycles']} cycles, "
                 f"{s['cycles'] * CONTROL_PERIOD_S:.2f} s)")
    return text


def _chatter_line(c: dict | None) -> str:
    """The worst command chatter of a run (share of periods with a reversing command)."""
    if not c or c.get("worst") is None:
        return "commands chatter n/a"
    return (f"commands chatter worst {100.0 * c['worst']:.1f} % ({c['worst_signal']}), "
            f"share of periods a command reverses with both steps > 5 Nm / 0.05 deg")


def _cmd_busload(args: argparse.Namespace) -> int:
    from dbc.__main__ import main as dbc_main

    return dbc_main(["busload", "--bitrate", str(args.bitrate)])


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The ``sil`` parser. Given the arguments to parse, a ``run`` or ``busload`` command
    gets a parser without the study, sweep, envelope and fit-tire subcommands (whose
    modules take a few hundred ms to import); anything else gets them all."""
    command = next((a for a in argv if not a.startswith("-")), None) if argv is not None else None
    parser = OneLineParser(prog="sil", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    _add_run_parser(sub)
    p = sub.add_parser("busload", help="worst-case bus load of the DBC", error_prog="sil")
    p.add_argument("--bitrate", type=ranged(BITRATE, integer=True), default=500_000,
                   help=f"in {BITRATE} (default 500000)")
    if command in ("run", "busload"):
        return parser
    from sil.study.runner import add_study_parser
    add_study_parser(sub)
    from sil.batch.cli import add_envelope_parser, add_sweep_parser
    add_sweep_parser(sub)
    add_envelope_parser(sub)
    from sil.tirefit import add_parser as add_fit_tire_parser
    add_fit_tire_parser(sub)
    return parser


def run_parser() -> argparse.ArgumentParser:
    """The ``sil run`` parser alone (its flags, types and choices define a run's parameters)."""
    sub = OneLineParser(prog="sil").add_subparsers(dest="command", required=True,
                                                   parser_class=OneLineParser)
    _add_run_parser(sub)
    return sub.choices["run"]


class _Terminated(BaseException):
    """SIGTERM during a batch command, raised where it lands so the cluster is shut down."""


def _interruptible(command: str, handler):
    """Run a batch command (study, sweep, envelope) so that Ctrl-C or SIGTERM shuts its
    Dask cluster down and ends in one line and exit 130/143 (runs finished so far stay
    in the cache, so running the same command again continues)."""

    def on_term(signum: int, frame: object) -> None:
        raise _Terminated

    def run(args: argparse.Namespace) -> int:
        previous = signal.signal(signal.SIGTERM, on_term)
        try:
            return handler(args)
        except (KeyboardInterrupt, _Terminated) as exc:
            by, code = (("SIGINT", 130) if isinstance(exc, KeyboardInterrupt)
                        else ("SIGTERM", 143))
        finally:
            signal.signal(signal.SIGTERM, previous)
        out = getattr(args, "out", None)
        cache = getattr(args, "cache", None) or (Path(out) / "runs" if out else "its cache")
        print(f"sil {command}: interrupted by {by}; the runs finished so far are kept in "
              f"{cache} (the same command continues from there)", file=sys.stderr)
        return code

    return run


def _cmd_study(args: argparse.Namespace) -> int:
    from sil.study.runner import cmd_study

    return cmd_study(args)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from sil.batch.cli import cmd_sweep

    return cmd_sweep(args)


def _cmd_envelope(args: argparse.Namespace) -> int:
    from sil.batch.cli import cmd_envelope

    return cmd_envelope(args)


def _cmd_fit_tire(args: argparse.Namespace) -> int:
    from sil.tirefit import cmd_fit_tire

    return cmd_fit_tire(args)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    handlers = {"run": _cmd_run, "busload": _cmd_busload,
                "study": _interruptible("study", _cmd_study),
                "sweep": _interruptible("sweep", _cmd_sweep),
                "envelope": _interruptible("envelope", _cmd_envelope), "fit-tire": _cmd_fit_tire}
    return handlers[args.command](args)


def entry() -> None:
    """The ``sil`` command (console script, ``python -m sil``): :func:`main`, then, after
    ``sil run``, an exit that skips the interpreter's teardown.

    Tearing down the modules and some 10^5 objects of a run takes 0.1-0.3 s after
    everything is written; the exit does what matters of a normal one first (flush the
    standard streams, run the atexit handlers) and only when no other thread is left.
    Any other command, an exception or a live thread exits normally.
    """
    argv = sys.argv[1:]
    code: int | str | None
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    command = next((a for a in argv if not a.startswith("-")), None)
    others = [t for t in threading.enumerate()
              if t is not threading.main_thread() and not t.daemon and t.is_alive()]
    if command != "run" or others or not (code is None or isinstance(code, int)):
        sys.exit(code)
    sys.stdout.flush()
    sys.stderr.flush()
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)


if __name__ == "__main__":
    sys.exit(main())
