"""``sil sweep`` and ``sil envelope``: many lockstep runs on Dask, as a table or an envelope.

Exit codes: 0 every point ran; 1 some points failed (their rows say why; the table is
written); 2 bad input (spec, flags, criterion, an unreachable scheduler, workers with
other code), with a one-line ``sil sweep: error: ...`` and nothing run; 130 interrupted
(Ctrl-C): running points cancelled, finished ones kept in the cache and, for a sweep,
in the table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from dbc.validate import ANY_FINITE, Range, path_arg, ranged
from sil.batch.engine import EngineError
from sil.batch.params import SpecError
from sil.rig.validate import unwritable


def _scheduler(text: str) -> str:
    original = text
    if "://" not in text:
        text = f"tcp://{text}"
    proto, _, rest = text.partition("://")
    host, _, port = rest.rpartition(":")
    if proto not in ("tcp", "tls", "inproc", "ws", "wss") or not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT, got {original!r}")
    return text


def _add_cluster_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", type=_scheduler, metavar="tcp://HOST:PORT",
                   help="use this Dask scheduler (workers started with `dask worker`); "
                        "default: a LocalCluster on this machine")
    p.add_argument("--workers", type=ranged(Range(1.0, 1e9), integer=True), metavar="N",
                   help="LocalCluster processes (default: one per core); with --scheduler, "
                        "wait for N workers to join")
    p.add_argument("--connect-timeout", type=ranged(Range(0.1, 3600.0)), default=30.0,
                   metavar="S", help="with --scheduler: seconds to reach it and for the workers "
                                     "to join before giving up (default 30)")
    p.add_argument("--force", action="store_true", help="re-run cached points")
    p.add_argument("--cache", type=path_arg, default=None,
                   help="cache folder (default: OUT/runs); share it between sweeps and studies")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_sweep_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run a grid or list of lockstep runs from a TOML spec",
                       description="Run every point of SPEC (a grid or list over any `sil run` "
                                   "parameter, docs/sweeps.md) in lockstep on Dask; write "
                                   "points.parquet, points.csv, sweep.json and heatmaps.")
    p.add_argument("spec", type=path_arg, metavar="SPEC.toml")
    p.add_argument("--out", type=path_arg, required=True, help="output folder")
    p.add_argument("--no-plots", action="store_true")
    _add_cluster_flags(p)


def add_envelope_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "envelope", help="bisect the largest passing value of a parameter per configuration",
        description="For each configuration (maneuver x mu x one factor changed at a time), "
                    "bisect the largest value of --vary in [--from, --to] at which --criterion "
                    "holds; write envelope.md/.csv/.json and one bar figure per maneuver.")
    p.add_argument("--maneuver", default="dlc", help="maneuver(s), comma-separated (default dlc)")
    p.add_argument("--vary", default="speed", help="the number parameter to bisect (default speed)")
    p.add_argument("--from", dest="lo", type=ranged(ANY_FINITE), required=True, metavar="LO")
    p.add_argument("--to", dest="hi", type=ranged(ANY_FINITE), required=True, metavar="HI")
    p.add_argument("--tol", type=ranged(ANY_FINITE), default=1.0,
                   help="stop when the largest passing and smallest failing value are this "
                        "close (units of --vary; default 1)")
    p.add_argument("--criterion", required=True,
                   help='pass condition over summary metrics, e.g. '
                        '"cones_struck == 0 and peak_sideslip_deg < 6"')
    p.add_argument("--over", default="constraint,load,objective,steering",
                   help="factors changed one at a time from the baseline, comma-separated; "
                        "NAME=A|B picks values (default constraint,load,objective,steering; "
                        "empty: the baseline alone)")
    p.add_argument("--mu", default=None,
                   help="friction values, comma-separated (default: the baseline's, 1.0)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="fix a parameter for every run (e.g. actuators=ideal); repeatable")
    p.add_argument("--out", type=path_arg, default=None,
                   help="output folder (default runs/envelope-MANEUVER-VARY)")
    _add_cluster_flags(p)


def _fail(cmd: str, exc: Exception) -> int:
    print(f"sil {cmd}: error: {exc}", file=sys.stderr)
    return 2


def cmd_sweep(args: argparse.Namespace) -> int:
    from sil.batch import spec as sweep_spec
    from sil.batch.sweep import run_sweep

    try:
        try:
            spec = sweep_spec.load(args.spec)
        except UnicodeDecodeError as exc:
            raise SpecError(f"spec {args.spec} is not UTF-8 text ({exc.reason} at byte "
                            f"{exc.start})") from None
        problem = unwritable(args.out)
        if problem is not None:
            raise SpecError(f"--out {args.out}: {problem}")
        info = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                         connect_timeout_s=args.connect_timeout, force=args.force,
                         cache_dir=args.cache, progress=not args.quiet, plots=not args.no_plots)
    except (SpecError, EngineError) as exc:
        return _fail("sweep", exc)
    if info["interrupted"]:
        print(f"sil sweep: interrupted after {info['wall_s']:.1f} s with {info['points_done']} "
              f"of {info['points']} points in {args.out / 'points.parquet'} ({info['failed']} "
              f"failed); every run that finished is in the cache {info['cache_dir']}: run the "
              "same command to do the rest", file=sys.stderr)
        return 130
    print(f"sil sweep: {info['points']} points ({info['executed']} run, {info['cached']} "
          f"cached, {info['failed']} failed) in {info['wall_s']:.1f} s on "
          f"{info['cluster'].get('workers')} workers; table {args.out / 'points.parquet'}")
    return 1 if info["failed"] else 0


def cmd_envelope(args: argparse.Namespace) -> int:
    import json

    from sil.batch import envelope as env
    from sil.batch import plots as batch_plots
    from sil.batch.criterion import Criterion
    from sil.batch.engine import Engine, machine_info
    from sil.batch.params import lookup, point_config
    from sil.batch.schema import metric_names

    t0 = time.perf_counter()
    try:
        fixed = env.fixed_values(args.set)
        maneuvers = [m.strip() for m in args.maneuver.split(",") if m.strip()]
        if not maneuvers:
            raise SpecError("--maneuver: give at least one maneuver")
        vary = lookup(args.vary)
        if vary.field in fixed:
            raise SpecError(f"--vary {args.vary}: also fixed with --set")
        mus: list[object | None] = [None]
        if args.mu:
            if vary.field == "mu":
                raise SpecError("--mu cannot be given when --vary is mu")
            try:
                mus = [float(m) for m in args.mu.split(",") if m.strip()]
            except ValueError:
                raise SpecError(f"--mu {args.mu!r}: expected numbers, comma-separated") from None
        factors = env.parse_over(args.over, fixed)
        targets = env.targets(maneuvers, factors, fixed)
        known: set[str] = set()
        for man in maneuvers:
            cfg = point_config({**fixed, "maneuver": man}, f"baseline of {man}")
            names = {n for n, k in metric_names(cfg).items() if k != "text"}
            known = names if not known else known & names
        criterion = Criterion.parse(args.criterion, known)
        search = env.Search(targets, mus, args.vary, args.lo, args.hi, args.tol, criterion)
        search.validate()
        out = args.out or Path("runs") / f"envelope-{'-'.join(maneuvers)}-{vary.field}"
        problem = unwritable(out)
        if problem is not None:
            raise SpecError(f"--out {out}: {problem}")
        with Engine(args.cache or out / "runs", scheduler=args.scheduler, workers=args.workers,
                    connect_timeout_s=args.connect_timeout, force=args.force,
                    progress=not args.quiet, desc="sil envelope") as engine:
            try:
                results = search.run(engine)
            except KeyboardInterrupt:
                done = engine.executed
                engine.close()
                print(f"sil envelope: interrupted after {time.perf_counter() - t0:.1f} s; "
                      f"{done} finished runs are in the cache ({engine.cache_dir}), "
                      "run the same command to go on", file=sys.stderr)
                return 130
            cluster = engine.info()
            counts = {"executed": engine.executed, "cached": engine.cached,
                      "code_version": engine.version}
    except (SpecError, EngineError) as exc:
        return _fail("envelope", exc)
    meta = {"criterion": args.criterion, "vary": vary.field, "from": args.lo, "to": args.hi,
            "tol": args.tol, "maneuvers": maneuvers, "mu": mus, "fixed": fixed,
            "over": [f for f, _ in factors], **counts, "machine": machine_info(),
            "cluster": cluster, "wall_s": time.perf_counter() - t0}
    paths = env.write_report(results, vary.field, args.criterion, out, meta)
    figures = batch_plots.envelope_figures(results, vary.field, args.lo, args.hi, out)
    meta_path = out / "envelope.json"
    doc = json.loads(meta_path.read_text())
    doc["figures"] = [p.name for p in figures]
    meta_path.write_text(json.dumps(doc, indent=2, allow_nan=False))
    print(paths[1].read_text())
    errors = sum(1 for r in results if r.status == "error")
    print(f"sil envelope: {len(results)} configurations, {counts['executed']} runs "
          f"({counts['cached']} cached) in {meta['wall_s']:.1f} s; {out / 'envelope.md'}")
    return 1 if errors else 0
