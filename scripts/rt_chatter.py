"""Real-time against lockstep command chatter: the timing of real-time runs, and lockstep
runs with that timing put back in.

    .venv/bin/python scripts/rt_chatter.py analyse runs/RUN [runs/RUN2 ...]
    .venv/bin/python scripts/rt_chatter.py lockstep [--seeds 0-3] [--delay-ms 2]
        [--share-1ms P --draws N] [--delays-from runs/RUN] [--fault SPEC] [maneuver]

``analyse`` reads what a real-time run recorded (``plant_rows.npy``: each publication's
scheduled instant t_k on the monotonic clock; ``ecu_rows.npy``: each cycle's release and
send on the same clock, whether its sensor burst was complete; ``summary.json``) and
prints, per run: where each cycle's commands take effect in the plant (the first 1 ms
internal step at or after the send, plus the bus's delivery), the ECU's release phase after
t_k, incomplete bursts, stalls (overruns, command gaps beyond the plant's timeout, the
plant's fail-safe rows) and the worst command chatter over the whole run and without the
0.5 s after each stall.

``lockstep`` runs the lockstep engine (deterministic, the same ECU core and plant) with
the real-time timing put back: a fixed command delay (``--delay-ms``), a per-period delay
of 1 ms in a share ``--share-1ms`` of the periods and 2 ms in the others (``--draws``
random schedules per seed), the delays a real-time run measured (``--delays-from``), or a
fault (``--fault overrun:T:MS`` for a stall). It prints the worst chatter per run and
the spread over seeds and draws. The per-period delays are handed to ``run_lockstep`` as
its ``command_delay_s`` schedule.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from dbc import rowstream
from ecu.cycle_record import AT
from sil.rig import records
from sil.rig.config import RunConfig
from sil.rig.lockstep import run_lockstep
from sil.rig.validate import build_maneuver
from sil.scenario.maneuvers import Maneuver
from sil.scenario.metrics import command_chatter, summarize
from sil.scenario.trace import WHEEL_NAMES, Trace

PERIOD_S = 0.010
PLANT_STEP_S = 0.001
DELIVERY_S = 0.00005  # bus delivery, send to the plant's receive (NOTES.md: median 52 us)
COMMAND_TIMEOUT_S = 0.05  # the plant's command timeout (plant/node.py default)
STALL_WINDOW_S = 0.5  # chatter is also counted without this long after a stall


# ---------------------------------------------------------------------------
# real-time runs


def effect_delays(run: Path) -> dict:
    """Per publication k: where the command of the cycle that used it took effect, in whole
    plant steps after t_k (NaN: no command), and the ECU's release after t_k [s]."""
    _, p = rowstream.read(run / "plant_rows.npy")
    _, e = rowstream.read(run / "ecu_rows.npy")
    t_pub = p[:, 0]
    t_rel = e[:, AT["t_mono_s"]]
    t_sent = e[:, AT["t_sent_s"]]
    has_cmd = (e[:, AT["has_commands"]] != 0.0) & (e[:, AT["overrun"]] == 0.0)
    i = np.searchsorted(t_rel, t_pub, side="left")
    j = np.minimum(i, t_rel.size - 1)
    paired = (i < t_rel.size) & (t_rel[j] - t_pub < PERIOD_S)
    arrive = np.where(paired & has_cmd[j], t_sent[j] + DELIVERY_S - t_pub, math.nan)
    steps = np.ceil(arrive / PLANT_STEP_S - 1e-6)
    release = np.where(paired, t_rel[j] - t_pub, math.nan)
    complete = e[:, AT["complete_burst"]]
    sent_times = t_sent[has_cmd]
    gaps = np.diff(sent_times)
    return {"steps": steps, "release_s": release, "t_pub": t_pub, "t_sample": p[:, 1],
            "incomplete_bursts": int(np.count_nonzero(complete == 0.0)),
            "cycles": int(t_rel.size),
            "gaps_s": gaps, "gap_at_s": sent_times[1:] - t_pub[0]}


def _chatter_without(trace: Trace, windows: list[tuple[float, float]]) -> dict:
    """``command_chatter`` of a trace with the commands in ``windows`` (t_s) left out
    (set to NaN: the metric drops non-finite samples and joins the rest)."""
    t = trace["t_s"]
    cut = np.zeros(t.size, dtype=bool)
    for a, b in windows:
        cut |= (t >= a) & (t < b)
    cols = {}
    for w in WHEEL_NAMES:
        for name in (f"torque_cmd_nm_{w}", f"steer_cmd_rad_{w}"):
            cols[name] = np.where(cut, math.nan, trace[name])
    return command_chatter(Trace.from_arrays(cols))


def analyse(run: Path) -> None:
    s = json.loads((run / "summary.json").read_text())
    d = effect_delays(run)
    steps = d["steps"][np.isfinite(d["steps"])].astype(int)
    u, c = np.unique(steps, return_counts=True)
    rel = d["release_s"][np.isfinite(d["release_s"])] * 1e3
    stalls = [(float(a), float(g)) for a, g in zip(d["gap_at_s"], d["gaps_s"], strict=True)
              if g > COMMAND_TIMEOUT_S * 0.5]
    trace = records.build_trace(*_rows(run))
    fs = trace.get("plant_failsafe")
    windows = [(a - g, a + STALL_WINDOW_S) for a, g in stalls]
    ch = command_chatter(trace)
    ch_clean = _chatter_without(trace, windows) if windows else ch
    print(f"{run.name}: overruns {s.get('overruns')}, missed periods "
          f"{s.get('missed_command_periods')}, ECU step max {s['ecu_step_ms']['max']:.1f} ms, "
          f"plant fail-safe entries {s.get('plant_failsafe_entries')}")
    print("  commands take effect at t_k + n ms: "
          + ", ".join(f"{k}: {100 * n / steps.size:.1f} %" for k, n in zip(u, c, strict=True)))
    print(f"  ECU release after t_k: p50 {np.median(rel):.3f} ms, p99 "
          f"{np.percentile(rel, 99):.3f} ms; incomplete sensor bursts {d['incomplete_bursts']}"
          f" of {d['cycles']} cycles")
    dt = np.diff(d["t_sample"]) * 1e3
    print(f"  sensor sample instants (plant time) {dt.min():.6f}-{dt.max():.6f} ms apart")
    print(f"  command gaps > {COMMAND_TIMEOUT_S * 500:.0f} ms: "
          + (", ".join(f"{g * 1e3:.0f} ms at {a:.2f} s" for a, g in stalls) or "none")
          + (f"; plant fail-safe rows {int(np.count_nonzero(fs))}" if fs is not None else ""))
    print(f"  worst chatter {_pct(ch['worst'])} ({ch['worst_signal']}); without "
          f"{STALL_WINDOW_S} s after each stall {_pct(ch_clean['worst'])} "
          f"({ch_clean['worst_signal']})")


def _rows(run: Path):
    raw = records.RunRecords.from_realtime({}, run)
    return raw.plant_rows, raw.ecu_rows


def _pct(x) -> str:
    return "-" if x is None else f"{100 * float(x):.2f} %"


# ---------------------------------------------------------------------------
# lockstep with real-time timing


def lockstep_trace(maneuver: str, seed: int, delay: float | list[float],
                   faults: tuple[str, ...] = ()) -> tuple[Maneuver, Trace]:
    """One lockstep run (default options, realistic sensors) with ``command_delay_s=delay``
    (one delay, or one per period): its maneuver and trace."""
    cfg = RunConfig(maneuver=maneuver, mode="lockstep", seed=seed, faults=faults)
    man = build_maneuver(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        raw = run_lockstep(cfg, man.reference, man.duration_s, Path(tmp),
                           command_delay_s=delay)
    return man, records.build_trace(raw.plant_rows, raw.ecu_rows)


def lockstep_run(maneuver: str, seed: int, delay: float | list[float],
                 faults: tuple[str, ...] = ()) -> dict:
    """``lockstep_trace``'s worst chatter (and its signal) and max lateral error."""
    man, trace = lockstep_trace(maneuver, seed, delay, faults)
    ch = command_chatter(trace)
    return {"worst": ch["worst"], "signal": ch["worst_signal"],
            "max_lateral_error_m": summarize(man, trace).get("max_lateral_error_m")}


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def lockstep(a: argparse.Namespace) -> None:
    n = round(60.0 / PERIOD_S)  # schedules cover a minute of periods
    rng = np.random.default_rng(a.schedule_seed)
    results = []
    for seed in _seeds(a.seeds):
        if a.delays_from:
            steps = effect_delays(Path(a.delays_from))["steps"]
            steps = np.where(np.isfinite(steps), steps, 2.0)
            schedules = [("measured", (steps * PLANT_STEP_S).tolist())]
        elif a.share_1ms is not None:
            schedules = []
            for draw in range(a.draws):
                one = rng.random(n) < a.share_1ms
                schedules.append((f"draw {draw}",
                                  np.where(one, 0.001, 0.002).tolist()))
        else:
            schedules = [(f"{a.delay_ms:g} ms", a.delay_ms * 1e-3)]
        for label, delay in schedules:
            r = lockstep_run(a.maneuver, seed, delay, tuple(a.fault))
            results.append(r["worst"])
            print(f"seed {seed} {label}: worst chatter {_pct(r['worst'])} ({r['signal']}), "
                  f"max lateral error {r['max_lateral_error_m']:.3f} m", flush=True)
    w = np.array([x for x in results if x is not None], dtype=float)
    if w.size:
        print(f"worst chatter over {w.size} runs: min {_pct(w.min())}, median "
              f"{_pct(float(np.median(w)))}, max {_pct(w.max())}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    an = sub.add_parser("analyse")
    an.add_argument("runs", nargs="+", type=Path)
    ls = sub.add_parser("lockstep")
    ls.add_argument("maneuver", nargs="?", default="dlc")
    ls.add_argument("--seeds", default="0-3")
    ls.add_argument("--delay-ms", type=float, default=2.0)
    ls.add_argument("--share-1ms", type=float)
    ls.add_argument("--draws", type=int, default=3)
    ls.add_argument("--schedule-seed", type=int, default=0)
    ls.add_argument("--delays-from", type=Path)
    ls.add_argument("--fault", action="append", default=[])
    a = ap.parse_args(argv)
    if a.cmd == "analyse":
        for run in a.runs:
            analyse(run)
        return 0
    lockstep(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
