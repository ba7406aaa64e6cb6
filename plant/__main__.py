"""``python -m plant``: the plant-simulator process (the car, its sensor and actuator units)."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import faults
from dbc.bus import SendCounter, add_bus_arguments, open_bus
from dbc.validate import (
    DURATION_S,
    MU,
    SPEED_KMH,
    InputError,
    OneLineParser,
    Range,
    check_output_file,
    ranged,
    seed,
)
from plant import Plant, VehicleParams
from plant.fmu.host import FmuPlant
from plant.node import PlantNode

DT_MS = Range(0.1, 5.0, unit="ms")
TIMEOUT_MS = Range(10.0, 1000.0, unit="ms")
RT_PRIORITY = Range(0, 99)


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="python -m plant", description=__doc__.splitlines()[0])
    add_bus_arguments(p)
    p.add_argument("--vehicle", default="default", help="preset name (default, paper) or TOML path")
    p.add_argument("--speed-kmh", type=ranged(SPEED_KMH), default=80.0,
                   help=f"initial speed, in {SPEED_KMH}")
    p.add_argument("--mu", type=ranged(MU), default=1.0,
                   help=f"road friction coefficient, in {MU}")
    p.add_argument("--actuators", default="hardware",
                   choices=["hardware", "lag-only", "rate-only", "ideal"])
    p.add_argument("--sensors", default="realistic", choices=["realistic", "ideal"],
                   help="realistic: the preset's [sensors] parts (noise, bias, drift, "
                        "quantisation); ideal: the true values (default realistic)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--fmu", type=Path, metavar="PATH.fmu",
                   help="run this FMI 2.0 co-simulation FMU as the car (docs/fmi.md)")
    p.add_argument("--fmu-map", type=Path, metavar="MAP.toml",
                   help="the FMU's variable map (default: our own export's names)")
    p.add_argument("--dt-ms", type=ranged(DT_MS), default=1.0,
                   help=f"internal integration step, in {DT_MS}")
    p.add_argument("--duration", type=ranged(DURATION_S), default=None,
                   help=f"sim seconds, in {DURATION_S} (default: until SIGTERM)")
    p.add_argument("--command-timeout-ms", type=ranged(TIMEOUT_MS), default=50.0,
                   help=f"actuator fail-safe after this long without a valid command, in "
                        f"{TIMEOUT_MS}")
    p.add_argument("--rt-priority", type=ranged(RT_PRIORITY, integer=True), default=50,
                   help=f"SCHED_FIFO priority in {RT_PRIORITY} (0: don't ask)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="TEST ONLY: frame-fault injection on this bus (the faults package)")
    p.add_argument("--fault-seed", type=int, default=1)
    p.add_argument("--stats-out", type=Path)
    p.add_argument("--rows-out", type=Path,
                   help="ground truth, one record per 10 ms (a row stream, .npy: docs/records.md)")
    return p


def _realtime_priority(priority: int) -> str:
    """Ask for SCHED_FIFO like the ECU does; a refusal is reported, never fatal."""
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return "other"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return f"other ({exc})"
    return f"fifo {priority}"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        for path in (args.stats_out, args.rows_out):
            if path is not None:
                check_output_file(path)
        plan = faults.FaultPlan.parse(args.fault, seed=args.fault_seed)
        params = VehicleParams.load(args.vehicle)
        plant: Plant | FmuPlant
        if args.fmu is not None:
            if args.fmu_map is None and not args.fmu.exists():
                raise InputError(f"--fmu: no such file: {args.fmu}")
            plant = FmuPlant(args.fmu, params, map_path=args.fmu_map, vx0=args.speed_kmh / 3.6,
                             mu=args.mu, actuators=args.actuators, sensors=args.sensors,
                             seed=args.seed)  # a bad map is a MapError (a ValueError)
        else:
            if args.fmu_map is not None:
                raise InputError("--fmu-map needs --fmu")
            plant = Plant(params, vx0=args.speed_kmh / 3.6, mu=args.mu, actuators=args.actuators,
                          dt=args.dt_ms * 1e-3, sensors=args.sensors, seed=args.seed)
        raw_bus = open_bus(args)
    except (InputError, ValueError, OSError) as exc:
        parser.error(str(exc))
    sent = SendCounter(raw_bus)
    bus = faults.wrap_bus(raw_bus, plan.frames_for("plant"), seed=plan.seed)
    node = PlantNode(plant, bus, command_timeout_s=args.command_timeout_ms * 1e-3,
                     rows_path=args.rows_out)
    rt = _realtime_priority(args.rt_priority)
    signal.signal(signal.SIGTERM, node.stop)
    signal.signal(signal.SIGINT, node.stop)
    print(f"plant: bus {bus.channel_info}, rt {rt}", file=sys.stderr, flush=True)
    try:
        node.run(duration_s=args.duration)
    finally:
        node.close(args.stats_out, {"frames_sent_on_wire": sent.frames})
        bus.shutdown()
        if isinstance(plant, FmuPlant):
            plant.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
