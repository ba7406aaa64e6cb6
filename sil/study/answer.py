"""The report's first page: the answer, generated from the results, never written by hand.

Which of the four factors matter on this car and by how much (the spread of each group's
main metrics across its variants, material by the claims' threshold), where we agree and
disagree with the paper (the claim verdicts), and why where we disagree (the claims'
evidence and analysis, and the attainable-set check when the study measured it).
"""

from __future__ import annotations

import math

from sil.study.claims import FLOOR, REL_STEP, TABLE_SPEED_KMH, speed_key, step_sign
from sil.study.tables import ReportBase, cell_metric, fmt, identical_runs, md_table

#: factor -> (title, group, variants, [(metric key, maneuver, unit key, what)])
FACTORS: tuple[tuple[str, str, tuple[str, ...], tuple[tuple[str, str, str, str], ...]], ...] = (
    ("A. vertical load estimation", "A", ("st", "ltxy", "ltrpz", "true"), (
        ("max_lateral_error_m", "dlc", "m", "DLC max lateral error"),
        ("yaw_settling_time_s", "step-yaw", "s", "step-yaw settling"),
        ("fy_exec_error_n.mean_per_tire", "step-yaw", "n", "steady fy error per tire"))),
    ("B. actuator dynamics in the allocation (J_d, eq. 24)", "B",
     ("jz", "jz + eq. 24", "jd", "jd + eq. 24"), (
        ("max_lateral_error_m", "dlc", "m", "DLC max lateral error"),
        ("mean_lateral_error_m", "slalom", "m", "slalom mean lateral error"),
        ("yaw_settling_time_s", "step-yaw", "s", "step-yaw settling"))),
    ("C. tire force constraint set", "C", ("box", "circle", "octagon", "afv"), (
        ("max_lateral_error_m", "dlc", "m", "DLC max lateral error"),
        ("max_lateral_error_m", "dlc-limit", "m", "dlc-limit max lateral error"),
        ("yaw_settling_time_s", "step-yaw", "s", "step-yaw settling"))),
    ("D. wheel steering precision (bump-steer feed-forward)", "D", ("normal", "ff"), (
        ("fy_exec_error_n.mean_per_tire", "step-yaw", "n", "steady fy error per tire"),
        ("max_lateral_error_m", "dlc", "m", "DLC max lateral error"))),
    ("E. all four combined (scenarios 1-4)", "combined", ("1", "2", "3", "4"), (
        ("max_lateral_error_m", "dlc", "m", "DLC max lateral error"),
        ("yaw_settling_time_s", "step-yaw", "s", "step-yaw settling"))),
)
_UNIT = {"m": " m", "s": " s", "n": " N", "deg": " deg", "pct": " %"}


def _finite(values: dict[str, float | None]) -> dict[str, float]:
    return {k: v for k, v in values.items() if v is not None and math.isfinite(v)}


class AnswerSection(ReportBase):
    """Writes the report's one-page answer (mixed into ``sil.study.report.Report``)."""

    claims: list[dict]

    def _spread(self, v: str, group: str, variants: tuple[str, ...], key: str, man: str,
                unit: str, speed: float) -> tuple[str, str, float, float, bool] | None:
        """(best, worst, best value, worst value, material) across the variants, or None."""
        vals = {var: cell_metric(self.r, v, group, var, man, key, speed) for var in variants}
        never = [var for var, x in vals.items() if x is not None and math.isinf(x)]
        fin = _finite(vals)
        if len(fin) + len(never) < 2:
            return None
        best = min(fin, key=fin.get) if fin else never[0]  # type: ignore[arg-type]
        worst = never[0] if never else max(fin, key=fin.get)  # type: ignore[arg-type]
        bv, wv = vals[best], vals[worst]
        assert bv is not None and wv is not None
        return best, worst, bv, wv, step_sign(wv, bv, FLOOR[unit]) != 0

    def answer(self) -> None:
        """The one-page answer, per vehicle preset."""
        self.add("# The answer")
        self.add()
        self.add("Generated from this study's runs (numbers at "
                 f"{TABLE_SPEED_KMH:g} km/h unless a speed range is given; 'material' means "
                 f"a difference above max(floor, {REL_STEP:.0%}), the claims' rule).")
        self.add()
        for v in self.vehicles:
            self._factors(v)
            self._agreement(v)
        self._attainable()

    def _factors(self, v: str) -> None:
        self.add(f"**Which factors matter on this car (`{v}` preset), and by how much.**")
        self.add()
        speeds = list(self.r.get("claim_speeds_kmh", [TABLE_SPEED_KMH]))
        for title, group, variants, metrics in FACTORS:
            parts, material = [], False
            for key, man, unit, what in metrics:
                sp = self._spread(v, group, variants, key, man, unit, TABLE_SPEED_KMH)
                if sp is None:
                    continue
                best, worst, bv, wv, mat = sp
                if group == "combined":
                    best, worst = f"scenario {best}", f"scenario {worst}"
                material |= bool(mat)
                d = wv - bv
                rel = f", {100 * d / abs(wv):.0f} % of the worst" if (
                    math.isfinite(d) and math.isfinite(wv) and wv) else ""
                others = []
                for s in speeds:
                    if s == TABLE_SPEED_KMH:
                        continue
                    o = self._spread(v, group, variants, key, man, unit, s)
                    if o is not None:
                        others.append(f"{s:g}: {fmt(o[3] - o[2], 3)}")
                span = f" [other speeds: {'; '.join(others)}]" if others else ""
                parts.append(f"{what}: best {best} {fmt(bv, 3)}, worst {worst} {fmt(wv, 3)}"
                             f"{_UNIT[unit]} (spread {fmt(d, 3)}{_UNIT[unit]}{rel}; "
                             f"{'material' if mat else 'not material'}){span}")
            if not parts:
                self.add(f"- **{title}**: not run in this study set.")
                continue
            note = ""
            if group == "B" and identical_runs(self.r, v, [("B", "jz", "dlc"),
                                                           ("B", "jd", "dlc")]):
                note = (" (`jd` ran identically to `jz`: k_d is 0 in this calibration, so "
                        "what group B separates here is eq. 24)")
            self.add(f"- **{title}: {'matters' if material else 'no material effect'}.** "
                     + "; ".join(parts) + "." + note)
        self.add()

    def _agreement(self, v: str) -> None:
        mine = [c for c in self.claims if c["vehicle"] == v]
        if not mine:
            return
        by = {k: [c for c in mine if c["verdict"] == k]
              for k in ("confirmed", "contradicted", "inconclusive")}
        self.add(f"**Where we agree and disagree with the paper (`{v}`)**: "
                 f"{len(by['confirmed'])} claims confirmed, {len(by['contradicted'])} "
                 f"contradicted, {len(by['inconclusive'])} inconclusive of {len(mine)} "
                 "(table below).")
        self.add()
        if by["confirmed"]:
            self.add("- Agree: " + "; ".join(f"`{c['id']}` ({c['claim']})"
                                              for c in by["confirmed"]) + ".")
        rows = []
        for c in by["contradicted"]:
            ours: dict = c["ours"].get(speed_key(TABLE_SPEED_KMH)) or next(iter(c["ours"].values()),
                                                                     {})
            txt = ", ".join(f"{k} {x if isinstance(x, str) else fmt(x, 3)}"
                            for k, x in ours.items())
            where = ", ".join(s for s, vd in c["per_speed"].items() if vd == "contradicted")
            rows.append([f"`{c['id']}`", c["claim"], c["paper"],
                         f"{txt} {c['unit']} (contradicted at {where} km/h)", c.get("why", "")])
        if rows:
            self.add("- Disagree (ours at 80 km/h where run, else the first speed; the last "
                     "column is our analysis of a possible cause, not a measurement):")
            self.add()
            self.add(md_table(["id", "claim", "paper", "ours", "possible cause"], rows))
            self.add()
        inc = by["inconclusive"]
        if inc:
            self.add("- Inconclusive (a tie or a difference below the threshold at some speed, "
                     "identical runs, or not run): " + ", ".join(f"`{c['id']}`" for c in inc)
                     + ".")
        self.add()

    def _attainable(self) -> None:
        """The attainable-set check (the share of each set outside / covering the plant's
        true one-period attainable forces, ``sil.study.attainable``), read from the runs'
        study metrics when measured."""
        from sil.study.attainable import attainable_table, region_summary

        self.add("**Is the AFV the accurate attainable set the paper's argument assumes?**")
        self.add()
        rows = []
        att = self.r.get("attainable")
        if isinstance(att, dict):
            rows += [[path, fmt(val, 3)] for path, val in _leaves(att)]
        runs, seen = [], set()
        for r in self.r["runs"]:  # each distinct run once (the baseline is in four groups)
            key = r.get("key", r["id"])
            if float(r.get("speed_kmh", TABLE_SPEED_KMH)) != TABLE_SPEED_KMH or key in seen:
                continue
            seen.add(key)
            runs.append({"id": r["id"], "maneuver": r["maneuver"],
                         "study_extra": r.get("summary", {}).get("study_extra", {})})
        table = attainable_table(runs)
        if table:
            summary = region_summary(table, own_only=False)
            self.add(f"Over the study's runs at {TABLE_SPEED_KMH:g} km/h (per run the median "
                     "and worst period; here the median of the runs' medians and the worst of "
                     "their worsts). Overestimate: share of the set's area outside the plant's "
                     "true one-period attainable set; coverage: share of the true set inside "
                     "it (docs/attainable.md).")
            self.add()
            self.add(md_table(
                ["set", "runs", "overestimate p50", "overestimate worst", "coverage p50",
                 "coverage worst"],
                [[name, str(x["runs"]), fmt(x["overestimate_p50"], 3),
                  fmt(x["overestimate_worst"], 3), fmt(x["coverage_p50"], 3),
                  fmt(x["coverage_worst"], 3)] for name, x in summary.items()]))
        elif rows:
            self.add(md_table(["attainable-set figure", "value"], rows[:40]))
        else:
            self.add("Not measured in this study (no attainable-set figures in the results).")
        self.add()


def _leaves(d: dict, prefix: str = "") -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    for k, v in d.items():
        p = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out += _leaves(v, p)
        elif isinstance(v, int | float) and not isinstance(v, bool):
            out.append((p, float(v)))
    return out
