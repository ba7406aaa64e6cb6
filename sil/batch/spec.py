"""Sweep specs (TOML): a grid or a list of points over any ``sil run`` parameter.

::

    name = "small"                 # optional
    description = "..."            # optional

    [base]                         # every point (any parameter; default: sil run's)
    maneuver = "dlc"

    [grid]                         # the cartesian product of these lists ...
    speed = [70, 90]
    constraint = ["box", "afv"]

    # ... or a list of points instead of [grid]:
    # [[point]]
    # speed = 70
    # constraint = "box"

    [plot]                         # optional
    metrics = ["max_lateral_error_m"]   # heatmap metric(s)
    x = "speed"                    # heatmap axes: swept parameters (default: the first two)
    y = "constraint"

Parameter names are ``sil run``'s flags without dashes (``speed``, ``budget-ms``,
``fault``) or RunConfig fields (``speed_kmh``); see :mod:`sil.batch.params`. Every
point is validated as ``sil run`` validates its flags before anything runs.
"""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

from sil.batch.params import SpecError, canonical, lookup, point_config
from sil.rig.config import RunConfig

TOP_KEYS = ("name", "description", "base", "grid", "point", "plot")
PLOT_KEYS = ("metrics", "x", "y")


@dataclass
class SweepSpec:
    """A parsed, validated sweep: one RunConfig per point, plus what varies."""

    name: str
    description: str
    source: dict
    configs: list[RunConfig]
    swept: list[str]                       # RunConfig fields that vary over the points
    plot_metrics: list[str] = field(default_factory=list)
    plot_axes: tuple[str, str] | None = None


def load(path: Path) -> SweepSpec:
    """Read and validate a spec file (SpecError with a one-line message if bad)."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise SpecError(f"cannot read spec {path}: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"spec {path} is not valid TOML: {exc}") from None
    return parse(data, str(path))


def _table(data: dict, key: str, src: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise SpecError(f"{src}: [{key}] must be a table")
    return value


def parse(data: dict, src: str = "spec") -> SweepSpec:
    """Validate a spec's TOML data and expand it into points."""
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise SpecError(f"{src}: unknown key(s) {', '.join(unknown)}; "
                        f"allowed: {', '.join(TOP_KEYS)}")
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise SpecError(f"{src}: {key} must be a string")
    base = canonical(_table(data, "base", src), f"{src} [base]")
    if "grid" in data and "point" in data:
        raise SpecError(f"{src}: give either [grid] or [[point]], not both")
    if "grid" in data:
        grid = canonical(_table(data, "grid", src), f"{src} [grid]")
        if not grid:
            raise SpecError(f"{src}: [grid] is empty")
        for fld, values in grid.items():
            if not isinstance(values, list) or not values:
                raise SpecError(f"{src} [grid]: {fld} must be a non-empty list of values")
            if fld in base:
                raise SpecError(f"{src}: {fld} is in both [base] and [grid]")
        names = list(grid)
        axes = [cast(list, grid[n]) for n in names]  # each checked to be a list above
        points = [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes)]
    elif "point" in data:
        raw = data["point"]
        if not isinstance(raw, list) or not all(isinstance(p, dict) for p in raw) or not raw:
            raise SpecError(f"{src}: [[point]] must be a non-empty list of tables")
        points = [canonical(p, f"{src} point {i}") for i, p in enumerate(raw)]
    else:
        raise SpecError(f"{src}: no points: give [grid] or [[point]]")
    merged = [{**base, **p} for p in points]
    configs = [point_config(values, f"{src} point {i}") for i, values in enumerate(merged)]
    swept = [f for f in dict.fromkeys(k for p in points for k in p)
             if len({repr(getattr(c, f)) for c in configs}) > 1]
    spec = SweepSpec(name=data.get("name", Path(src).stem), description=data.get(
        "description", ""), source=data, configs=configs, swept=swept)
    _parse_plot(spec, _table(data, "plot", src), src)
    return spec


def _parse_plot(spec: SweepSpec, plot: dict, src: str) -> None:
    from sil.batch.schema import metric_names

    unknown = sorted(set(plot) - set(PLOT_KEYS))
    if unknown:
        raise SpecError(f"{src} [plot]: unknown key(s) {', '.join(unknown)}; "
                        f"allowed: {', '.join(PLOT_KEYS)}")
    metrics = plot.get("metrics", [])
    if isinstance(metrics, str):
        metrics = [metrics]
    if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
        raise SpecError(f"{src} [plot]: metrics must be a list of metric names")
    if metrics:
        known: set[str] = set()
        for cfg in {c.maneuver: c for c in spec.configs}.values():
            known |= {n for n, k in metric_names(cfg).items() if k != "text"}
        bad = [m for m in metrics if m not in known]
        if bad:
            raise SpecError(f"{src} [plot]: unknown metric(s) {', '.join(bad)}; "
                            f"metrics: {', '.join(sorted(known))}")
    spec.plot_metrics = list(metrics)
    axes = []
    for key in ("x", "y"):
        if key in plot:
            if not isinstance(plot[key], str):
                raise SpecError(f"{src} [plot]: {key} must be a parameter name")
            fld = lookup(plot[key]).field
            if fld not in spec.swept:
                raise SpecError(f"{src} [plot]: {key} = {plot[key]!r} is not swept; swept: "
                                f"{', '.join(spec.swept) or 'nothing'}")
            axes.append(fld)
    if len(axes) == 1:
        others = [f for f in spec.swept if f != axes[0]]
        axes = axes + others[:1] if "x" in plot else others[:1] + axes
    if len(axes) < 2 and len(spec.swept) >= 2:
        axes = spec.swept[:2]
    spec.plot_axes = (axes[0], axes[1]) if len(axes) == 2 and axes[0] != axes[1] else None
