"""``python -m plant.fmu build``: pack the plant as an FMI 2.0 co-simulation FMU."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from dbc.validate import OneLineParser


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m plant.fmu", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=OneLineParser)
    b = sub.add_parser("build", help="build the plant FMU (pythonfmu)",
                       error_prog="python -m plant.fmu")
    b.add_argument("--vehicle", default="default",
                   help="preset name (default, paper) or TOML path, embedded in the FMU")
    b.add_argument("--out", type=Path, required=True, help="the .fmu file to write")
    return p


def _unwritable(out: Path) -> str | None:
    """Why the FMU cannot be written at ``out`` (its folder is made if missing), or None."""
    if out.is_dir():
        return "is a folder"
    if out.parent.exists() and not out.parent.is_dir():
        return f"{out.parent} is not a folder"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return f"cannot make its folder ({exc.strerror or exc})"
    if not os.access(out.parent, os.W_OK | os.X_OK) or (out.exists()
                                                          and not os.access(out, os.W_OK)):
        return "cannot write"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from plant.fmu.build import build_fmu, preset_path

    if args.out.suffix != ".fmu":
        parser.error(f"--out must end in .fmu, got {str(args.out)!r}")
    try:
        preset_path(args.vehicle)
    except (OSError, KeyError, ValueError, TypeError) as exc:
        parser.error(f"--vehicle {args.vehicle!r}: {type(exc).__name__}: {exc}")
    if why := _unwritable(args.out):
        parser.error(f"--out {args.out}: {why}")
    try:
        path = build_fmu(args.out, args.vehicle)
    except OSError as exc:  # e.g. the disk filled while packing
        parser.error(f"--out {args.out}: cannot write ({exc.strerror or exc})")
    print(f"plant FMU: {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
