"""``python -m ecu``: the ECU process.

Opens the bus through python-can (``can.Bus``; with no --interface/--channel,
python-can's own configuration file and environment apply), reads its reference
from a file written by the launcher, and runs the fixed-period control loop until
--duration has passed or it receives SIGTERM. Writes its timing/health summary and
a per-cycle record of its internals when asked.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import can

import faults
from dbc.bus import SendCounter, add_bus_arguments, open_bus
from dbc.validate import (
    BUDGET_MS,
    DURATION_S,
    InputError,
    OneLineParser,
    Range,
    check_output_file,
    ranged,
)
from ecu import reference as reference_file
from ecu.calibration import ACTUATOR_MODELS, Calibration
from ecu.modes import ModeConfig
from ecu.node import EcuCore
from ecu.options import Options
from ecu.rt import configure_realtime
from ecu.runner import EcuRunner, install_signal_handlers

RT_PRIORITY = Range(0, 99)
CPU = Range(0, 4095)
OVERRUNS = Range(1, 1000)


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="python -m ecu", description=__doc__.splitlines()[0])
    add_bus_arguments(p)
    p.add_argument("--reference", required=True, type=Path, help="reference file (ecu.reference)")
    p.add_argument("--calibration", default="default", help="calibration preset or TOML path")
    p.add_argument("--actuator-model", default="hardware", choices=list(ACTUATOR_MODELS),
                   help="actuator dynamics the ECU assumes and compensates (the calibration's "
                        "[actuators] section: hardware = as written; lag-only, rate-only, ideal "
                        "drop its rate limits, its time constants, or both)")
    p.add_argument("--load", default="ltrpz", choices=["st", "ltxy", "ltrpz", "true"])
    p.add_argument("--objective", default="jd", choices=["jz", "jd"])
    p.add_argument("--constraint", default="afv", choices=["box", "octagon", "circle", "afv"])
    p.add_argument("--steering", default="ff", choices=["normal", "ff"])
    p.add_argument("--compensation", default="auto", choices=["auto", "on", "off"],
                   help="eq. (24) actuator-lag compensation (auto: with objective jd only)")
    p.add_argument("--duration", type=ranged(DURATION_S), default=None,
                   help=f"seconds to run from the first sensor burst, in {DURATION_S} "
                        "(default: until SIGTERM)")
    p.add_argument("--budget-ms", type=ranged(BUDGET_MS), default=10.0,
                   help=f"deadline budget per cycle, in {BUDGET_MS}")
    p.add_argument("--rt-priority", type=ranged(RT_PRIORITY, integer=True), default=50,
                   help=f"SCHED_FIFO priority in {RT_PRIORITY} (0: don't ask)")
    p.add_argument("--cpu", type=ranged(CPU, integer=True), default=None, help="pin to this CPU")
    p.add_argument("--safe-after-overruns", type=ranged(OVERRUNS, integer=True),
                   default=ModeConfig.safe_after_overruns,
                   help=f"consecutive overruns that give SAFE, in {OVERRUNS}")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="TEST ONLY: fault injection (the faults package): frame faults "
                        "on this bus, overrun:T_S:MS[:N], overrun-random:RATE:MS")
    p.add_argument("--fault-seed", type=int, default=1)
    p.add_argument("--stats-out", type=Path, help="write the ECU's summary JSON here at exit")
    p.add_argument("--rows-out", type=Path,
                   help="stream per-cycle internals here (a row stream, .npy: docs/records.md)")
    return p


def _setup(
    args: argparse.Namespace,
) -> tuple[EcuCore, can.BusABC, SendCounter, Calibration, faults.FaultPlan]:
    """Everything that reads user input, before the ready line: a bad input raises
    InputError (or ValueError/OSError from a loader)."""
    for path in (args.stats_out, args.rows_out):
        if path is not None:
            check_output_file(path)
    if args.cpu is not None and hasattr(os, "sched_getaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        if args.cpu not in allowed:
            raise InputError(f"--cpu {args.cpu}: not a CPU this process may run on "
                             f"({', '.join(map(str, allowed))})")
    try:
        plan = faults.FaultPlan.parse(args.fault, seed=args.fault_seed)
    except ValueError as exc:
        raise InputError(f"--fault: {exc}") from None
    cal = Calibration.load(args.calibration).declare_actuators(args.actuator_model)
    options = Options(load=args.load, objective=args.objective, constraint=args.constraint,
                      steering=args.steering, compensation=args.compensation)
    ref = reference_file.load(args.reference)
    raw_bus = open_bus(args)
    sent = SendCounter(raw_bus)
    bus = faults.wrap_bus(raw_bus, plan.frames_for("ecu"), seed=plan.seed)
    core = EcuCore(cal, options, ref, ModeConfig(safe_after_overruns=args.safe_after_overruns))
    return core, bus, sent, cal, plan


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        core, bus, sent, cal, plan = _setup(args)
    except (InputError, ValueError, OSError) as exc:
        parser.error(str(exc))
    core.warm_up()
    # After the warm-up, so the collector freezes the warmed-up objects too.
    rt = configure_realtime(priority=args.rt_priority or None, cpu=args.cpu)
    runner = EcuRunner(core, bus, period_s=cal.period_s, budget_s=args.budget_ms * 1e-3,
                       delay_hook=faults.overrun_hook(plan.overruns, seed=plan.seed),
                       rows_path=args.rows_out)
    install_signal_handlers(runner)
    print(f"ecu: bus {bus.channel_info}, rt {rt}", file=sys.stderr, flush=True)
    t_wall = time.monotonic()
    try:
        runner.run(duration_s=args.duration)
    finally:
        summary_extra = {"realtime": rt, "wall_s": time.monotonic() - t_wall,
                         "frames_sent_on_wire": sent.frames}
        runner.close()
        if args.stats_out is not None:
            doc = runner.summary() | summary_extra
            args.stats_out.write_text(json.dumps(doc, indent=2))
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
