"""Everything a ``sil run`` needs checked before anything starts.

Ranges of the numeric flags are the shared ones of ``dbc.validate`` (the processes'
own command lines use the same); files are loaded with the loaders the processes use,
so a file that passes here passes there. Every failure is an ``InputError`` (one line,
exit 2).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import can

import faults
from dbc.validate import BUDGET_MS, MU, SPEED_KMH, InputError
from ecu.calibration import Calibration
from plant import VehicleParams
from sil.rig.config import RUN_DURATION_S, RunConfig
from sil.scenario import cache as maneuver_cache
from sil.scenario import maneuvers
from sil.scenario.maneuvers import Maneuver

# maneuvers whose length is free (the others end where their course ends)
FREE_LENGTH = ("circle", "step-yaw")

RECORD_FILES = (
    "summary.json", "bus.blf", "trace.csv", "reference.json", "ecu_stats.json",
    "plant_stats.json", "ecu_rows.jsonl", "plant_rows.jsonl", "ecu_rows.npy",
    "ecu_rows.events.jsonl", "plant_rows.npy", "realtime_raw.json",
    "commands.json", "ecu.log", "plant.log", "ecu.stderr", "plant.stderr", "path.png",
    "yaw_rate.png", "friction_plane.png", "commands.png", "launcher_error.txt",
)
"""What a run writes into its out folder (a later run must never read an earlier one's)."""

def check_config(cfg: RunConfig) -> Maneuver:
    """Numbers in range, files loadable, fault specs well formed; the run's maneuver
    (built here once, through the maneuver cache, since building is its check)."""
    maneuver_cache.max_bytes()  # a malformed $SIL_CACHE_MAX_MB is bad input too
    if cfg.maneuver not in maneuvers.NAMES:
        raise InputError(f"unknown maneuver {cfg.maneuver!r} (one of "
                         f"{', '.join(maneuvers.NAMES)})")
    SPEED_KMH.check(cfg.speed_kmh, "--speed")
    MU.check(cfg.mu, "--mu")
    BUDGET_MS.check(cfg.budget_ms, "--budget-ms")
    if cfg.sensors not in ("realistic", "ideal"):
        raise InputError(f"--sensors: expected realistic or ideal, got {cfg.sensors!r}")
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int) or cfg.seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {cfg.seed!r}")
    if cfg.duration_s is not None:
        RUN_DURATION_S.check(cfg.duration_s, "--duration")
    if cfg.mode not in ("realtime", "lockstep"):
        raise InputError(f"--mode: expected realtime or lockstep, got {cfg.mode!r}")
    try:
        plan = faults.FaultPlan.parse(cfg.faults)
    except ValueError as exc:
        raise InputError(f"--fault: {exc}") from None
    try:
        VehicleParams.load(cfg.vehicle)
    except ValueError as exc:  # InputError from the loaders; anything else a bad file too
        raise InputError(f"--vehicle: {exc}") from None
    try:
        Calibration.load(cfg._calibration())
    except ValueError as exc:
        raise InputError(f"--calibration: {exc}") from None

    try:
        man = build_maneuver(cfg)
    except ValueError as exc:
        raise InputError(f"{cfg.maneuver} at {cfg.speed_kmh:g} km/h: {exc}") from None
    for kill in plan.kills:  # a kill after the end would silently never happen
        if kill.t_s >= man.duration_s:
            raise InputError(f"--fault {kill.spec}: at {kill.t_s:g} s, not before the run "
                             f"ends ({man.duration_s:g} s)")
    return man


def build_maneuver(cfg: RunConfig) -> Maneuver:
    """The run's maneuver (from the maneuver cache), ``cfg.duration_s`` applied where free;
    ValueError for a speed or duration the maneuver cannot take."""
    kwargs: dict = {"speed_mps": cfg.speed_mps}
    if cfg.duration_s is not None:
        if cfg.maneuver not in FREE_LENGTH:
            raise ValueError(f"a duration applies to {' and '.join(FREE_LENGTH)} only; "
                             f"{cfg.maneuver} ends with its course")
        kwargs["duration_s"] = float(cfg.duration_s)
    return maneuver_cache.build(cfg.maneuver, **kwargs)


def check_bus(mode: str, interface: str | None, channel: str | None) -> None:
    """A user-given bus: both flags, a known interface, never udp_multicast outside the
    private namespace (its datagrams would go out on the real network), and it opens."""
    if interface is None and channel is None:
        return
    if mode != "realtime":
        raise InputError("--interface/--channel apply to --mode realtime only")
    if not (interface and channel):
        raise InputError("--interface and --channel go together")
    if interface not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise InputError(f"--interface: unknown python-can interface {interface!r} ({known})")
    if interface == "udp_multicast":
        raise InputError("--interface udp_multicast is used only inside the private network "
                         "namespace the launcher makes (omit --interface/--channel)")
    try:
        bus = can.Bus(interface=interface, channel=channel)
    except Exception as exc:  # python-can raises many kinds (CanError, OSError, ...)
        raise InputError(f"cannot open {interface} bus {channel!r}: {exc}") from None
    bus.shutdown()


def unwritable(folder: Path) -> str | None:
    """Why ``folder`` cannot take a command's files (made if missing), or None."""
    if folder.exists() and not folder.is_dir():
        return "exists and is not a folder"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        return f"cannot write ({exc.strerror or exc})"
    return None


def prepare_out(out: Path, force: bool) -> None:
    """Make ``out`` ready for a run: a folder we may write, holding no earlier run's
    records (refused unless ``force``, which deletes them)."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a folder")
    earlier = [name for name in RECORD_FILES if (out / name).exists()]
    if earlier and not force:
        raise InputError(f"--out {out}: holds an earlier run ({', '.join(earlier[:3])}"
                         f"{', ...' if len(earlier) > 3 else ''}); use --force to replace it "
                         "or choose another folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"--out {out}: cannot write")
    for name in earlier:
        path = out / name
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
