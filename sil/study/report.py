"""The study report: report.md with the paper's numbers beside ours and a verdict per claim.

Input is the results dict of ``sil.study.runner.run_study`` (every run's config, summary and
study metrics). Tables: Table IV, actuator dynamics, constraints, steering precision,
combined scenarios; the figures of ``sil.study.plots`` embedded; every number the paper
reports beside ours; every qualitative claim of section V (and the section IV statements
behind them) marked confirmed / not confirmed with the evidence, and, where not
confirmed, an analysis of why. The verdict rules are stated in the report.

The report is assembled here (header, the paper's numbers beside ours, the claims table,
the preset comparison); the per-group sections live in ``sil.study.groups``, the paper's
claims and verdict rules in ``sil.study.claims``, metric access and formatting in
``sil.study.tables``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from sil.study.analysis import find_run
from sil.study.answer import AnswerSection
from sil.study.claims import (
    CLAIM_SPEEDS_KMH,
    DLCS,
    FLOOR,
    MANS,
    PAPER_TABLE_IV,
    REL_STEP,
    UNIT_TEXT,
    judge_all,
)
from sil.study.groups import GroupSections
from sil.study.quality import command_chatter_lines
from sil.study.tables import (
    STEADY_WINDOW_S,
    derived_metrics,
    difference,
    fmt,
    md_table,
    metric,
)

__all__ = ["DLCS", "FLOOR", "MANS", "PAPER_TABLE_IV", "REL_STEP", "STEADY_WINDOW_S",
           "Report", "derived_metrics", "fmt", "metric", "write_report"]


class Report(AnswerSection, GroupSections):
    """Builds report.md section by section for one results dict."""

    def __init__(self, results: dict) -> None:
        super().__init__(results)
        #: results.json's ``claims`` list (judged here when the results have none yet)
        self.claims: list[dict] = results.get("claims") or [j.as_dict()
                                                            for j in judge_all(results)]

    # -- header -------------------------------------------------------------
    def header(self) -> None:
        r = self.r
        b = r["baselines"]
        self.add("# Reproduction of the paper's section IV (`sil study paper`)")
        self.add()
        self.add("Paper: *Unveiling Four Key Factors for Tire Force Control Allocation in "
                 "4WID-4WIS Electric Vehicles at Handling Limits* (Lu et al.). Our ECU, plant and "
                 "bus replace Simulink/CarSim; every run is a lockstep SIL run (the same "
                 "Controller, plant, codec, E2E and safety monitor as the real-time rig, on "
                 "virtual time)." if r["mode"] == "lockstep" else
                 "Every run is a real-time SIL run over the bus (one at a time).")
        self.add()
        self.add(f"- **Vehicle preset(s): {', '.join(self.vehicles)}** (`--vehicle`). `default` is "
                 "the paper's car with physically plausible roll stiffness, roll-centre heights "
                 "and yaw inertia; `paper` is Table III verbatim (docs/CONTRACTS.md).")
        self.add(f"- Study set: {'**quick** (reduced, CI)' if r['quick'] else 'full'}; "
                 f"{r['distinct_runs']} distinct runs ({r['executed_runs']} executed now, "
                 f"{r['distinct_runs'] - r['executed_runs']} from the cache, "
                 f"{r['failed_runs']} failed); code version `{r['code_version']}`.")
        mach = r.get("machine", {})
        cpu, wall = r.get("cpu_s"), r.get("total_wall_s")
        share = (f", {100 * cpu / (wall * r['cpu_count']):.0f} % of the machine's "
                 "capacity" if cpu and wall and r.get("cpu_count") else "")
        self.add(f"- Runtime: {fmt(r.get('runs_wall_s'), 1)} s for the runs (figures drawn "
                 f"alongside, done at {fmt(r.get('figures_done_s'), 1)} s), "
                 f"{fmt(wall, 1)} s in all on {r['cpu_count']} cores with {r['workers']} "
                 f"workers; {fmt(cpu, 1)} CPU s{share}. Machine: {mach.get('platform', '-')}, "
                 f"reference loop (1M `s += i`) {fmt(mach.get('reference_loop_s'), 3)} s.")
        self.add(f"- Single-factor baseline (section IV): `{_opts(b['single_factor'])}`; each "
                 "group changes one factor. Combined baseline (section IV.E): "
                 f"`{_opts(b['combined'])}`.")
        self.add("- Maneuvers (docs/maneuvers.md), at 80 km/h (the claim cells also at "
                 + ", ".join(f"{x:g}" for x in self.r.get("claim_speeds_kmh", [80.0]))
                 + " km/h), mu = 1; claims are judged on `dlc`, the tables show `dlc-limit` "
                 "too:")
        for name, desc in self.r.get("maneuvers", {}).items():
            self.add(f"  - `{name}`: {desc}")
        self.add("- Lateral error: distance from the CG to the reference path; the paper's "
                 "'tracking error' is read as this.")
        self.add()
        self.add("**Deviations from the paper's setup that matter for reading the numbers.** "
                 "(1) The ECU's output limiter enforces Table I's magnitude and rate limits on "
                 "every command frame in every configuration (it is the safety layer of a real "
                 "ECU, docs/CONTRACTS.md), so the plant modes `ideal` and `lag-only` remove the "
                 "*actuator's* rate limit but the commands on the bus still change at most "
                 "0.5 deg and 500 Nm per 10 ms. The paper's 'model without rate constraints' "
                 "therefore has no exact analogue here. (2) The paper's DLC reference path and "
                 "lead-in are not given; its DLC errors (up to 2.4 m) show a reference that "
                 "demands the handling limit. Ours are described above; neither is the paper's "
                 "path, so absolute DLC errors compare only in magnitude, and times are shifted "
                 "by our lead-in. (3) The paper does not define its Table IV error; ours is "
                 "stated with the table.")
        self.add()
        failed = [x for x in r["runs"] if "error" in x]
        if failed:
            self.add("**Failed runs** (their cells show '-'):")
            for x in failed:
                last = x["error"].strip().splitlines()[-1]
                self.add(f"- `{x['id']}`: {last}")
            self.add()

    # -- paper numbers --------------------------------------------------------
    def paper_numbers(self) -> None:
        V = self.vehicles
        self.add("## Every number the paper reports, beside ours")
        self.add()
        rows = []

        def row(what: str, paper: str, fn: Callable[..., float | None], digits: int = 2,
                unit: str = "", ref: str = "-") -> None:
            rows.append([what, paper, ref] + [fmt(fn(v), digits, unit) for v in V])

        for est in ("st", "ltxy", "ltrpz"):
            for i, man in enumerate(MANS):
                for ours in (DLCS if man == "dlc" else (man,)):
                    row(f"Table IV {est.upper()} {man}", f"{PAPER_TABLE_IV[est][i]:.2f} %",
                        lambda v, est=est, ours=ours: self.m(v, "A", est, ours,
                                                             "load_estimation_error_pct"),
                        2, " %", ours)
        for var, paper in (("jz", "0.97 m"), ("jz + eq. 24", "-"), ("jd", "-"),
                           ("jd + eq. 24", "~0 m")):
            for d in DLCS:
                row(f"B: DLC max lateral error, {var}", paper,
                    lambda v, var=var, d=d: self.m(v, "B", var, d, "max_lateral_error_m"), 3,
                    " m", d)
        for var, paper in (("jz", "0.6 m"), ("jz + eq. 24", "-"), ("jd", "-"),
                           ("jd + eq. 24", "0.06 m")):
            row(f"B: slalom mean lateral error, {var}", paper,
                lambda v, var=var: self.m(v, "B", var, "slalom", "mean_lateral_error_m"), 3,
                " m", "slalom")
        row("B: lateral-force response jz minus jd + eq. 24 (a_y rise time, step yaw)",
            "~ +0.1 s",
            lambda v: difference(self.m(v, "B", "jz", "step-yaw", "ay_rise_time_s"),
                                 self.m(v, "B", "jd + eq. 24", "step-yaw", "ay_rise_time_s")),
            3, " s")
        for var, paper in (("box", "2.12 m"), ("circle", "1.34 m"), ("octagon", "0.50 m"),
                           ("afv", "0.31 m")):
            for d in DLCS:
                row(f"C: DLC max lateral error, {var}", paper,
                    lambda v, var=var, d=d: self.m(v, "C", var, d, "max_lateral_error_m"), 3,
                    " m", d)
        row("C: slalom max lateral error, octagon minus afv", "0.02 m",
            lambda v: difference(self.m(v, "C", "octagon", "slalom", "max_lateral_error_m"),
                                 self.m(v, "C", "afv", "slalom", "max_lateral_error_m")), 3, " m")
        row("D: steady fy execution error per tire, normal", "192 N",
            lambda v: self.m(v, "D", "normal", "step-yaw", "fy_exec_error_n.mean_per_tire"), 0,
            " N")
        row("D: steady fy execution error total, normal", "752 N",
            lambda v: self.m(v, "D", "normal", "step-yaw", "fy_exec_error_n.total_abs"), 0, " N")
        row("D: steady fy execution error per tire, ff", "~0 N",
            lambda v: self.m(v, "D", "ff", "step-yaw", "fy_exec_error_n.mean_per_tire"), 0, " N")
        for d in DLCS:
            row("E: scenario 2 DLC max lateral error", "2.43 m",
                lambda v, d=d: self.m(v, "combined", "2", d, "max_lateral_error_m"), 3, " m", d)
        for d in DLCS:
            row("E: scenario 4 minus scenario 1, DLC max lateral error", "+0.4 m",
                lambda v, d=d: difference(self.m(v, "combined", "4", d, "max_lateral_error_m"),
                                          self.m(v, "combined", "1", d, "max_lateral_error_m")), 3,
                " m", d)
        self.add("'our reference' says which of our maneuvers a number comes from (described "
                 "in the header; the paper's DLC path is not given).")
        self.add()
        self.add(md_table(["quantity", "paper", "our reference"] + [f"ours ({v})" for v in V],
                          rows))
        self.add()

    # -- claims + presets -------------------------------------------------------
    def claims_section(self) -> None:
        """The verdict table: one row per (vehicle, claim), values per speed beside the paper."""
        speeds = ", ".join(f"{x:g}" for x in self.r.get("claim_speeds_kmh", [80.0]))
        self.add("## The paper's claims: confirmed, contradicted or inconclusive")
        self.add()
        self.add(f"Rules (fixed before any result was read, the same for every claim): each claim "
                 f"is one comparison. An ordering a > b > ... is **confirmed** only if every step "
                 f"exceeds max(floor, {REL_STEP:.0%} of the larger value); a step reversed by more "
                 "than that **contradicts** it; any other step (a tie or a smaller difference) "
                 "leaves it **inconclusive**: ties are never confirmed. 'No significant "
                 "difference' is confirmed within that threshold and contradicted beyond it, and "
                 "inconclusive when the two runs are identical (the setup cannot separate the "
                 "factor). Floors: " + ", ".join(f"{v:g} {UNIT_TEXT[k]}" for k, v in FLOOR.items())
                 + f". Every claim is judged at **{speeds} km/h** and is confirmed only if it "
                 "holds at every one of them; contradicted at any speed is contradicted."
                 + (" **Quick study: judged at 80 km/h only**; the full study judges at "
                    + ", ".join(f"{x:g}" for x in CLAIM_SPEEDS_KMH) + " km/h."
                    if self.r.get("quick") else ""))
        self.add()
        rows = []
        for c in self.claims:
            ev = _evidence(c)
            rows.append([c["vehicle"], f"`{c['id']}`", c["section"], c["claim"],
                         f"**{c['verdict']}**", c["paper"], ev,
                         c.get("why", "") + (f" ({c['note']})" if c.get("note") else "")])
        self.add(md_table(["vehicle", "id", "section", "claim", "verdict", "paper",
                           "ours (per speed)", "possible cause if not confirmed (analysis, not a "
                           "measurement) / note"], rows))
        self.add()
        for v in self.vehicles:
            mine = [c for c in self.claims if c["vehicle"] == v]
            n = {k: sum(1 for c in mine if c["verdict"] == k)
                 for k in ("confirmed", "contradicted", "inconclusive")}
            self.add(f"Tally ({v}): {n['confirmed']} confirmed, {n['contradicted']} contradicted, "
                     f"{n['inconclusive']} inconclusive of {len(mine)}.")
        self.add()

    def presets_section(self) -> None:
        if len(self.vehicles) < 2:
            self.add("## Vehicle presets")
            self.add()
            self.add(f"Only the `{self.vehicles[0]}` preset was run; `--vehicle both` runs the "
                     "paper preset (Table III verbatim) too.")
            self.add()
            return
        a, b = self.vehicles[:2]
        verdicts: dict[str, dict[str, str]] = {}
        for c in self.claims:
            verdicts.setdefault(c["id"], {})[c["vehicle"]] = c["verdict"]
        differ = [c for c, d in verdicts.items() if d.get(a) != d.get(b)]
        self.add("## Where the two presets differ materially")
        self.add()
        rows = []
        for run in self.r["runs"]:
            if run["vehicle"] != a or "summary" not in run:
                continue
            other = find_run(self.r, b, run["group"], run["variant"], run["maneuver"])
            if other is None or "summary" not in other:
                continue
            for key, floor in (("max_lateral_error_m", FLOOR["m"]),
                               ("yaw_settling_time_s", FLOOR["s"]),
                               ("load_estimation_error_pct", 2.0),
                               ("fy_exec_error_n.mean_per_tire", FLOOR["n"])):
                x = metric(self.r, a, run["group"], run["variant"], run["maneuver"], key)
                y = metric(self.r, b, run["group"], run["variant"], run["maneuver"], key)
                if x is not None and y is not None and abs(x - y) > max(
                        floor, 0.25 * max(abs(x), abs(y))):
                    rows.append([f"{run['group']} {run['variant']} {run['maneuver']}", key,
                                 fmt(x, 3), fmt(y, 3)])
        self.add(f"Metrics that differ by more than max(floor, 25 %) between `{a}` and `{b}` "
                 f"({len(rows)} of them):")
        self.add()
        self.add(md_table(["cell", "metric", a, b], rows) if rows else "none.")
        self.add()
        self.add("Claims whose verdict depends on the preset: "
                 + ("; ".join(differ) if differ else "none") + ".")
        self.add()

    def build(self) -> str:
        """The whole report.md text: the one-page answer, header, paper numbers, claims,
        presets, then the sections A-E."""
        self.answer()
        self.header()
        self.paper_numbers()
        self.claims_section()
        self.presets_section()
        self.section_a()
        self.section_b()
        self.section_c()
        self.section_d()
        self.section_e()
        self.lines += command_chatter_lines(self.r)
        return "\n".join(self.lines) + "\n"


def _evidence(c: dict) -> str:
    """A claim's values per speed as text: "75: jz 1.000 > jd 0.500 (confirmed); ..."."""
    sep = {"order": " > ", "same": " vs ", "never": ""}.get(c.get("kind", "order"), " / ")
    parts = []
    for sp, vals in c["ours"].items():
        txt = sep.join(f"{k} {v if isinstance(v, str) else fmt(v, 3)}" for k, v in vals.items())
        parts.append(f"{sp} km/h: {txt} {c['unit']} ({c['per_speed'].get(sp, '-')})")
    return "; ".join(parts) if parts else "not run"


def _opts(d: dict) -> str:
    """A baseline dict as `k=v, ...`."""
    return ", ".join(f"{k}={v}" for k, v in d.items())


def write_report(results: dict, out: Path) -> Path:
    """Write ``out``/report.md for a results dict; returns its path."""
    path = out / "report.md"
    path.write_text(Report(results).build())
    return path
