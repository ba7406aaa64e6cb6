"""Summary metric names and the flat form of a summary (one table row, one criterion scope).

A summary is a nested dict (``compose_summary``); its flat form joins nested keys with
dots (``bus_check.ok``, ``ecu_step_ms.p99``). Lists are kept as JSON text. The metric
names a run of a configuration will have are known before it runs: the same summary
composition applied to a synthetic three-row record of a car standing on the reference
(:func:`metric_names`), so a criterion or plot names exactly what the real summary has.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

from sil.batch.keys import config_from_dict
from sil.rig.config import RunConfig

#: Summary keys that repeat the config (the table has the config's own columns).
CONFIG_KEYS = frozenset({"config", "options", "maneuver", "mode", "out_dir"})


def flatten(summary: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    """Nested dicts to dotted keys; lists to JSON text; scalars as they are."""
    out: dict[str, object] = {}
    for key, value in summary.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        elif isinstance(value, list | tuple):
            out[name] = json.dumps(list(value))
        else:
            out[name] = value
    return out


def metric_row(summary: Mapping[str, object]) -> dict[str, object]:
    """The flat metrics of a summary (config keys left out)."""
    return flatten({k: v for k, v in summary.items() if k not in CONFIG_KEYS})


@lru_cache(maxsize=32)
def _names(maneuver: str, cfg_json: str) -> tuple[tuple[str, str], ...]:
    from sil.rig.buscheck import BusCheck
    from sil.rig.records import RunRecords
    from sil.rig.run import compose_summary
    from sil.scenario import maneuvers
    from sil.scenario.trace import STANDARD_COLUMNS, Trace

    cfg = config_from_dict(json.loads(cfg_json))
    man = maneuvers.build(maneuver, speed_mps=cfg.speed_mps)
    trace = Trace(STANDARD_COLUMNS)
    for k in range(3):
        row = dict.fromkeys(STANDARD_COLUMNS, 0.0)
        row.update({"t_s": 0.01 * k, "vx_mps": cfg.speed_mps})
        for name in STANDARD_COLUMNS:
            if name.startswith(("fz_true_n", "fz_hat_n")):
                row[name] = 3000.0
        trace.append(row)
    summary = compose_summary(cfg, man, trace, RunRecords(), BusCheck(), "schema", 1.0,
                              Path("-"))
    kinds = []
    for name, value in metric_row(summary).items():
        kind = ("bool" if isinstance(value, bool) else
                "number" if isinstance(value, int | float) or value is None else "text")
        kinds.append((name, kind))
    return tuple(kinds)


def metric_names(cfg: RunConfig) -> dict[str, str]:
    """Flat metric name -> "number" | "bool" | "text" of a lockstep run of ``cfg``.

    A value that cannot be computed on the synthetic record (None) counts as a number.
    """
    return dict(_names(cfg.maneuver, json.dumps(cfg.as_dict(), sort_keys=True)))
