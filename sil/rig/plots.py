"""PNG figures of runs (matplotlib, Agg backend, never a display).

Every function takes labelled traces (``{label: Trace}``) so a study can
overlay runs, and optionally each label's style (``sil.scenario.styles``, so one variant
looks the same in every figure); ``plot_friction_plane`` also accepts a single trace. Angles are
shown in degrees, forces in newtons or normalised by mu Fz.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from ecu.reference import PathReference
from sil.scenario.maneuvers import Maneuver
from sil.scenario.metrics import lateral_error, reference_yaw_rate, sideslip
from sil.scenario.styles import AFV_POLYGON_COLOR, Style, style_for
from sil.scenario.trace import WHEEL_NAMES, Trace

Traces = Mapping[str, Trace]
#: Optional label -> line style of overlaid traces (sil.scenario.styles); None: a fixed cycle.
Styles = dict[str, Style] | None
_DPI = 110
#: (commanded, real) colour per overlaid unstyled run in the friction plane; green is the AFV's.
_PAIRS = (
    ("tab:blue", "tab:orange"), ("tab:purple", "tab:red"), ("tab:brown", "tab:pink"),
    ("tab:gray", "tab:olive"), ("tab:cyan", "black"),
)
_POLY_STYLES = ("-", "--", "-.", ":")


def _save(fig: Figure, out_png: str | Path) -> Path:
    path = Path(out_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def _col(trace: Trace, name: str) -> np.ndarray:
    """A column, or all-NaN when the trace lacks it (a figure then shows a gap)."""
    col = trace.get(name)
    return col if col is not None else np.full(len(trace), np.nan)


def utilisation(trace: Trace, kind: str, wheel: str, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Friction utilisation (Mux, Muy) of one tire over the trace: ``kind`` "cmd" divides the
    allocated forces by mu * fz_hat (what the ECU believed), "true" the real forces by
    mu * fz_true. A lifted wheel (Fz = 0) has none: NaN, not plotted."""
    scale = mu * _col(trace, f"fz_{'hat' if kind == 'cmd' else 'true'}_n_{wheel}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return (_col(trace, f"fx_{kind}_n_{wheel}") / scale,
                _col(trace, f"fy_{kind}_n_{wheel}") / scale)


def style_utilisation_axes(ax, wheel: str) -> None:
    """Title, labels, equal aspect and grid of one tire's friction-utilisation panel."""
    ax.set_title(wheel)
    ax.set_xlabel("Mux = fx / (mu Fz)")
    ax.set_ylabel("Muy = fy / (mu Fz)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def finish_wheel_figure(fig, axes, title: str, ncol: int, bottom: float) -> None:
    """Shared legend below the four tire panels, and the title."""
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=min(len(handles), ncol),
                   fontsize=8)
    fig.suptitle(title)
    fig.tight_layout(rect=(0.0, bottom, 1.0, 1.0))


def _window(trace: Trace, t_window: tuple[float, float] | None) -> np.ndarray:
    t = trace["t_s"]
    if t_window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= t_window[0]) & (t <= t_window[1])


def plot_path(maneuver: Maneuver, traces: Traces, out_png: str | Path,
              styles: Styles = None) -> Path:
    """Driven paths against the reference and cones, with the lateral error below.

    The y axis is stretched (not equal aspect) so that errors of a few
    centimetres stay visible over a 200 m course.
    """
    ref = maneuver.reference
    has_path = isinstance(ref, PathReference)
    fig, axes = plt.subplots(
        2 if has_path else 1, 1, figsize=(11, 6.5 if has_path else 4.5), squeeze=False,
        sharex=True, gridspec_kw={"height_ratios": [2, 1]} if has_path else None,
    )
    ax = axes[0, 0]
    if isinstance(ref, PathReference):
        ax.plot(ref.x_m, ref.y_m, "k--", lw=1.0, label="reference", zorder=5)
    for x0, x1, ylo, yhi in maneuver.lanes:
        ax.plot([x0, x1], [ylo, ylo], color="0.55", lw=0.8)
        ax.plot([x0, x1], [yhi, yhi], color="0.55", lw=0.8)
    if maneuver.cones.shape[0]:
        ax.plot(maneuver.cones[:, 0], maneuver.cones[:, 1], "^", color="gold", mec="k",
                mew=0.6, ms=6, ls="none", label="cones", zorder=4)
    for i, (label, tr) in enumerate(traces.items()):
        ax.plot(tr["x_m"], tr["y_m"], lw=1.3, label=label, **style_for(label, i, styles).kw())
    ax.set_ylabel("y [m]")
    ax.set_title(f"{maneuver.name}: path")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if isinstance(ref, PathReference):
        xs = [tr["x_m"] for tr in traces.values()]
        if xs:
            lo = min(float(np.nanmin(x)) for x in xs)
            hi = max(float(np.nanmax(x)) for x in xs)
            ax.set_xlim(lo - 5.0, hi + 5.0)
        ax2 = axes[1, 0]
        for i, (label, tr) in enumerate(traces.items()):
            ax2.plot(tr["x_m"], lateral_error(ref, tr["x_m"], tr["y_m"], along=True), lw=1.1,
                     label=label, **style_for(label, i, styles).kw())
        ax2.axhline(0.0, color="k", lw=0.6)
        ax2.set_xlabel("x [m]")
        ax2.set_ylabel("lateral error [m]\n(left +)")
        ax2.grid(True, alpha=0.3)
    else:
        ax.set_xlabel("x [m]")
    fig.tight_layout()
    return _save(fig, out_png)


def plot_yaw_rate(maneuver: Maneuver, traces: Traces, out_png: str | Path,
                  styles: Styles = None) -> Path:
    """Yaw rate over time with the reference yaw rate.

    For paths the reference is curvature x speed at each car's own position
    (drawn faintly in the car's colour); for step-yaw the profile (black).
    """
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for i, (label, tr) in enumerate(traces.items()):
        line, = ax.plot(tr["t_s"], np.degrees(tr["yaw_rate_rad_s"]), lw=1.3, label=label,
                        **style_for(label, i, styles).kw())
        if i == 0 or isinstance(maneuver.reference, PathReference):
            ref = np.degrees(reference_yaw_rate(maneuver.reference, tr))
            ax.plot(tr["t_s"], ref, ":", lw=0.9,
                    color="k" if i == 0 else line.get_color(),
                    label="reference" if i == 0 else None, alpha=1.0 if i == 0 else 0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("yaw rate [deg/s]")
    ax.set_title(f"{maneuver.name}: yaw rate")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, out_png)


def plot_sideslip(traces: Traces, out_png: str | Path, maneuver: Maneuver | None = None,
                  styles: Styles = None) -> Path:
    """CG sideslip angle over time."""
    fig, ax = plt.subplots(figsize=(9, 4.0))
    for i, (label, tr) in enumerate(traces.items()):
        ax.plot(tr["t_s"], np.degrees(sideslip(tr)), lw=1.3, label=label,
                **style_for(label, i, styles).kw())
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("sideslip [deg]")
    ax.set_title(f"{maneuver.name}: sideslip" if maneuver else "sideslip")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return _save(fig, out_png)


def _polygon_at(polygons: np.ndarray, i: int, wheel: int, scale: float) -> np.ndarray | None:
    """Closed, normalised AFV polygon of one wheel at row i, or None when absent."""
    poly = polygons[i, wheel]
    poly = poly[np.all(np.isfinite(poly), axis=1)]
    if poly.shape[0] < 3 or not math.isfinite(scale) or scale <= 0.0:
        return None
    return np.vstack([poly, poly[:1]]) / scale


def plot_friction_plane(
    trace: Trace | Traces,
    out_png: str | Path,
    t_window: tuple[float, float] | None = None,
    mu: float = 1.0,
    snapshot_t: float | None = None,
    styles: Styles = None,
) -> Path:
    """Per-tire commanded and real forces in the friction-utilisation plane (Figs. 18, 19, 21).

    Mux = fx / (mu Fz), Muy = fy / (mu Fz). Commanded forces (and the AFV
    polygon, in newtons in the trace) are divided by mu times the ECU's load
    estimate fz_hat, as the allocator sees them; real forces by mu times the
    true load. Points are one per 10 ms joined in time order; a circle marks
    the first point of the window and a square the last. The AFV polygon is
    drawn at ``snapshot_t`` (default: the window's last row) in green, with
    fainter ones at eight earlier times. The dashed unit circle is the
    friction limit. With ``styles``, a labelled run's commanded and real forces take its
    colour (solid and dotted).
    """
    traces: Traces = {"": trace} if isinstance(trace, Trace) else trace
    fig, axes = plt.subplots(2, 2, figsize=(10, 9))
    th = np.linspace(0.0, 2.0 * np.pi, 181)
    polygons = {label: tr.afv_polygons() for label, tr in traces.items()}
    for w, wheel in enumerate(WHEEL_NAMES):
        ax = axes[w // 2, w % 2]
        ax.plot(np.cos(th), np.sin(th), "k--", lw=0.7)
        for j, (label, tr) in enumerate(traces.items()):
            mask = _window(tr, t_window)
            if not np.any(mask):
                continue
            idx = np.flatnonzero(mask)
            if styles is not None and label in styles:
                c_cmd = c_true = styles[label].color
            else:
                c_cmd, c_true = _PAIRS[j % len(_PAIRS)]
            pre = f"{label}: " if label else ""
            for kind, col, style in (("cmd", c_cmd, "-"), ("true", c_true, ":")):
                fx, fy = (u[idx] for u in utilisation(tr, kind, wheel, mu))
                name = "commanded" if kind == "cmd" else "real"
                ax.plot(fx, fy, style, color=col, lw=0.8, marker=".", ms=3,
                        label=f"{pre}{name}")
                ax.plot(fx[:1], fy[:1], "o", color=col, ms=6, mfc="none")
                ax.plot(fx[-1:], fy[-1:], "s", color=col, ms=6, mfc="none")
            t_sel = tr["t_s"][idx]
            if snapshot_t is None:
                i_snap = idx[-1]
            else:
                i_snap = idx[int(np.argmin(np.abs(t_sel - snapshot_t)))]
            for k, i in enumerate(np.linspace(idx[0], i_snap, 9).astype(int)):
                scale = mu * float(_col(tr, f"fz_hat_n_{wheel}")[int(i)])
                poly = _polygon_at(polygons[label], int(i), w, scale)
                if poly is None:
                    continue
                last = k == 8
                ax.plot(poly[:, 0], poly[:, 1], _POLY_STYLES[j % len(_POLY_STYLES)],
                        color=AFV_POLYGON_COLOR,
                        lw=1.6 if last else 0.6, alpha=1.0 if last else 0.3,
                        label=f"{pre}AFV @ {tr['t_s'][int(i)]:.2f} s" if last else None)
        style_utilisation_axes(ax, wheel)
    span = "" if t_window is None else f" {t_window[0]:g}-{t_window[1]:g} s"
    finish_wheel_figure(fig, axes, f"friction utilisation per tire{span} (circle: first "
                        "point, square: last)", ncol=4, bottom=0.07)
    return _save(fig, out_png)


def plot_lateral_force_error(
    traces: Traces, out_png: str | Path, t_window: tuple[float, float] | None = None,
    styles: Styles = None,
) -> Path:
    """Lateral-force execution error fy_cmd - fy_true per tire and in total over time (Fig. 24)."""
    fig, axes = plt.subplots(3, 2, figsize=(10, 9), sharex=True)
    for w, wheel in enumerate(WHEEL_NAMES):
        ax = axes[w // 2, w % 2]
        for i, (label, tr) in enumerate(traces.items()):
            mask = _window(tr, t_window)
            err = _col(tr, f"fy_cmd_n_{wheel}") - _col(tr, f"fy_true_n_{wheel}")
            ax.plot(tr["t_s"][mask], err[mask], lw=1.1, label=label,
                    **style_for(label, i, styles).kw())
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(wheel)
        ax.set_ylabel("fy_cmd - fy_true [N]")
        ax.grid(True, alpha=0.3)
    ax = axes[2, 0]
    for i, (label, tr) in enumerate(traces.items()):
        mask = _window(tr, t_window)
        cmd = np.column_stack([_col(tr, f"fy_cmd_n_{w}") for w in WHEEL_NAMES])
        true = np.column_stack([_col(tr, f"fy_true_n_{w}") for w in WHEEL_NAMES])
        total = np.sum(cmd - true, axis=1)
        ax.plot(tr["t_s"][mask], total[mask], lw=1.1, label=label,
                **style_for(label, i, styles).kw())
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_title("total")
    ax.set_ylabel("sum fy_cmd - fy_true [N]")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    axes[1, 0].set_xlabel("")
    axes[1, 1].set_xlabel("t [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    axes[2, 1].axis("off")
    if handles:
        axes[2, 1].legend(handles, labels, loc="center", fontsize=9)
    fig.suptitle("lateral tire-force execution error")
    fig.tight_layout()
    return _save(fig, out_png)


def plot_commands(trace: Trace, out_png: str | Path, title: str = "") -> Path:
    """Torque and steer commands per wheel over time (what left the limiter), with each
    command's chatter share (``sil.scenario.metrics.command_chatter``) in the legend, and
    the measured actuator outputs dashed beside them."""
    from sil.scenario.metrics import command_chatter

    chatter = command_chatter(trace)
    t = _col(trace, "t_s")
    fig, (ax_t, ax_s) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for w, colour in zip(WHEEL_NAMES, colours, strict=True):
        for ax, kind, col, true_col, scale in (
            (ax_t, "torque", f"torque_cmd_nm_{w}", f"torque_true_nm_{w}", 1.0),
            (ax_s, "steer", f"steer_cmd_rad_{w}", f"steer_true_rad_{w}", 180.0 / math.pi),
        ):
            share = cast(float | None, chatter.get(f"{kind}_{w}"))
            label = f"{w} cmd, chatter {100.0 * share:.1f} %" if share is not None else w
            ax.plot(t, _col(trace, col) * scale, color=colour, lw=1.0, label=label)
            ax.plot(t, _col(trace, true_col) * scale, color=colour, lw=0.8, ls="--", alpha=0.6)
    ax_t.set_ylabel("wheel torque [N m]")
    ax_s.set_ylabel("road-wheel angle [deg]\n(dashed: measured, incl. bump steer)")
    ax_s.set_xlabel("time [s]")
    for ax in (ax_t, ax_s):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=2)
    worst = cast(float | None, chatter.get("worst"))
    head = f"commands (limiter output); worst chatter {100.0 * worst:.1f} % " \
        f"({chatter.get('worst_signal')})" if worst is not None else "commands"
    fig.suptitle(f"{title}  {head}" if title else head)
    fig.tight_layout()
    return _save(fig, out_png)
