"""A sweep end to end: points through the engine, the table, sweep.json and the plots."""

from __future__ import annotations

import functools
import json
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sil.batch import table
from sil.batch.engine import Engine, json_safe, machine_info
from sil.batch.spec import SweepSpec
from sil.rig.config import RunConfig

DEFAULT_PLOT_METRICS = ("max_lateral_error_m", "max_yaw_rate_error_deg_s", "peak_sideslip_deg")


@functools.cache
def _default_maneuver(name: str) -> tuple[float, float]:
    """(duration [s], speed [m/s]) of a maneuver as built by default (maneuver cache)."""
    from sil.scenario import cache as maneuver_cache

    man = maneuver_cache.build(name)
    return man.duration_s, man.speed_mps


def expected_duration_s(cfg: RunConfig) -> float:
    """Simulated time of a point, for running the longest first (a shorter tail when the
    last points finish): a course maneuver takes its default duration scaled by speed,
    a free-length one its ``duration_s``. 0 when it cannot be told (the order only)."""
    from sil.rig.validate import FREE_LENGTH

    try:
        duration_s, speed_mps = _default_maneuver(cfg.maneuver)
    except Exception:  # an unusual point still runs; it just has no place in the order
        return 0.0
    if cfg.maneuver in FREE_LENGTH:
        return float(cfg.duration_s) if cfg.duration_s is not None else duration_s
    return duration_s * speed_mps / cfg.speed_mps if cfg.speed_mps > 0 else duration_s


def run_sweep(spec: SweepSpec, out: Path, *, scheduler: str | None = None,
              workers: int | None = None, connect_timeout_s: float = 30.0,
              force: bool = False, cache_dir: Path | None = None,
              progress: bool = True, plots: bool = True, runner: str | None = None,
              processes: bool = True) -> dict:
    """Run every point of ``spec`` (cached points are not re-run) and write ``out``:
    ``points.parquet``, ``points.csv``, ``sweep.json`` and heatmaps. Returns sweep.json's
    content.

    Ctrl-C (KeyboardInterrupt) stops the sweep: what is running is cancelled, the cluster
    closed, and the table and sweep.json (``"interrupted": true``) hold the points that
    finished (they are cached; running the sweep again runs the rest)."""
    out.mkdir(parents=True, exist_ok=True)
    cache_dir = cache_dir or out / "runs"
    t0 = time.perf_counter()
    started = datetime.now(UTC).isoformat(timespec="seconds")
    extra: dict[str, Any] = {"runner": runner} if runner else {}
    with Engine(cache_dir, scheduler=scheduler, workers=workers,
                connect_timeout_s=connect_timeout_s, force=force,
                progress=progress, desc=f"sil sweep {spec.name}", processes=processes,
                **extra) as engine:
        records: dict[int, dict] = {}
        interrupted = False
        try:
            engine.expect(spec.configs)
            for i, cfg in enumerate(spec.configs):
                engine.add(cfg, tag=i, priority=round(1000 * expected_duration_s(cfg)))
            for i, rec in engine.completed():
                records[i] = rec
        except KeyboardInterrupt:
            interrupted = True
        cluster = engine.info() if not interrupted else {"scheduler": scheduler,
                                                          "interrupted": True}
        counts = {"executed": engine.executed, "cached": engine.cached,
                  "failed": sum(1 for r in records.values() if "error" in r)}
        version = engine.version
    wall_s = time.perf_counter() - t0
    done = [i for i in range(len(spec.configs)) if i in records]
    rows = [table.row_of(i, records[i]) for i in done]
    files = [p.name for p in table.write(rows, out)]
    info = {
        "name": spec.name,
        "description": spec.description,
        "spec": spec.source,
        "swept": spec.swept,
        "points": len(spec.configs),
        "interrupted": interrupted,
        "points_done": len(done),
        "distinct_runs": len({r["key"] for r in records.values()}),
        **counts,
        "code_version": version,
        "started": started,
        "wall_s": wall_s,
        "points_per_s": len(done) / wall_s if wall_s > 0 else None,
        "machine": machine_info(),
        "cluster": cluster,
        "cache_dir": str(cache_dir),
        "tables": files,
        "failures": [{"point": i, "config": records[i]["config"], "error": records[i]["error"]}
                     for i in done if "error" in records[i]],
    }
    if plots and rows:
        from sil.batch import plots as batch_plots

        metrics = spec.plot_metrics or [m for m in DEFAULT_PLOT_METRICS
                                        if any(r.get(m) is not None for r in rows)][:2]
        info["figures"] = [p.name for p in batch_plots.sweep_figures(
            rows, spec.swept, spec.plot_axes, metrics, out)]
    (out / "sweep.json").write_text(json.dumps(json_safe(info), indent=2, allow_nan=False))
    return info
