"""Metric access and markdown formatting for the study report (``sil.study.report``).

Reads one cell's metric from the results dict of ``sil.study.runner.run_study``, computes the
cross-run figures (self-compensation, Fig. 11), formats numbers and tables, and holds the
line buffer every report section writes into (``ReportBase``).
"""

from __future__ import annotations

import math

from sil.study.analysis import find_run, self_compensation, trace_of

#: Steady-state window of the step yaw for the self-compensation figures [s].
STEADY_WINDOW_S = (3.0, 5.0)


def metric(results: dict, vehicle: str, group: str, variant: str, maneuver: str,
           key: str, speed_kmh: float = 80.0) -> float | None:
    """One metric of one cell: a summary key, ``a.b`` for nested, or a study extra."""
    run = find_run(results, vehicle, group, variant, maneuver, speed_kmh)
    if run is None or "summary" not in run:
        return None
    s = run["summary"]
    if key in s:
        v = s[key]
    elif key in s.get("study_extra", {}):
        v = s["study_extra"][key]
    elif "." in key:
        head, tail = key.split(".", 1)
        v = (s.get(head) or {}).get(tail)
    else:
        return None
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and \
        math.isfinite(float(v)) else None


def derived_metrics(results: dict) -> dict:
    """Cross-run figures: the self-compensation effect per vehicle and estimator (Fig. 11).

    ``self_compensation``: at the tables' speed (80 km/h); ``self_compensation_by_speed``:
    per speed key ("75", "80", ...) for every speed the study ran the step yaw at.
    """
    out: dict = {}
    speeds = sorted({float(r.get("speed_kmh", 80.0)) for r in results["runs"]})
    for vehicle in results["vehicles"]:
        by_speed: dict[str, dict] = {}
        for sp in speeds:
            ideal = trace_of(results, vehicle, "A", "true", "step-yaw", sp)
            comp = {}
            for v in ("st", "ltxy", "ltrpz"):
                est = trace_of(results, vehicle, "A", v, "step-yaw", sp)
                if est is not None and ideal is not None:
                    comp[v] = self_compensation(est, ideal, vehicle, STEADY_WINDOW_S)
            if comp:
                by_speed[f"{sp:g}"] = comp
        out[vehicle] = {"self_compensation": by_speed.get("80", {}),
                        "self_compensation_by_speed": by_speed}
    return out


#: Summary keys that two runs of one maneuver must share exactly to count as identical.
IDENTITY_KEYS = ("max_lateral_error_m", "mean_lateral_error_m", "max_yaw_rate_error_deg_s",
                 "peak_sideslip_deg", "yaw_settling_time_s", "yaw_rise_time_s",
                 "load_estimation_error_pct")


def identical_runs(results: dict, vehicle: str, cells: list[tuple[str, str, str]],
                   speed_kmh: float = 80.0) -> bool:
    """Whether the runs of ``cells`` gave exactly the same outcome (every identity key and
    every study extra equal): the factor between them did not act in this setup."""
    runs = [find_run(results, vehicle, g, v, m, speed_kmh) for g, v, m in cells]
    found = [r for r in runs if r is not None and "summary" in r]
    if len(runs) < 2 or len(found) != len(runs):
        return False

    def outcome(run: dict) -> tuple:
        s = run["summary"]
        extra = {k: v for k, v in s.get("study_extra", {}).items()
                 if isinstance(v, int | float)}
        return tuple(s.get(k) for k in IDENTITY_KEYS) + tuple(sorted(extra.items()))

    first = outcome(found[0])
    return all(outcome(r) == first for r in found[1:])


def cell_metric(results: dict, vehicle: str, group: str, variant: str, maneuver: str,
                key: str, speed_kmh: float = 80.0) -> float | None:
    """A metric; a run that never settles has settling time +inf (shown 'never')."""
    v = metric(results, vehicle, group, variant, maneuver, key, speed_kmh)
    run = find_run(results, vehicle, group, variant, maneuver, speed_kmh)
    if v is None and key == "yaw_settling_time_s" and run is not None and "summary" in run:
        return math.inf
    return v


def study_extra(results: dict, v: str, g: str, var: str, man: str, key: str,
                speed_kmh: float = 80.0) -> object:
    """One raw ``study_extra`` entry of a cell's summary (None if absent)."""
    run = find_run(results, v, g, var, man, speed_kmh)
    return None if run is None else run.get("summary", {}).get("study_extra", {}).get(key)


def difference(a: float | None, b: float | None) -> float | None:
    """a - b, None if either is missing."""
    return None if a is None or b is None else a - b


def fmt(v: float | None, digits: int = 2, unit: str = "") -> str:
    """A number for a table: inf as 'never', missing or NaN as '-'."""
    if isinstance(v, float) and math.isinf(v):
        return "never"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}f}{unit}"


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


class ReportBase:
    """The line buffer of report.md, with metric access and figure embedding for the sections."""

    def __init__(self, results: dict) -> None:
        self.r = results
        self.vehicles: list[str] = results["vehicles"]
        self.lines: list[str] = []

    def m(self, vehicle: str, group: str, variant: str, maneuver: str, key: str) -> float | None:
        """A metric; a run that never settles has settling time +inf (shown 'never')."""
        return cell_metric(self.r, vehicle, group, variant, maneuver, key)

    def add(self, text: str = "") -> None:
        """Append one line of markdown."""
        self.lines.append(text)

    def figures(self, group: str, vehicle: str) -> None:
        """Embed every study figure of one group and preset, with its caption."""
        for f in self.r.get("figures", []):
            if f["group"] == group and f["vehicle"] == vehicle:
                fig = f"Fig. {f['paper_fig']}" if f["paper_fig"] != "-" else "no paper figure"
                self.add(f"![{f['caption']}]({f['file']})")
                self.add(f"*{vehicle} preset: {f['caption']} (paper analogue: {fig}).*")
                self.add()
