"""Command line: ``python -m dbc busload [--bitrate N]``."""

from __future__ import annotations

from dbc.validate import OneLineParser, Range, ranged

BITRATE = Range(10_000, 1_000_000, unit="bit/s")
"""Classic CAN bit rates (ISO 11898: up to 1 Mbit/s; CiA's slowest standard rate 10 kbit/s),
the frames whose worst-case length the load table counts."""


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    p = OneLineParser(prog="python -m dbc", description="vehicle.dbc tools")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=OneLineParser)
    b = sub.add_parser("busload", help="worst-case bus load per message and total",
                       error_prog="python -m dbc")
    b.add_argument("--bitrate", type=ranged(BITRATE, integer=True), default=500_000,
                   help=f"in {BITRATE} (default 500000)")
    args = p.parse_args(argv)
    if args.cmd == "busload":
        from dbc.busload import format_table  # imports cantools: only when asked

        print(format_table(bitrate=args.bitrate))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
